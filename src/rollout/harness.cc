#include "rollout/harness.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>

#include <fmt/format.h>

#include "backend/backend.h"
#include "common/log.h"
#include "rollout/ground_truth.h"
#include "rollout/protocol.h"
#include "rollout/record.h"
#include "sample/render.h"
#include "sample/sim.h"
#include "sample/tasks.h"
#include "serve/openpi_client.h"

namespace demian::rollout {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using Json = nlohmann::ordered_json;

namespace {

// Evaluation layouts draw from their own stream, so they never coincide with the layouts of
// `demian sample --seed S` (training data).
constexpr uint64_t kEvalSalt = 0x6576616C5EEDULL;

uint64_t Fnv1a(const std::string& s) {
  uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ULL;
  return h;
}

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

enum class PromptKind { kTask, kFixed, kRandom, kComposite };

struct Condition {
  PromptKind kind = PromptKind::kTask;
  std::string aspect;       // kFixed
  std::string results_name; // the condition column
  bool composite = false;
};

Result<Condition> ParseCondition(const std::string& c, const std::string& label) {
  Condition out;
  if (c == "baseline" || c == "instructor") {
    out.results_name = c;
  } else if (c.starts_with("fixed:")) {
    out.kind = PromptKind::kFixed;
    out.aspect = c.substr(6);
    const auto& all = backend::AllAspects();
    if (std::find(all.begin(), all.end(), out.aspect) == all.end())
      return Status::InvalidArgument("--condition " + c + ": the aspect must be one of physical_motion, "
                                     "scene_composition, arm_pose, reasoning");
    out.results_name = out.aspect;
  } else if (c == "random") {
    out.kind = PromptKind::kRandom;
    out.results_name = "random";
  } else if (c == "fix" || c == "dynamic" || c == "dynamic-instructor") {
    out.kind = PromptKind::kComposite;
    out.composite = true;
    out.results_name = label + "-" + c;
  } else {
    return Status::InvalidArgument("--condition '" + c + "': expected baseline, fixed:ASPECT, instructor, random, "
                                   "fix, dynamic or dynamic-instructor");
  }
  return out;
}

struct EpisodeSpec {
  int index = 0;            // position in the run's list
  int condition = 0;        // index into Shared::conditions
  std::string name, text;   // task
  std::vector<int> phases;  // atomic indices (one for an atomic task)
  int task_index = 0;       // atomic index (atomic tasks) or composite index
  bool composite = false;
  int seed = 0, episode = 0;
  int sample_episode = -1;  // training_layouts: the `demian sample` episode whose layout this is
  int step_limit = 400;
  std::string id;           // file-safe
};

struct EpisodeOutcome {
  EpisodeSpec spec;
  std::string condition;
  bool success = false;
  int phases_reached = 0;
  int steps = 0;
  std::vector<std::pair<int, std::string>> prompts;
  double wall_s = 0;
  std::vector<double> latency_ms;
  double render_s = 0, physics_s = 0;
  std::string error;
  std::string retry_reason;  // the failed attempt's error when a retry followed
  int attempts = 0;
  bool aborted = false;  // stopped by the stop flag: not recorded
  std::string video;     // file name inside the record dir
  // How far the episode got on the phase it stopped in (sample::TaskProgress::ToJson): the
  // atomic task, or a composite's first unreached phase; null for an episode that never stepped.
  Json progress;
  int attention_step = -1;                // control step of the attention request (-1: none sent)
  std::string attention_prompt;
  std::optional<AttentionReply> attention;  // the reply's, when it had one
};

sample::Layout LayoutFor(const sample::TaskSuite& suite, const EpisodeSpec& s) {
  std::vector<const sample::AtomicTask*> tasks;
  for (int p : s.phases) tasks.push_back(&suite.atomic[p]);
  // `demian sample --seed SEED` lays out its episode i with MakeLayout(SEED, i, needs of its task).
  if (s.sample_episode >= 0) return sample::MakeLayout(static_cast<uint64_t>(s.seed), s.sample_episode, sample::NeedsOf(tasks));
  sample::Rng mix(kEvalSalt ^ static_cast<uint64_t>(s.seed));
  return sample::MakeLayout(mix.Next() ^ Fnv1a(s.name), s.episode, sample::NeedsOf(tasks));
}

std::vector<float> Privileged(const sample::WorldState& w) {
  std::vector<float> p(kPrivilegedDim, std::nanf(""));
  auto put = [&](int at, const sample::Vec3& v) {
    for (int k = 0; k < 3; ++k) p[at + k] = static_cast<float>(v[k]);
  };
  if (w.cube_present[sample::kRed]) put(kPrivRedCube, w.cube[sample::kRed]);
  if (w.cube_present[sample::kBlue]) put(kPrivBlueCube, w.cube[sample::kBlue]);
  if (w.pad_present[sample::kGreen]) put(kPrivGreenPad, w.pad[sample::kGreen]);
  if (w.pad_present[sample::kYellow]) put(kPrivYellowPad, w.pad[sample::kYellow]);
  put(kPrivHandle, w.handle);
  p[kPrivDrawerOpen] = static_cast<float>(w.drawer);
  put(kPrivButton, w.button);
  p[kPrivButtonDepth] = static_cast<float>(w.button_depth);
  return p;
}

// One in-flight request per worker, watched for its deadline and the stop flag.
struct InFlight {
  std::mutex mu;
  serve::OpenpiClient* client = nullptr;
  Clock::time_point deadline;
  bool timed_out = false;
};

class Watchdog {
 public:
  Watchdog(std::vector<std::unique_ptr<InFlight>>* slots, const std::atomic<bool>* stop)
      : slots_(slots), stop_(stop), thread_([this] { Loop(); }) {}
  ~Watchdog() {
    done_ = true;
    thread_.join();
  }

