// report.h — paper-style success-rate tables from RESULTS (Table 1), in Markdown, LaTeX, CSV and
// JSON. Built by report.cc, rendered by report_render.cc.
//
// A Report has one block per architecture (VLA, WAM, ... in results order; one unnamed block
// when the results have none). Each block has the condition rows present, in the paper's order
// (baseline, physical_motion, scene_composition, arm_pose, reasoning, instructor, random, then
// any other), and the per-task oracle row; columns come from the suite (suite.h).
//
// Rules (SPEC.md §8), applied on the two-decimal display values so that ties as printed are
// all marked (the paper underlines .18/.18/.18 in the WAM Avg. column although the exact
// means differ):
//   underline  per-column best among the five training-time rows;
//   bold       per-column best among the five and the instructor (random is not a contender);
//   oracle     task column: max over the five training-time rows (never the instructor);
//              summary column: mean of its constituents' oracles.
// Values are exact (ratio.h) and rounded half up only when printed.
//
// Comparisons per block: every row's delta vs baseline per column; instructor - random;
// oracle - instructor; the headline column (the last summary column, e.g. Avg.) names the best
// fixed aspect and the oracle gap over it.
//
// Warnings (also in the JSON): a task key with no row for a condition the block has; a suite
// column whose task key is absent; a reported "oracle" row in the input that differs from the
// computed one or is exceeded by a training-time row; values that look like percent read as
// fractions or vice versa.
//
// Intervals: when cells carry episode counts, the Markdown and JSON outputs add k/n and the 95%
// Wilson score interval of each cell (WilsonInterval, intervals.h), so differences can be read
// against noise.
//
// Paired differences: when the results are per-episode rows with seed and episode columns, every
// row's cell (the learned and embedded instructors, random and the oracle included) is compared
// with the baseline cell of its block on the same episodes (same task key, seed and episode: the
// same layout) by an exact McNemar test (PairedMcNemar, intervals.h): the difference is
// (better - worse) / pairs over the paired episodes, its 95% interval the exact conditional one,
// and an interval that covers 0 is reported as "no detectable difference". Summary columns pool
// their tasks' pairs; the oracle's task cells use the episodes of the row the oracle took.
//
// Markers: where every contender of a column prints the same value (two or more cells, all
// tied), none is marked.
//
// Composite suites make a CompositeReport instead (composite.h).
//
// Thread-safety: values and pure functions. Errors: InvalidArgument when the suite cannot be
// resolved against the results or when no row has a value.
#pragma once

#include <optional>
#include <utility>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"
#include "results/intervals.h"
#include "results/ratio.h"
#include "results/results.h"
#include "results/suite.h"

namespace demian::results {

// How the paired differences are computed, as printed in the report.
inline constexpr const char* kPairedMethod =
    "exact McNemar test (two-sided binomial test on the discordant episode pairs; exact conditional 95% "
    "interval of the paired difference)";

struct ReportCell {
  std::optional<Ratio> value;
  // Episode counts behind the value, when every constituent record has them (per-episode or
  // count rows): task columns sum their task keys, summary columns pool their constituents (for
  // equal trials per task the pooled rate is the mean). Not set for the oracle row.
  std::optional<int64_t> successes, trials;
  bool underline = false;
  bool bold = false;
  std::optional<Ratio> delta;  // value - baseline, when both exist (not for the baseline row)
  // vs the baseline on the same episodes, when both cells have per-episode rows that pair up
  // (not for the baseline row).
  std::optional<PairedComparison> paired;
};

struct ReportRow {
  std::string condition;  // canonical, or "oracle"
  std::string label;      // display name
  std::vector<ReportCell> cells;  // one per column
};

// A named per-column comparison (e.g. "instructor - random").
struct ReportComparison {
  std::string name;
  std::vector<std::optional<Ratio>> values;
};

struct ReportBlock {
  std::string architecture;
  std::vector<ReportRow> rows;  // condition rows
  ReportRow oracle;
  std::vector<std::string> oracle_sources;  // per task column: the condition the oracle took ("" otherwise)
  std::vector<ReportComparison> comparisons;
  // Headline (last summary column, if any):
  int headline = -1;                    // column index or -1
  std::vector<std::string> best_fixed;  // aspect(s) with the best headline value (display ties)
  std::optional<Ratio> best_fixed_value;
  std::optional<Ratio> oracle_gap;      // oracle - best fixed, headline column
};

struct Report {
  Suite suite;
  std::vector<SuiteColumn> columns;
  std::vector<ReportBlock> blocks;
  std::vector<std::string> warnings;
};

struct ReportOptions {
  Units units = Units::kFraction;  // how the results were read, for the percent heuristic
};

Result<Report> BuildReport(const Results& results, const Suite& suite, const ReportOptions& options = {});

std::string ReportToMarkdown(const Report& report);
std::string ReportToLatex(const Report& report);
std::string ReportToCsv(const Report& report);
nlohmann::json ReportToJson(const Report& report);

}  // namespace demian::results
