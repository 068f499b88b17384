// rewards.h — the reward table w(task, aspect) the instructor is trained from.
//
// w(task, aspect) is the action policy's success rate on `task` with that fixed aspect injected;
// the baseline column is the no-annotation success rate. From it:
//   - per-task oracle: the condition(s) with the highest rate among baseline + four aspects (the
//     paper's "Per-task Best (oracle)" row); ties are all listed, never broken;
//   - best fixed aspect: the aspect(s) with the highest unweighted mean over tasks;
//   - gap = mean oracle value - best fixed mean;
//   - abstain set: tasks where every aspect present is strictly below the baseline (the
//     instructor should say nothing there).
// A RewardTable is written as `rewards.json` for the SFT builder:
//   {"units": "fraction", "architecture": "...",
//    "tasks": {task: {"baseline": .55, "aspects": {aspect: w, ...}}},
//    "abstain": [task, ...],
//    "oracle": {task: {"conditions": [...], "value": .62}},
//    "best_fixed": {"aspects": [...], "mean": .46}, "oracle_mean": .52, "gap": .06}
// and read back by LoadRewards, which also accepts a RESULTS file and computes the table.
//
// Thread-safety: values and pure functions.
#pragma once

#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"
#include "results/ratio.h"
#include "results/results.h"

namespace demian::results {

struct TaskRewards {
  std::string task;                     // task key ("task" or "task/split")
  std::optional<Ratio> baseline;        // absent when the results have no baseline row
  std::map<std::string, Ratio> aspects; // aspect -> w; only aspects present in the results
  std::vector<std::string> oracle;      // condition(s) attaining `oracle_value` (may include "baseline")
  Ratio oracle_value;
  bool abstain = false;                 // every aspect strictly below the baseline
};

struct RewardTable {
  std::string architecture;
  std::vector<TaskRewards> tasks;        // results order
  std::vector<std::string> abstain;      // task keys
  std::vector<std::string> best_fixed;   // aspect(s) with the highest mean (ties listed)
  Ratio best_fixed_mean;
  Ratio oracle_mean;
  Ratio gap;                             // oracle_mean - best_fixed_mean
  std::vector<std::string> warnings;     // e.g. a task without a baseline or missing aspects

  const TaskRewards* Find(const std::string& task) const;
};

// Computes the table for one architecture of `results`. If `architecture` is empty and the
// results hold exactly one, that one is used; several without a choice is InvalidArgument.
// InvalidArgument also when no task has any aspect.
Result<RewardTable> ComputeRewards(const Results& results, const std::string& architecture = "");

nlohmann::json RewardsToJson(const RewardTable& table);
Result<RewardTable> RewardsFromJson(const nlohmann::json& j, const std::string& name);
// A rewards.json (detected by content: an object with "tasks") or a RESULTS file.
Result<RewardTable> LoadRewards(const std::string& path, const LoadOptions& options = {},
                                const std::string& architecture = "");

// Human-readable table (Markdown) of w with the oracle and abstain marks.
std::string RewardsToMarkdown(const RewardTable& table);

}  // namespace demian::results