 private:
  void Loop() {
    while (!done_) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      const bool stopping = stop_ != nullptr && stop_->load();
      for (auto& s : *slots_) {
        std::lock_guard lock(s->mu);
        if (s->client != nullptr && (stopping || Clock::now() > s->deadline)) {
          s->timed_out = !stopping;
          s->client->Abort();
          s->client = nullptr;
        }
      }
    }
  }
  std::vector<std::unique_ptr<InFlight>>* slots_;
  const std::atomic<bool>* stop_;
  std::atomic<bool> done_{false};
  std::thread thread_;
};

// Appends outcomes as they finish; rewrites both files sorted at the end.
class Sink {
 public:
  // `append`: keep the rows already in `csv` / `jsonl` (written by an earlier run) ahead of this
  // run's; they must not hold any of `conditions` (a repeated episode would be an error in
  // `demian rewards`).
  static Result<std::unique_ptr<Sink>> Open(const std::string& csv, const std::string& jsonl, bool append,
                                            const std::vector<std::string>& conditions) {
    auto s = std::unique_ptr<Sink>(new Sink);
    s->csv_path_ = csv;
    s->jsonl_path_ = jsonl;
    if (append && fs::exists(csv)) DEMIAN_RETURN_IF_ERROR(s->ReadPrior(conditions));
    s->csv_.open(csv, std::ios::trunc);
    s->jsonl_.open(jsonl, std::ios::trunc);
    if (!s->csv_ || !s->jsonl_) return Status::Io("cannot create " + csv + " or " + jsonl);
    s->csv_ << kHeader << s->prior_csv_;
    s->csv_.flush();
    s->jsonl_ << s->prior_jsonl_;
    s->jsonl_.flush();
    return s;
  }

  void Add(EpisodeOutcome o) {
    std::lock_guard lock(mu_);
    csv_ << CsvRow(o);
    csv_.flush();
    jsonl_ << JsonLine(o).dump() << "\n";
    jsonl_.flush();
    done_.push_back(std::move(o));
  }

  Status Finish() {
    std::lock_guard lock(mu_);
    csv_.close();
    jsonl_.close();
    std::sort(done_.begin(), done_.end(),
              [](const EpisodeOutcome& a, const EpisodeOutcome& b) { return a.spec.index < b.spec.index; });
    std::string csv = kHeader + prior_csv_, jsonl = prior_jsonl_;
    for (const auto& o : done_) {
      csv += CsvRow(o);
      jsonl += JsonLine(o).dump() + "\n";
    }
    DEMIAN_RETURN_IF_ERROR(WriteAtomically(csv_path_, csv));
    return WriteAtomically(jsonl_path_, jsonl);
  }

  const std::vector<EpisodeOutcome>& outcomes() const { return done_; }
  // The per-episode log objects, earlier runs' (append) first.
  std::vector<Json> Lines() const {
    std::vector<Json> out;
    std::istringstream in(prior_jsonl_);
    for (std::string line; std::getline(in, line);) {
      Json j = Json::parse(line, nullptr, false);
      if (j.is_object()) out.push_back(std::move(j));
    }
    for (const auto& o : done_) out.push_back(JsonLine(o));
    return out;
  }

 private:
  static constexpr const char* kHeader = "task,condition,seed,episode,success,phases_reached,steps\n";

