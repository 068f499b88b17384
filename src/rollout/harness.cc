#include "rollout/harness.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include <fmt/format.h>

#include "common/file.h"
#include "common/log.h"
#include "rollout/episodes.h"
#include "rollout/ground_truth.h"
#include "rollout/outcome_files.h"
#include "rollout/protocol.h"
#include "rollout/record.h"
#include "sample/render.h"
#include "sample/sample.h"
#include "sample/sim.h"
#include "sample/tasks.h"
#include "serve/openpi_client.h"

namespace demian::rollout {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using Json = nlohmann::ordered_json;

namespace {

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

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

struct Shared {
  const EvalOptions* options = nullptr;
  const sample::TaskSuite* suite = nullptr;
  std::vector<Condition> conditions;
  std::vector<EpisodeSpec> specs;
  std::atomic<size_t> next{0};
  OutcomeFiles* sink = nullptr;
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
    const std::string& aspect = c.kind == PromptKind::kRandom ? RandomAspect(s) : c.aspect;
    DEMIAN_ASSIGN_OR_RETURN(std::string text, ground_truth_->Annotate(*sim_, suite_.atomic[s.task_index], s.task_index,
                                                                      layout, o_.fps, aspect));
    return s.text + " " + text;
  }

  EpisodeOutcome RunEpisode(const EpisodeSpec& spec) {
    const sample::Layout layout = LayoutFor(suite_, spec);
    EpisodeOutcome out = RunAttempts(spec, layout);
    out.layout = sample::LayoutJson(layout);
    return out;
  }

  EpisodeOutcome RunAttempts(const EpisodeSpec& spec, const sample::Layout& layout) {
    EpisodeOutcome best;
    best.spec = spec;
    best.condition = shared_->conditions[spec.condition].results_name;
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
  DEMIAN_ASSIGN_OR_RETURN(auto sink, OutcomeFiles::Open(summary.csv, summary.jsonl, o.append, names));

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
    DEMIAN_RETURN_IF_ERROR(WriteFileAtomically(summary.attention, AttentionJson(o, sink->outcomes()).dump() + "\n"));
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
