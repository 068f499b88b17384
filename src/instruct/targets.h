// targets.h — from the reward table w(task, aspect) to what the instructor should say.
//
// Two pieces shared by the SFT builder, the embedded instructor and its evaluation:
//
//   TaskMatcher     maps a dataset's task descriptions to the reward table's task keys. RESULTS
//                   files name tasks their own way ("PickPlaceCounterToCabinet") while datasets
//                   carry descriptions ("pick the cube and place it in the bowl"), so the match is,
//                   in order: an explicit --task-map entry {results_task: dataset_task_text}, an
//                   exact key match, a case-insensitive match (surrounding whitespace ignored).
//                   No fuzzy matching here: a wrong silent match would train on the wrong rewards.
//                   A dataset task with no match has no rewards: the SFT builder skips its
//                   episodes and reports them (uniform targets would teach the instructor to
//                   guess), the embedded instructor treats it as unseen (nearest known task).
//
//   TargetDistribution  softmax(w(task, .) / T) over the top-k aspects. Rewards enter the
//                   softmax in the stated units: kFraction uses w in [0,1], kPercent uses 100 w.
//                   The choice matters: with T = 2, fractions give a nearly uniform distribution
//                   (differences of a few hundredths), percent a peaked one (the paper's rewards are
//                   percent success rates). Top-k keeps the k highest-w aspects; ties at the cut
//                   are broken by the canonical aspect order (physical_motion, scene_composition,
//                   arm_pose, reasoning) and reported in `tie_at_cut`. top1 is k = 1 with all mass
//                   on the argmax (the paper's ablation). Abstain tasks (every aspect strictly below
//                   the baseline, results::TaskRewards::abstain) get an empty distribution.
//
// Thread-safety: values and pure functions; SampleAspect uses the caller's generator.
#pragma once

#include <map>
#include <random>
#include <string>
#include <vector>

#include "common/status.h"
#include "results/rewards.h"

namespace demian::instruct {

enum class RewardUnits { kFraction, kPercent };
// "fraction" | "percent"; InvalidArgument otherwise.
Result<RewardUnits> ParseRewardUnits(const std::string& name);

struct TargetOptions {
  double temperature = 2.0;  // > 0
  int top_k = 3;             // 1..4
  bool top1 = false;         // argmax only (deterministic)
  RewardUnits units = RewardUnits::kPercent;
};

struct AspectProbability {
  std::string aspect;
  double reward = 0;       // w as a fraction
  double probability = 0;  // in the restricted softmax
};

struct TargetDistribution {
  bool abstain = false;
  std::vector<AspectProbability> aspects;  // the kept aspects, highest w first; empty on abstain
  bool tie_at_cut = false;                 // the k-th and (k+1)-th aspects had equal w
};

// InvalidArgument for T <= 0, k outside 1..4, or a task with no aspect rewards.
Result<TargetDistribution> Distribution(const results::TaskRewards& rewards, const TargetOptions& options);

// One aspect drawn from `d` (which must not be an abstain distribution); inverse-CDF on one
// uniform draw so a seed reproduces the sequence.
const std::string& SampleAspect(const TargetDistribution& d, std::mt19937_64& rng);

// The argmax aspect(s) of w for a task (ties listed in canonical order).
std::vector<std::string> BestAspects(const results::TaskRewards& rewards);

class TaskMatcher {
 public:
  // `task_map_path` may be empty. Errors: NotFound/Corrupt for the map file; InvalidArgument
  // when the map names a results task the table does not hold.
  static Result<TaskMatcher> Make(const results::RewardTable& table, const std::string& task_map_path);

  // The reward row for a dataset task description, or nullptr.
  const results::TaskRewards* Match(const std::string& dataset_task) const;
  const results::RewardTable& table() const { return *table_; }

 private:
  const results::RewardTable* table_ = nullptr;                  // not owned; outlives the matcher
  std::map<std::string, std::string> mapped_;                 // dataset text -> results task
  std::map<std::string, std::string> folded_;                 // folded results task -> results task
};

// Lower-cased, surrounding whitespace trimmed, inner runs of whitespace collapsed.
std::string FoldTask(const std::string& text);

}  // namespace demian::instruct