  // The second field of one of our CSV rows (every field but the numbers is quoted).
  static std::string ConditionOf(const std::string& row) {
    size_t i = 0;
    auto field = [&]() {
      std::string out;
      if (i < row.size() && row[i] == '"') {
        for (++i; i < row.size(); ++i) {
          if (row[i] == '"' && i + 1 < row.size() && row[i + 1] == '"') {
            out += '"';
            ++i;
          } else if (row[i] == '"') {
            ++i;
            break;
          } else {
            out += row[i];
          }
        }
      } else {
        while (i < row.size() && row[i] != ',') out += row[i++];
      }
      if (i < row.size() && row[i] == ',') ++i;
      return out;
    };
    field();
    return field();
  }

  Status ReadPrior(const std::vector<std::string>& conditions) {
    std::ifstream in(csv_path_);
    std::string line;
    if (!std::getline(in, line) || line + "\n" != kHeader)
      return Status::InvalidArgument(csv_path_ + ": --append needs a results file written by demian eval (header " +
                                     std::string(kHeader, std::strlen(kHeader) - 1) + ")");
    while (std::getline(in, line)) {
      if (line.empty()) continue;
      const std::string c = ConditionOf(line);
      if (std::find(conditions.begin(), conditions.end(), c) != conditions.end())
        return Status::InvalidArgument(csv_path_ + " already holds condition '" + c +
                                       "'; --append adds other conditions (write to another --out to rerun it)");
      prior_csv_ += line + "\n";
    }
    std::ifstream log(jsonl_path_);
    for (std::string l; std::getline(log, l);)
      if (!l.empty()) prior_jsonl_ += l + "\n";
    return Status::Ok();
  }

  static std::string Quote(const std::string& s) {
    std::string out = "\"";
    for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
    return out + "\"";
  }
  static std::string CsvRow(const EpisodeOutcome& o) {
    return fmt::format("{},{},{},{},{},{},{}\n", Quote(o.spec.text), Quote(o.condition), o.spec.seed, o.spec.episode,
                       o.success ? 1 : 0, o.spec.composite ? std::to_string(o.phases_reached) : "", o.steps);
  }
  static Json JsonLine(const EpisodeOutcome& o) {
    Json j;
    j["task"] = o.spec.text;
    j["task_name"] = o.spec.name;
    j["condition"] = o.condition;
    j["seed"] = o.spec.seed;
    j["episode"] = o.spec.episode;
    j["success"] = o.success;
    j["phases"] = o.spec.phases.size();
    j["phases_reached"] = o.phases_reached;
    j["steps"] = o.steps;
    j["step_limit"] = o.spec.step_limit;
    j["prompts"] = Json::array();
    for (const auto& [step, p] : o.prompts) j["prompts"].push_back({{"step", step}, {"prompt", p}});
    j["wall_s"] = std::round(o.wall_s * 1e4) / 1e4;
    j["requests"] = o.latency_ms.size();
    std::vector<double> l = o.latency_ms;
    std::sort(l.begin(), l.end());
    double mean = 0;
    for (double v : l) mean += v;
    if (!l.empty()) mean /= l.size();
    auto r3 = [](double v) { return std::round(v * 1000) / 1000; };
    j["latency_ms"] = {{"mean", r3(mean)}, {"p50", r3(l.empty() ? 0 : l[l.size() / 2])}, {"max", r3(l.empty() ? 0 : l.back())}};
    j["render_s"] = r3(o.render_s);
    j["physics_s"] = r3(o.physics_s);
    j["error"] = o.error.empty() ? Json(nullptr) : Json(o.error);
    j["attempts"] = o.attempts;
    j["progress"] = o.progress;
    if (!o.retry_reason.empty()) j["retry_reason"] = o.retry_reason;
    if (!o.video.empty()) j["video"] = o.video;
    return j;
  }
  static Status WriteAtomically(const std::string& path, const std::string& text) {
    const std::string tmp = path + ".tmp";
    {
      std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
      f << text;
      if (!f) return Status::Io(tmp + ": write failed");
    }
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) return Status::Io(path + ": cannot replace: " + ec.message());
    return Status::Ok();
  }

  std::mutex mu_;
  std::string csv_path_, jsonl_path_;
  std::ofstream csv_, jsonl_;
  std::string prior_csv_, prior_jsonl_;  // --append: rows of earlier runs, kept first
  std::vector<EpisodeOutcome> done_;
};

struct Shared {
  const EvalOptions* options = nullptr;
  const sample::TaskSuite* suite = nullptr;
  std::vector<Condition> conditions;
  std::vector<EpisodeSpec> specs;
  std::atomic<size_t> next{0};
  Sink* sink = nullptr;
  std::mutex mu;
  Status worker_error;  // the first worker-level failure (renderer, ...)
  std::atomic<bool> failed{false};
  bool Stopping() const { return failed || (options->stop != nullptr && options->stop->load()); }
};

