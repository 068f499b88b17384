// composite.h — the report of a composite suite (suite.h kind "composite"; the seed's long-horizon
// tasks): per architecture and configuration, the mean over tasks of phase-k success and of
// full-task success, with the per-row best bold (display ties; none when all tie), the per-task
// full-task success, and, when the rows carry episode counts, the pooled counts and their 95%
// Wilson intervals (intervals.h). Rendered as Markdown, LaTeX, CSV or JSON.
//
// Warnings: a task with no row for a configuration; a row without phase data; a phase whose
// success exceeds the previous phase's (milestones are cumulative).
//
// Thread-safety: values and pure functions. Errors: InvalidArgument when no block has a value.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "common/status.h"
#include "results/ratio.h"
#include "results/results.h"
#include "results/suite.h"

namespace demian::results {

struct CompositeBlock {
  std::string architecture;
  std::vector<std::string> configurations;  // columns
  std::vector<std::string> metrics;         // "phase-1", ..., "full-task"
  // values[metric][configuration]: mean over tasks; nullopt when no task has it.
  std::vector<std::vector<std::optional<Ratio>>> values;
  std::vector<std::vector<bool>> bold;  // per-metric best (display ties)
  std::vector<std::string> tasks;
  std::vector<std::vector<std::optional<Ratio>>> full_by_task;  // [task][configuration]
  // Successes and episodes, when every task's row of the configuration carries episode counts
  // (per-episode results): counts[metric][configuration] pooled over the tasks,
  // full_counts_by_task[task][configuration]. The Markdown prints their 95% Wilson intervals.
  std::vector<std::vector<std::optional<std::pair<int64_t, int64_t>>>> counts;
  std::vector<std::vector<std::optional<std::pair<int64_t, int64_t>>>> full_counts_by_task;
};

struct CompositeReport {
  Suite suite;
  std::vector<CompositeBlock> blocks;
  std::vector<std::string> warnings;
};

Result<CompositeReport> BuildCompositeReport(const Results& results, const Suite& suite);
std::string CompositeToMarkdown(const CompositeReport& report);
std::string CompositeToLatex(const CompositeReport& report);
std::string CompositeToCsv(const CompositeReport& report);
nlohmann::json CompositeToJson(const CompositeReport& report);

}  // namespace demian::results
