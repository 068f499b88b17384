// episode.h — what the proxy decides per episode, with no networking: when to ask the
// instructor, which prompt each request carries, when a composite task moves to its next phase,
// and the numbers of the seed's async-vs-sync table (injected step and time).
//
// An episode starts with a new connection, a change of the client's task prompt, or a
// `demian/reset` key in the observation. Every request is an action-chunk boundary (openpi
// clients replan every N executed actions), so "the next chunk boundary after the answer" is
// simply the next request.
//
// Composite tasks (a PhaseTable maps a composite task to its atomic instructions):
//   fix                 the composite description throughout (plus the annotation, if any)
//   dynamic             the atomic instruction of the current phase (plus the annotation the
//                       instructor gives for that atomic instruction, unless the mode is off)
//   dynamic-instructor  the instructor's answer for the current phase replaces the prompt (so it
//                       carries the phase's instruction: store_source.h); the composite
//                       description until it arrives or when it abstains
// The phase advances when the trigger fires: a done-flag in the previous policy reply at or above
// a threshold and/or a truthy boolean in the observation (both required by default when both
// keys are configured, as in the seed: done-flag and a lenient environment condition).
//
// Thread-safety: none; the proxy touches an Episode only on its connection's strand.
#pragma once

#include <chrono>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"

namespace demian::serve {

using Clock = std::chrono::steady_clock;

enum class InjectionMode { kAsync, kSync, kOff };
enum class CompositeMode { kFix, kDynamic, kDynamicInstructor };

Result<InjectionMode> ParseInjectionMode(const std::string& s);
Result<CompositeMode> ParseCompositeMode(const std::string& s);
const char* ToString(InjectionMode m);
const char* ToString(CompositeMode m);

// Composite task -> its atomic instructions, from a JSON object {"task": ["step 1", ...], ...}.
struct PhaseTable {
  std::map<std::string, std::vector<std::string>> tasks;
  // Errors: NotFound / Corrupt naming the file, InvalidArgument for an empty phase list.
  static Result<PhaseTable> Load(const std::string& path);
  static Result<PhaseTable> Parse(const std::string& json_text, const std::string& name);
};

struct TriggerOptions {
  std::string done_key;            // reply key of the policy's done-flag ("" = not used)
  double done_threshold = 0.5;     // the flag fires at or above this
  std::string observation_key;     // observation key of a boolean condition ("" = not used)
  bool require_all = true;         // both configured: require both (true) or either (false)
  bool configured() const { return !done_key.empty() || !observation_key.empty(); }
};

struct EpisodeConfig {
  InjectionMode mode = InjectionMode::kAsync;
  CompositeMode composite = CompositeMode::kFix;
  const PhaseTable* phases = nullptr;  // not owned; may be null
  TriggerOptions trigger;
  int replan_steps = 0;  // actions executed per request; 0 = the reply's action horizon
};

// A question the episode wants put to the instructor.
struct AskRequest {
  int ask_id = 0;
  std::string task;   // text the instructor sees as the task
  int phase = -1;     // composite phase asked for (dynamic-instructor), else -1
  int phase_count = 0;
};

class Episode {
 public:
  Episode(const EpisodeConfig& config, int64_t connection, int64_t index, std::string task, Clock::time_point start);

  const std::string& task() const { return task_; }
  int64_t requests() const { return requests_; }

  // Called for each request before it is forwarded. `observation_trigger` is the value of the
  // trigger key in this observation, if present. Returns the question to ask now, if any (the
  // episode's first request, and each new phase when phases are asked for).
  std::optional<AskRequest> BeginRequest(Clock::time_point now, std::optional<bool> observation_trigger);

  // True when, in sync mode, the current request must wait for the pending answer.
  bool MustWait() const;

  // The prompt the current request carries upstream.
  std::string PromptToSend() const;

  // Called when the current request is forwarded with PromptToSend(); records the injection.
  void OnForwarded(Clock::time_point now);

  // Called with the policy's reply to the current request: the action horizon (first dimension of
  // "actions") and the done-flag value, when present.
  void OnReply(std::optional<int64_t> horizon, std::optional<double> done_value);

  // An answer for question `ask_id`. Returns false when the question is no longer current
  // (answered after a timeout, or for an earlier phase). Failures are counted, not fatal.
  bool OnAnswer(int ask_id, const Result<std::optional<std::string>>& answer, Clock::time_point now);
  // The time limit for question `ask_id` passed. Returns false when it was already answered.
  bool OnAskTimeout(int ask_id, Clock::time_point now);

  void RecordOverhead(double microseconds);

  // The metrics line for this episode (see docs/serve.md for the fields).
  nlohmann::json Metrics(const std::string& end_reason, Clock::time_point now) const;

  // Summary inputs.
  std::optional<int64_t> injected_step() const { return injected_step_; }
  std::optional<double> injected_wall_seconds() const { return injected_wall_s_; }
  std::optional<double> first_latency_seconds() const;
  const std::string& first_status() const;
  const std::vector<float>& overheads_us() const { return overhead_us_; }

 private:
  enum class AskState { kPending, kAnswered, kAbstained, kFailed, kTimedOut };
  struct Ask {
    int id = 0;
    int phase = 0;
    AskState state = AskState::kPending;
    std::string annotation;
    std::string error;
    Clock::time_point asked_at;
    std::optional<double> latency_s;
  };
  struct PhaseSwitch {
    int phase = 0;
    int64_t request = 0;
    int64_t step = 0;
    double wall_s = 0;
  };

  bool composite() const { return phase_list_ != nullptr; }
  bool Dynamic() const;
  bool AsksPerPhase() const;
  std::optional<AskRequest> MakeAsk(Clock::time_point now);
  const Ask* CurrentAsk() const { return asks_.empty() ? nullptr : &asks_.back(); }
  static const char* StateName(AskState s);

  EpisodeConfig config_;
  int64_t connection_;
  int64_t index_;
  std::string task_;
  Clock::time_point start_;
  const std::vector<std::string>* phase_list_ = nullptr;

  int64_t requests_ = 0;        // requests begun so far (the current one included)
  int64_t actions_before_ = 0;  // actions executed before the current request
  bool horizon_unknown_ = false;
  std::optional<int64_t> last_horizon_;
  bool done_seen_ = false;      // the latest reply carried a done-flag over the threshold
  int phase_ = 0;
  std::vector<PhaseSwitch> switches_;
  std::vector<Ask> asks_;
  int next_ask_id_ = 1;

  std::optional<int64_t> injected_request_;
  std::optional<int64_t> injected_step_;
  std::optional<double> injected_wall_s_;
  std::vector<float> overhead_us_;
};

}  // namespace demian::serve