class Worker {
 public:
  Worker(Shared* shared, InFlight* slot) : shared_(shared), o_(*shared->options), suite_(*shared->suite), slot_(slot) {}

  void Run() {
    Status s = Init();
    if (!s.ok()) {
      Release();
      std::lock_guard lock(shared_->mu);
      if (shared_->worker_error.ok()) shared_->worker_error = s;
      shared_->failed = true;
      return;
    }
    while (!shared_->Stopping()) {
      size_t i = shared_->next++;
      if (i >= shared_->specs.size()) break;
      EpisodeOutcome out = RunEpisode(shared_->specs[i]);
      if (out.aborted) break;
      timing_.steps += out.steps;
      shared_->sink->Add(std::move(out));
    }
    Release();
  }

  const EvalTiming& timing() const { return timing_; }

 private:
  // The renderer (an OpenGL context) is created, used and destroyed on this worker's thread
  // only, whichever way Run() ends.
  void Release() {
    renderer_.reset();
    sim_.reset();
  }

  Status Init() {
    DEMIAN_ASSIGN_OR_RETURN(sim_, sample::Simulator::Create(o_.width, o_.height));
    DEMIAN_ASSIGN_OR_RETURN(renderer_, sample::Renderer::Create(sim_->model(), o_.width, o_.height));
    for (const Condition& c : shared_->conditions) {
      if ((c.kind == PromptKind::kFixed || c.kind == PromptKind::kRandom) && !ground_truth_) {
        DEMIAN_ASSIGN_OR_RETURN(ground_truth_, GroundTruth::Create());
      }
    }
    return Status::Ok();
  }

  // The prompt the harness sends for the whole episode.
  Result<std::string> PromptFor(const EpisodeSpec& s, const sample::Layout& layout) {
    const Condition& c = shared_->conditions[s.condition];
    if (c.kind == PromptKind::kTask || c.kind == PromptKind::kComposite) return s.text;
    std::string aspect = c.aspect;
    if (c.kind == PromptKind::kRandom) {
      sample::Rng rng(Fnv1a(s.name) ^ (static_cast<uint64_t>(s.seed) << 32) ^ static_cast<uint64_t>(s.episode));
      aspect = backend::AllAspects()[rng.Next() % backend::AllAspects().size()];
    }
    DEMIAN_ASSIGN_OR_RETURN(std::string text, ground_truth_->Annotate(*sim_, suite_.atomic[s.task_index], s.task_index,
                                                                      layout, o_.fps, aspect));
    return s.text + " " + text;
  }

  EpisodeOutcome RunEpisode(const EpisodeSpec& spec) {
    EpisodeOutcome best;
    best.spec = spec;
    best.condition = shared_->conditions[spec.condition].results_name;
    const sample::Layout layout = LayoutFor(suite_, spec);
    auto prompt = PromptFor(spec, layout);
    if (!prompt.ok()) {
      best.error = prompt.status().ToString();
      return best;
    }
    for (int attempt = 1; attempt <= 1 + std::max(0, o_.retries); ++attempt) {
      EpisodeOutcome out = Attempt(spec, layout, *prompt);
      out.attempts = attempt;
      if (attempt > 1) out.retry_reason = best.error;
      if (out.aborted || out.error.empty()) return out;
      spdlog::warn("eval: {} attempt {} failed: {}", spec.id, attempt, out.error);
      best = std::move(out);
      if (shared_->Stopping()) {
        best.aborted = true;
        return best;
      }
    }
    return best;
  }

  Result<std::string> Infer(serve::OpenpiClient& client, const std::string& request) {
    {
      std::lock_guard lock(slot_->mu);
      slot_->client = &client;
      slot_->deadline = Clock::now() + o_.timeout;
      slot_->timed_out = false;
    }
    auto reply = client.Infer(request);
    std::lock_guard lock(slot_->mu);
    slot_->client = nullptr;
    if (!reply.ok() && slot_->timed_out)
      return Status::Unavailable(fmt::format("no reply within {} ms", o_.timeout.count()));
    return reply;
  }

