// suite.h — which columns a report shows and how family summaries are computed.
//
// The paper summarises the same MolmoSpaces benchmarks two ways (main table: Pick = mean of
// Std and Hard, NextTo = ID only; detail table: Pick = mean of Std/Hard/OOD, NextTo = mean of
// ID/OOD), so the rules are data, in suite files (suites/*.json, overridable with a path):
//
//   {"name": "molmospaces", "title": "...", "kind": "table",
//    "columns": [
//      {"name": "Pick", "header": "Pick (Avg of Std/Hard)", "from": ["Pick/Std", "Pick/Hard"]},
//      ...
//      {"name": "Avg.", "summary_of": ["Pick", "P+P", "NextTo", "Color"]}]}
//
// A column with "from" is a task column: its value is the unweighted mean of those task keys
// ("task" or "task/split" as in results.h) and its oracle is the column-wise max over the five
// training-time rows. A column with "summary_of" averages other columns (named earlier) and its
// oracle is the mean of their oracles (so an Avg. oracle is the mean of per-task bests, as in
// the paper). "all_tasks": true adds one task column per task key of the results (in order),
// before the listed columns; "average": "Avg." appends a summary of every task column.
// "group" labels a header group (the detail table's "Pick" over Std/Hard/OOD/Avg.).
// "tasks" / "composites" ([{"name", "text"}], as suites/sample.json) give short names: a task
// column whose key is a task's text is headed by its name, and reports print the legend;
// "tasks_from": "sample" borrows another suite's (sample-composite.json).
// "kind": "composite" makes a composite report: "configurations" lists the condition names in
// column order (baseline-fix, ours-fix, ...).
//
// Errors (LoadSuite/ParseSuite): NotFound for an unknown built-in name or missing file, Corrupt
// for bad JSON, InvalidArgument for a column without from/summary_of or a summary naming an
// unknown column. Thread-safety: values and pure functions.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"

namespace demian::results {

// A task's short name and full text (the texts of a legend): suites/sample.json's "tasks" and
// "composites" entries {"name", "text", ...}.
struct SuiteTask {
  std::string name;  // "pick_red_green"
  std::string text;  // "pick up the red cube and place it on the green pad"
};

struct SuiteColumn {
  std::string name;
  std::string header;  // display label; defaults to name
  std::string group;   // optional header group
  std::vector<std::string> from;        // task column: task keys averaged
  std::vector<std::string> summary_of;  // summary column: other column names averaged
  bool IsSummary() const { return !summary_of.empty(); }
};

struct Suite {
  std::string name = "default";
  std::string title;
  std::string kind = "table";  // "table" or "composite"
  bool all_tasks = false;
  std::string average;  // "" = none
  std::vector<SuiteColumn> columns;
  std::vector<std::string> configurations;  // composite column order (canonical names)
  // Short names of the tasks the results call by their text: "tasks" and "composites" of this
  // file, then those of the suite named by "tasks_from" (LoadSuite only).
  std::vector<SuiteTask> legend;
};

// The label tables and plots use for a task key: the legend's short name when the key (or, for
// "task/split", its task) is a legend text ("pick_red_green", "pick_red_green/Std"), else the key.
std::string TaskLabel(const Suite& suite, const std::string& task_key);

// The suite used without --suite: every task a column, plus "Avg.".
Suite DefaultSuite();
Result<Suite> ParseSuite(const nlohmann::json& j, const std::string& name);
// `name_or_path`: a built-in name (robocasa, molmospaces, molmospaces-detail, composite) looked
// up as <DataDir()>/suites/<name>.json, or a path to a suite file.
Result<Suite> LoadSuite(const std::string& name_or_path);

// Expands all_tasks/average against the task keys of one block of results and checks that every
// summary names an earlier column. Returns the concrete column list.
Result<std::vector<SuiteColumn>> ResolveColumns(const Suite& suite, const std::vector<std::string>& task_keys);

}  // namespace demian::results
