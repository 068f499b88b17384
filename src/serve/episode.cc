#include "serve/episode.h"

#include <algorithm>
#include <fstream>
#include <sstream>

namespace demian::serve {

namespace {
double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

double Percentile(std::vector<float> v, double q) {
  if (v.empty()) return 0;
  size_t k = static_cast<size_t>(q * (v.size() - 1) + 0.5);
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

nlohmann::json OrNull(const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); }
nlohmann::json OrNull(const std::optional<int64_t>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); }
}  // namespace

Result<InjectionMode> ParseInjectionMode(const std::string& s) {
  if (s == "async") return InjectionMode::kAsync;
  if (s == "sync") return InjectionMode::kSync;
  if (s == "off") return InjectionMode::kOff;
  return Status::InvalidArgument("--mode must be async, sync or off (got '" + s + "')");
}

Result<CompositeMode> ParseCompositeMode(const std::string& s) {
  if (s == "fix") return CompositeMode::kFix;
  if (s == "dynamic") return CompositeMode::kDynamic;
  if (s == "dynamic-instructor") return CompositeMode::kDynamicInstructor;
  return Status::InvalidArgument("--composite must be fix, dynamic or dynamic-instructor (got '" + s + "')");
}

const char* ToString(InjectionMode m) {
  switch (m) {
    case InjectionMode::kAsync: return "async";
    case InjectionMode::kSync: return "sync";
    case InjectionMode::kOff: return "off";
  }
  return "?";
}

const char* ToString(CompositeMode m) {
  switch (m) {
    case CompositeMode::kFix: return "fix";
    case CompositeMode::kDynamic: return "dynamic";
    case CompositeMode::kDynamicInstructor: return "dynamic-instructor";
  }
  return "?";
}

Result<PhaseTable> PhaseTable::Parse(const std::string& text, const std::string& name) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) {
    return Status::Corrupt(name + ": expected a JSON object mapping each composite task to a list of instructions");
  }
  PhaseTable table;
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!it.value().is_array()) return Status::Corrupt(name + ": phases of '" + it.key() + "' must be a list of strings");
    std::vector<std::string> phases;
    for (const auto& p : it.value()) {
      if (!p.is_string() || p.get<std::string>().empty()) {
        return Status::Corrupt(name + ": phases of '" + it.key() + "' must be non-empty strings");
      }
      phases.push_back(p.get<std::string>());
    }
    if (phases.empty()) return Status::InvalidArgument(name + ": composite task '" + it.key() + "' has no phases");
    table.tasks[it.key()] = std::move(phases);
  }
  return table;
}

Result<PhaseTable> PhaseTable::Load(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::NotFound("phases file " + path + " cannot be opened");
  std::stringstream ss;
  ss << in.rdbuf();
  return Parse(ss.str(), path);
}

Episode::Episode(const EpisodeConfig& config, int64_t connection, int64_t index, std::string task,
                 Clock::time_point start)
    : config_(config), connection_(connection), index_(index), task_(std::move(task)), start_(start) {
  if (config_.phases) {
    auto it = config_.phases->tasks.find(task_);
    if (it != config_.phases->tasks.end()) phase_list_ = &it->second;
  }
}

bool Episode::Dynamic() const {
  return composite() && config_.composite != CompositeMode::kFix;
}

bool Episode::AsksPerPhase() const { return Dynamic(); }

std::optional<AskRequest> Episode::MakeAsk(Clock::time_point now) {
  if (config_.mode == InjectionMode::kOff) return std::nullopt;
  AskRequest q;
  q.ask_id = next_ask_id_++;
  q.task = task_;
  if (Dynamic()) {
    q.phase = phase_;
    q.phase_count = static_cast<int>(phase_list_->size());
    if (config_.composite == CompositeMode::kDynamic) {
      q.task = (*phase_list_)[phase_];
      q.phase = -1;  // an atomic instruction, asked like any atomic task
      q.phase_count = 0;
    }
  }
  Ask a;
  a.id = q.ask_id;
  a.phase = phase_;
  a.asked_at = now;
  asks_.push_back(a);
  return q;
}

std::optional<AskRequest> Episode::BeginRequest(Clock::time_point now, std::optional<bool> observation_trigger) {
  const int64_t request = requests_++;
  bool new_phase = false;
  if (composite() && config_.trigger.configured() && phase_ + 1 < static_cast<int>(phase_list_->size())) {
    const bool use_done = !config_.trigger.done_key.empty();
    const bool use_obs = !config_.trigger.observation_key.empty();
    const bool done = use_done && done_seen_;
    const bool obs = use_obs && observation_trigger.value_or(false);
    bool fire;
    if (use_done && use_obs) {
      fire = config_.trigger.require_all ? (done && obs) : (done || obs);
    } else {
      fire = done || obs;
    }
    if (fire) {
      ++phase_;
      done_seen_ = false;
      switches_.push_back({phase_, request, actions_before_, Seconds(now - start_)});
      new_phase = true;
    }
  }
  if (request == 0 || (new_phase && AsksPerPhase())) return MakeAsk(now);
  return std::nullopt;
}

bool Episode::MustWait() const {
  const Ask* a = CurrentAsk();
  return config_.mode == InjectionMode::kSync && a && a->state == AskState::kPending;
}