  EpisodeOutcome Attempt(const EpisodeSpec& spec, const sample::Layout& layout, const std::string& prompt) {
    EpisodeOutcome out;
    out.spec = spec;
    out.condition = shared_->conditions[spec.condition].results_name;
    const auto start = Clock::now();
    sample::TaskProgress progress;
    auto phase_task = [&]() -> const sample::AtomicTask& {
      const size_t k = std::min(static_cast<size_t>(out.phases_reached), spec.phases.size() - 1);
      return suite_.atomic[spec.phases[k]];
    };
    auto finish = [&](std::string error) {
      if (out.steps > 0) out.progress = Json(progress.ToJson(phase_task()));
      out.error = std::move(error);
      out.wall_s = Seconds(Clock::now() - start);
      return out;
    };
    sim_->Reset(layout);
    std::optional<EpisodeRecorder> recorder;
    if (!o_.record_dir.empty()) {
      auto r = EpisodeRecorder::Open(o_.record_dir, spec.id, o_.width, o_.height, o_.fps);
      if (!r.ok()) return finish(r.status().ToString());
      recorder.emplace(std::move(r).value());
      out.video = recorder->video_name();
    }
    auto client = serve::OpenpiClient::Connect(o_.policy);
    if (!client.ok()) return finish(client.status().ToString());
    int pending_switches = 0;
    std::string last_prompt;
    const bool composite = spec.composite;
    while (out.steps < spec.step_limit) {
      if (shared_->Stopping()) {
        out.aborted = true;
        return finish("interrupted");
      }
      const sample::FrameRecord state = sim_->Observe();
      auto t0 = Clock::now();
      auto front = renderer_->Render(sim_->data(), "front");
      auto wrist = renderer_->Render(sim_->data(), "wrist");
      out.render_s += Seconds(Clock::now() - t0);
      if (!front.ok()) return finish(front.status().ToString());
      if (!wrist.ok()) return finish(wrist.status().ToString());
      if (recorder && out.steps == 0) {
        Status s = recorder->Frame(*front, out.steps);
        if (!s.ok()) return finish(s.ToString());
      }
      Observation obs;
      obs.front = &*front;
      obs.wrist = &*wrist;
      obs.state = {static_cast<float>(state.eef[0]), static_cast<float>(state.eef[1]), static_cast<float>(state.eef[2]),
                   static_cast<float>(state.opening)};
      obs.prompt = prompt;
      if (o_.privileged) obs.privileged = Privileged(sim_->World());
      const bool ask_attention = o_.attention_at >= 0 && out.attention_step < 0 && out.steps >= o_.attention_at;
      obs.attention = ask_attention;
      if (composite) {
        obs.subgoal_done = pending_switches > 0;
        if (pending_switches > 0) --pending_switches;
      }
      const std::string request = EncodeObservation(obs);
      t0 = Clock::now();
      auto reply = Infer(**client, request);
      const double latency = Seconds(Clock::now() - t0);
      out.latency_ms.push_back(latency * 1000);
      timing_.policy_s += latency;
      ++timing_.requests;
      if (!reply.ok()) return finish("policy: " + reply.status().message());
      auto actions = DecodeActions(*reply);
      if (!actions.ok()) return finish("policy reply: " + actions.status().message());
      const std::string seen = EchoedPrompt(*reply).value_or(prompt);
      if (ask_attention) {
        auto attention = DecodeAttention(*reply);
        if (!attention.ok()) return finish("policy reply: " + attention.status().message());
        out.attention_step = out.steps;
        out.attention_prompt = seen;
        out.attention = std::move(attention).value();
      }
      if (out.prompts.empty() || seen != last_prompt) {
        out.prompts.emplace_back(out.steps, seen);
        last_prompt = seen;
        if (recorder) recorder->Prompt(out.steps, seen);
      }
      const size_t n = std::min<size_t>(actions->size(), static_cast<size_t>(std::max(1, o_.replan_steps)));
      for (size_t k = 0; k < n && out.steps < spec.step_limit && !out.success; ++k) {
        const Action& a = (*actions)[k];
        t0 = Clock::now();
        sim_->StepFrame({a.target[0], a.target[1], a.target[2]}, a.gripper, o_.fps);
        out.physics_s += Seconds(Clock::now() - t0);
        ++out.steps;
        const sample::WorldState world = sim_->World();
        progress.Update(phase_task(), world);
        while (out.phases_reached < static_cast<int>(spec.phases.size()) &&
               sample::Succeeded(suite_.atomic[spec.phases[out.phases_reached]], world)) {
          ++out.phases_reached;
          ++pending_switches;
          if (out.phases_reached < static_cast<int>(spec.phases.size())) {
            progress = sample::TaskProgress();
            progress.Update(phase_task(), world);
          }
        }
        out.success = out.phases_reached == static_cast<int>(spec.phases.size());
        if (recorder) {
          t0 = Clock::now();
          auto im = renderer_->Render(sim_->data(), "front");
          out.render_s += Seconds(Clock::now() - t0);
          if (!im.ok()) return finish(im.status().ToString());
          Status s = recorder->Frame(*im, out.steps);
          if (!s.ok()) return finish(s.ToString());
        }
      }
      if (out.success) break;
    }
    timing_.render_s += out.render_s;
    timing_.physics_s += out.physics_s;
    (*client)->Close();
    if (recorder) {
      Status s = recorder->Close(out.success, out.phases_reached, out.steps);
      if (!s.ok()) return finish(s.ToString());
    }
    return finish("");
  }

