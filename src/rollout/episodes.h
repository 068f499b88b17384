// episodes.h — the plan of a `demian eval` run: its conditions, its episodes, their layouts.
//
// INTERNAL to src/rollout/ (harness.cc and outcome_files.cc); the public interface is
// rollout/harness.h. What each condition means is documented there.
//
// ParseConditions reads --condition ("a,b,c", each once); MakeSpecs lists every episode in
// (condition, task, seed, episode) order; LayoutFor lays an episode out — from the evaluation
// stream (seeded apart from `demian sample`'s, so test layouts never coincide with training
// ones) or, with --training-layouts, as `demian sample` laid out its demonstration.
// EpisodeOutcome is what an episode's run yields and the results files record.
//
// Thread-safety: plain values and pure functions.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"
#include "rollout/harness.h"
#include "rollout/protocol.h"
#include "sample/scene.h"
#include "sample/tasks.h"

namespace demian::rollout {

enum class PromptKind { kTask, kFixed, kRandom, kComposite };

struct Condition {
  PromptKind kind = PromptKind::kTask;
  std::string aspect;       // kFixed
  std::string results_name; // the condition column
  bool composite = false;
};

// "a,b,c" -> conditions, each once. `label` names the composite conditions (LABEL-MODE).
Result<std::vector<Condition>> ParseConditions(const std::string& list, const std::string& label);

struct EpisodeSpec {
  int index = 0;            // position in the run's list
  int condition = 0;        // index into the run's conditions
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
  nlohmann::ordered_json progress;
  // Where things were (sample::LayoutJson): the episode's objects and fixtures with their positions.
  nlohmann::ordered_json layout;
  int attention_step = -1;                // control step of the attention request (-1: none sent)
  std::string attention_prompt;
  std::optional<AttentionReply> attention;  // the reply's, when it had one
};

// Episodes in (condition, task, seed, episode) order; InvalidArgument for a --tasks name that no
// condition of the run can take.
Result<std::vector<EpisodeSpec>> MakeSpecs(const EvalOptions& o, const sample::TaskSuite& suite,
                                           const std::vector<Condition>& conditions);

// The layout of episode `s` (see above).
sample::Layout LayoutFor(const sample::TaskSuite& suite, const EpisodeSpec& s);

// The aspect a `random` condition shows episode `s`, drawn from (task, seed, episode).
const std::string& RandomAspect(const EpisodeSpec& s);

}  // namespace demian::rollout