std::string Episode::PromptToSend() const {
  const Ask* a = CurrentAsk();
  const bool answered = a && a->state == AskState::kAnswered && a->phase == phase_;
  if (Dynamic() && config_.composite == CompositeMode::kDynamicInstructor) {
    return answered ? a->annotation : task_;
  }
  std::string base = Dynamic() ? (*phase_list_)[phase_] : task_;
  if (answered) return base + " " + a->annotation;
  return base;
}

void Episode::OnForwarded(Clock::time_point now) {
  if (injected_request_) return;
  const Ask* a = CurrentAsk();
  if (a && a->state == AskState::kAnswered && a->phase == phase_) {
    injected_request_ = requests_ - 1;
    injected_step_ = actions_before_;
    injected_wall_s_ = Seconds(now - start_);
  }
}

void Episode::OnReply(std::optional<int64_t> horizon, std::optional<double> done_value) {
  if (horizon) last_horizon_ = horizon;
  if (config_.replan_steps > 0) {
    actions_before_ += config_.replan_steps;
  } else if (horizon) {
    actions_before_ += *horizon;
  } else {
    horizon_unknown_ = true;
  }
  done_seen_ = done_value && *done_value >= config_.trigger.done_threshold;
}

bool Episode::OnAnswer(int ask_id, const Result<std::optional<std::string>>& answer, Clock::time_point now) {
  for (Ask& a : asks_) {
    if (a.id != ask_id) continue;
    if (a.state != AskState::kPending) return false;
    a.latency_s = Seconds(now - a.asked_at);
    if (!answer.ok()) {
      a.state = AskState::kFailed;
      a.error = answer.status().ToString();
    } else if (!answer->has_value() || (*answer)->empty()) {
      a.state = AskState::kAbstained;
    } else {
      a.state = AskState::kAnswered;
      a.annotation = **answer;
    }
    return &a == CurrentAsk();
  }
  return false;
}

bool Episode::OnAskTimeout(int ask_id, Clock::time_point now) {
  for (Ask& a : asks_) {
    if (a.id == ask_id && a.state == AskState::kPending) {
      a.state = AskState::kTimedOut;
      a.latency_s = Seconds(now - a.asked_at);
      return true;
    }
  }
  return false;
}

void Episode::RecordOverhead(double us) {
  // Bounded: an endless episode keeps a uniform-enough sample (every other value past the cap).
  constexpr size_t kCap = 1 << 18;
  if (overhead_us_.size() < kCap) {
    overhead_us_.push_back(static_cast<float>(us));
  } else {
    overhead_us_[(requests_ * 2654435761u) % kCap] = static_cast<float>(us);
  }
}

std::optional<double> Episode::first_latency_seconds() const {
  if (asks_.empty()) return std::nullopt;
  return asks_.front().latency_s;
}

const char* Episode::StateName(AskState s) {
  switch (s) {
    case AskState::kPending: return "pending";
    case AskState::kAnswered: return "ok";
    case AskState::kAbstained: return "abstained";
    case AskState::kFailed: return "failed";
    case AskState::kTimedOut: return "timeout";
  }
  return "?";
}

const std::string& Episode::first_status() const {
  static const std::string kOff = "off";
  static std::string names[5] = {"pending", "ok", "abstained", "failed", "timeout"};
  if (asks_.empty()) return kOff;
  return names[static_cast<int>(asks_.front().state)];
}

nlohmann::json Episode::Metrics(const std::string& end_reason, Clock::time_point now) const {
  nlohmann::json j;
  j["connection"] = connection_;
  j["episode"] = index_;
  j["task"] = task_;
  j["mode"] = ToString(config_.mode);
  j["requests"] = requests_;
  j["actions_executed"] = horizon_unknown_ ? nlohmann::json(nullptr) : nlohmann::json(actions_before_);
  j["actions_per_request"] = config_.replan_steps > 0 ? nlohmann::json(config_.replan_steps) : OrNull(last_horizon_);
  j["injected_request"] = OrNull(injected_request_);
  j["injected_step"] = OrNull(injected_step_);
  j["injected_wall_s"] = OrNull(injected_wall_s_);
  nlohmann::json asks = nlohmann::json::array();
  for (const Ask& a : asks_) {
    nlohmann::json x = {{"phase", a.phase}, {"status", StateName(a.state)}, {"latency_s", OrNull(a.latency_s)}};
    if (a.state == AskState::kAnswered) x["annotation"] = a.annotation;
    if (!a.error.empty()) x["error"] = a.error;
    asks.push_back(std::move(x));
  }
  j["instructor_status"] = first_status();
  j["instructor_latency_s"] = OrNull(first_latency_seconds());
  j["asks"] = std::move(asks);
  if (composite()) {
    nlohmann::json sw = nlohmann::json::array();
    for (const auto& s : switches_) {
      sw.push_back({{"phase", s.phase}, {"request", s.request}, {"step", s.step}, {"wall_s", s.wall_s}});
    }
    j["composite"] = ToString(config_.composite);
    j["phases"] = {{"count", phase_list_->size()}, {"reached", phase_ + 1}, {"switches", std::move(sw)}};
  }
  j["overhead_ms"] = {{"n", overhead_us_.size()},
                      {"p50", Percentile(overhead_us_, 0.5) / 1000.0},
                      {"p99", Percentile(overhead_us_, 0.99) / 1000.0},
                      {"max", overhead_us_.empty() ? 0.0 : *std::max_element(overhead_us_.begin(), overhead_us_.end()) / 1000.0}};
  j["duration_s"] = Seconds(now - start_);
  j["end"] = end_reason;
  return j;
}

}  // namespace demian::serve