  Shared* shared_;
  const EvalOptions& o_;
  const sample::TaskSuite& suite_;
  InFlight* slot_;
  std::optional<sample::Simulator> sim_;
  std::optional<sample::Renderer> renderer_;
  std::optional<GroundTruth> ground_truth_;
  EvalTiming timing_;
};

std::string FileSafe(const std::string& s) {
  std::string out;
  for (char c : s) out += std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' ? c : '_';
  return out;
}

// The tasks of condition `c`'s kind named by --tasks (a name of the other kind is skipped when
// another condition of the run takes it), or every task of that kind.
Result<std::vector<int>> ChosenTasks(const EvalOptions& o, const sample::TaskSuite& suite, const Condition& c,
                                     const std::vector<Condition>& all) {
  std::vector<int> chosen;
  for (const auto& t : o.tasks) {
    int k = c.composite ? suite.FindComposite(t) : suite.FindAtomic(t);
    if (k >= 0) {
      chosen.push_back(k);
      continue;
    }
    const bool other_kind = c.composite ? suite.FindAtomic(t) >= 0 : suite.FindComposite(t) >= 0;
    const bool taken = other_kind && std::any_of(all.begin(), all.end(), [&](const Condition& x) {
                         return x.composite != c.composite;
                       });
    if (taken) continue;
    return Status::InvalidArgument("--tasks: '" + t + "' is not " + (c.composite ? "a composite" : "an atomic") +
                                   " task of " + suite.path +
                                   (c.composite ? " (atomic tasks need --condition baseline|fixed:ASPECT|random|instructor)"
                                                : " (composite tasks need --condition fix|dynamic|dynamic-instructor)"));
  }
  const size_t count = c.composite ? suite.composite.size() : suite.atomic.size();
  if (o.tasks.empty())
    for (size_t k = 0; k < count; ++k) chosen.push_back(static_cast<int>(k));
  if (chosen.empty())
    return Status::InvalidArgument(suite.path + ": no " + (c.composite ? "composite" : "atomic") +
                                   " task selected for --condition " + c.results_name);
  return chosen;
}

// Episodes in (condition, task, seed, episode) order.
Result<std::vector<EpisodeSpec>> MakeSpecs(const EvalOptions& o, const sample::TaskSuite& suite,
                                           const std::vector<Condition>& conditions) {
  const int seeds = o.seeds > 0 ? o.seeds : suite.seeds;
  const int episodes = o.episodes > 0 ? o.episodes : suite.episodes;
  std::vector<EpisodeSpec> specs;
  for (size_t ci = 0; ci < conditions.size(); ++ci) {
    const Condition& c = conditions[ci];
    DEMIAN_ASSIGN_OR_RETURN(std::vector<int> chosen, ChosenTasks(o, suite, c, conditions));
    if (o.training_layouts && c.composite)
      return Status::InvalidArgument("--training-layouts applies to atomic tasks (demian sample records no composite)");
    for (size_t position = 0; position < chosen.size(); ++position) {
      const int k = chosen[position];
      for (int seed = o.first_seed; seed < o.first_seed + seeds; ++seed) {
        for (int e = 0; e < episodes; ++e) {
          EpisodeSpec s;
          s.index = static_cast<int>(specs.size());
          s.condition = static_cast<int>(ci);
          s.composite = c.composite;
          s.task_index = k;
          if (c.composite) {
            s.name = suite.composite[k].name;
            s.text = suite.composite[k].text;
            s.phases = suite.composite[k].phases;
            s.step_limit = suite.composite[k].step_limit;
          } else {
            s.name = suite.atomic[k].name;
            s.text = suite.atomic[k].text;
            s.phases = {k};
            s.step_limit = suite.atomic[k].step_limit;
          }
          if (o.step_limit > 0) s.step_limit = o.step_limit;
          s.seed = seed;
          s.episode = e;
          // demian sample cycles through its --tasks: episode i does the (i mod K)-th of K.
          if (o.training_layouts) s.sample_episode = e * static_cast<int>(chosen.size()) + static_cast<int>(position);
          s.id = fmt::format("{}_{}_s{}_e{:03d}", FileSafe(s.name), FileSafe(c.results_name), seed, e);
          specs.push_back(std::move(s));
        }
      }
    }
  }
  return specs;
}

// "a,b,c" -> conditions, each once.
Result<std::vector<Condition>> ParseConditions(const std::string& list, const std::string& label) {
  std::vector<Condition> out;
  std::stringstream ss(list);
  for (std::string item; std::getline(ss, item, ',');) {
    if (item.empty()) continue;
    DEMIAN_ASSIGN_OR_RETURN(Condition c, ParseCondition(item, label));
    for (const auto& x : out)
      if (x.results_name == c.results_name)
        return Status::InvalidArgument("--condition lists '" + c.results_name + "' twice");
    out.push_back(std::move(c));
  }
  if (out.empty()) return Status::InvalidArgument("--condition is empty");
  return out;
}

std::string JsonlPathFor(const std::string& csv) {
  fs::path p(csv);
  return (p.parent_path() / (p.stem().string() + ".jsonl")).string();
}

std::string AttentionPathFor(const std::string& csv) {
  fs::path p(csv);
  return (p.parent_path() / (p.stem().string() + ".attention.json")).string();
}

Json AttentionJson(const EvalOptions& o, const std::vector<EpisodeOutcome>& outcomes) {
  Json episodes = Json::array();
  for (const auto& out : outcomes) {
    Json e = {{"task", out.spec.text}, {"task_name", out.spec.name}, {"condition", out.condition},
              {"seed", out.spec.seed}, {"episode", out.spec.episode}, {"success", out.success}};
    e["step"] = out.attention_step >= 0 ? Json(out.attention_step) : Json(nullptr);
    e["prompt"] = out.attention_step >= 0 ? Json(out.attention_prompt) : Json(nullptr);
    if (!out.attention) {
      e["attention"] = nullptr;
    } else {
      const AttentionReply& a = *out.attention;
      const size_t n = a.tokens.size();
      Json per_head = Json::array();
      for (int l = 0; l < a.layers; ++l) {
        Json layer = Json::array();
        for (int h = 0; h < a.heads; ++h) {
          const size_t at = (static_cast<size_t>(l) * a.heads + h) * n;
          layer.push_back(std::vector<float>(a.per_head.begin() + at, a.per_head.begin() + at + n));
        }
        per_head.push_back(layer);
      }
      e["attention"] = {{"tokens", a.tokens}, {"kinds", a.kinds}, {"layers", a.layers},
                        {"heads", a.heads},   {"mean", a.mean},   {"per_head", per_head}};
    }
    episodes.push_back(e);
  }
  return {{"attention_at", o.attention_at}, {"policy", o.policy}, {"episodes", episodes}};
}

}  // namespace

Json EvalSummary::ToJson() const {
  Json j;
  j["episodes"] = episodes;
  j["failures_with_error"] = failures_with_error;
  j["interrupted"] = interrupted;
  j["wall_s"] = std::round(wall_s * 1000) / 1000;
  j["episodes_per_s"] = wall_s > 0 ? std::round(episodes / wall_s * 1000) / 1000 : 0.0;
  const double steps = std::max<int64_t>(1, timing.steps);
  j["steps"] = timing.steps;
  j["requests"] = timing.requests;
  j["ms_per_step"] = {{"render", std::round(timing.render_s / steps * 1e6) / 1e3},
                      {"physics", std::round(timing.physics_s / steps * 1e6) / 1e3},
                      {"policy", std::round(timing.policy_s / steps * 1e6) / 1e3}};
  j["results"] = csv;
  j["log"] = jsonl;
  if (!attention.empty()) j["attention"] = attention;
  j["per_condition"] = per_condition;
  return j;
}

Result<EvalSummary> RunEvaluation(const EvalOptions& o) {
  if (o.policy.empty()) return Status::InvalidArgument("--policy ws://HOST:PORT is required");
  if (o.out.empty()) return Status::InvalidArgument("--out is required");
  if (o.width < 16 || o.height < 16 || o.width > 1024 || o.height > 1024 || o.width % 2 || o.height % 2)
    return Status::InvalidArgument(fmt::format("camera {}x{}: width and height must be even and in [16, 1024]", o.width, o.height));
  if (o.replan_steps < 1) return Status::InvalidArgument("--replan-steps must be positive");
  if (o.fps < 5 || o.fps > 60) return Status::InvalidArgument("--fps must be in [5, 60]");
  DEMIAN_ASSIGN_OR_RETURN(sample::TaskSuite suite, sample::LoadTaskSuite(o.suite));
  DEMIAN_ASSIGN_OR_RETURN(std::vector<Condition> conditions, ParseConditions(o.condition, o.label));
  DEMIAN_ASSIGN_OR_RETURN(std::vector<EpisodeSpec> specs, MakeSpecs(o, suite, conditions));
  std::error_code ec;
  if (fs::path(o.out).has_parent_path()) fs::create_directories(fs::path(o.out).parent_path(), ec);
  if (!o.record_dir.empty()) {
    fs::create_directories(o.record_dir, ec);
    if (ec) return Status::Io(o.record_dir + ": cannot create: " + ec.message());
  }
  EvalSummary summary;
  summary.csv = o.out;
  summary.jsonl = JsonlPathFor(o.out);
  std::vector<std::string> names;
  for (const auto& c : conditions) names.push_back(c.results_name);
  DEMIAN_ASSIGN_OR_RETURN(auto sink, Sink::Open(summary.csv, summary.jsonl, o.append, names));

  Shared shared;
  shared.options = &o;
  shared.suite = &suite;
  shared.conditions = conditions;
  shared.specs = std::move(specs);
  shared.sink = sink.get();
  int jobs = o.jobs > 0 ? o.jobs : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  jobs = std::min<int>(jobs, static_cast<int>(shared.specs.size()));
  const auto start = Clock::now();
  std::vector<std::unique_ptr<InFlight>> slots;
  for (int k = 0; k < jobs; ++k) slots.push_back(std::make_unique<InFlight>());
  std::vector<std::unique_ptr<Worker>> workers;
  {
    Watchdog watchdog(&slots, o.stop);
    std::vector<std::thread> threads;
    for (int k = 0; k < jobs; ++k) {
      workers.push_back(std::make_unique<Worker>(&shared, slots[k].get()));
      threads.emplace_back([w = workers.back().get()] { w->Run(); });
    }
    for (auto& t : threads) t.join();
  }
  summary.wall_s = Seconds(Clock::now() - start);
  DEMIAN_RETURN_IF_ERROR(sink->Finish());
  if (!shared.worker_error.ok()) return shared.worker_error;
  if (!o.record_dir.empty()) DEMIAN_RETURN_IF_ERROR(WriteRecordIndex(o.record_dir, sink->Lines()));
  if (o.attention_at >= 0) {
    summary.attention = AttentionPathFor(o.out);
    const std::string text = AttentionJson(o, sink->outcomes()).dump() + "\n";
    const std::string tmp = summary.attention + ".tmp";
    {
      std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
      f << text;
      if (!f) return Status::Io(tmp + ": write failed");
    }
    fs::rename(tmp, summary.attention, ec);
    if (ec) return Status::Io(summary.attention + ": cannot replace: " + ec.message());
  }
  for (const auto& w : workers) {
    summary.timing.steps += w->timing().steps;
    summary.timing.requests += w->timing().requests;
    summary.timing.render_s += w->timing().render_s;
    summary.timing.physics_s += w->timing().physics_s;
    summary.timing.policy_s += w->timing().policy_s;
  }
  summary.interrupted = sink->outcomes().size() < shared.specs.size();
  summary.per_condition = Json::object();
  for (const auto& name : names) summary.per_condition[name] = Json::object();
  std::map<std::pair<std::string, std::string>, std::vector<int>> reached;
  for (const auto& out : sink->outcomes()) {
    ++summary.episodes;
    if (!out.error.empty()) ++summary.failures_with_error;
    Json& t = summary.per_condition[out.condition][out.spec.text];
    if (t.is_null()) t = {{"successes", 0}, {"trials", 0}};
    t["successes"] = t["successes"].get<int>() + (out.success ? 1 : 0);
    t["trials"] = t["trials"].get<int>() + 1;
    auto& r = reached[{out.condition, out.spec.text}];
    r.resize(out.spec.phases.size(), 0);
    for (int k = 0; k < out.phases_reached; ++k) ++r[k];
  }
  for (auto& [condition, tasks] : summary.per_condition.items()) {
    for (auto& [task, t] : tasks.items()) {
      const double trials = t["trials"].get<int>();
      t["sr"] = std::round(t["successes"].get<int>() / trials * 1000) / 1000;
      const auto& r = reached[{condition, task}];
      if (r.size() > 1) {
        Json phases = Json::array();
        for (int n : r) phases.push_back(std::round(n / trials * 1000) / 1000);
        t["phase_sr"] = phases;
      }
    }
  }
  summary.per_task = summary.per_condition[names.front()];
  return summary;
}

}  // namespace demian::rollout
