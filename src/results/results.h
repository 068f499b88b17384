// results.h — rollout outcomes (success rates per task and condition) read from CSV or JSONL.
//
// This is the input of `demian rewards`, `demian report` and the instructor's SFT builder. A
// RESULTS file holds one of three row shapes, chosen per row by which columns are filled:
//
//   per episode  task, condition, success [, seed, episode] [, phases_reached]
//   counts       task, condition, successes, trials
//   rate         task, condition, sr            [, phase1, phase2, ... (composite)]
//
// plus the optional columns architecture (e.g. VLA, WAM: separate blocks of a report) and split
// (Std, Hard, OOD, ID: a benchmark variant of the task). Column names are case-insensitive;
// unknown columns are ignored. CSV follows RFC 4180 (header row, "quoted, fields", "" escapes);
// JSONL has one JSON object per line with the same keys (numbers or strings).
//
// Rows that share (architecture, task, split, condition) are aggregated: per-episode rows into
// successes/trials (a repeated (seed, episode) is an error), while two rate or count rows for the
// same key are an error, as is mixing shapes for one key. phases_reached (an integer per episode,
// how many composite milestones the episode reached) gives phase-k SR = fraction of the key's
// episodes with phases_reached >= k, for k = 1 .. max(1, the largest phases_reached).
//
// Values are exact (see ratio.h): "0.475" stays 475/1000. Rates are fractions in [0,1]; with
// Units::kPercent they are percent and divided by 100. Under kFraction a rate above 1 is an error
// that names the line ("write --units percent if the file holds percent").
//
// Conditions are canonicalised (CanonicalCondition): baseline, physical_motion,
// scene_composition, arm_pose, reasoning, instructor, random, oracle, and any other name
// (composite configurations like baseline-fix) kept lower-cased. The paper's display names are
// accepted ("Baseline (task-only)", "Physical Motion", "w/ instructor", "Per-task Best (oracle)").
// An "oracle" row is never used as data; reports compare it with the computed oracle.
//
// Errors: NotFound (file), Corrupt (unparseable CSV/JSON, with path:line), InvalidArgument (a
// value out of range or a missing column, with path:line). Ownership: Results owns its records;
// the pointer Find returns is valid while the Results lives and is not added to.
// Thread-safety: values; LoadResults is reentrant.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/aspects.h"
#include "common/status.h"
#include "results/ratio.h"

namespace demian::results {

// The four annotation aspects, in the paper's row order (common/aspects.h).
using ::demian::kAspects;
// The five training-time conditions (baseline + aspects), in row order.
inline constexpr std::string_view kTrainingConditions[] = {"baseline", "physical_motion", "scene_composition",
                                                           "arm_pose", "reasoning"};

// "Physical Motion" -> "physical_motion", "w/ instructor" -> "instructor", unknown names
// lower-cased with surrounding space trimmed. Never fails.
std::string CanonicalCondition(std::string_view name);
// The paper's row label for a canonical condition ("Physical Motion"); others unchanged.
std::string DisplayCondition(std::string_view canonical);
bool IsTrainingCondition(std::string_view canonical);
using ::demian::IsAspect;  // common/aspects.h

enum class Units { kFraction, kPercent };

struct LoadOptions {
  Units units = Units::kFraction;
  size_t max_bytes = 256u << 20;  // refuse larger files (untrusted input)
};

// One per-episode row's outcome, kept so that conditions can be compared episode by episode.
// `id` is "<seed>/<episode>" as written (the layout: the harness gives every condition the same
// layout for the same task, seed and episode), "" when the row has no episode column.
struct EpisodeOutcome {
  std::string id;
  bool success = false;
};

// One aggregated (architecture, task, split, condition) cell.
struct Record {
  std::string architecture;  // "" when the file has none
  std::string task;
  std::string split;      // "" when the file has none
  std::string condition;  // canonical
  Ratio sr;
  std::optional<int64_t> successes;  // known for per-episode and count rows
  std::optional<int64_t> trials;
  std::vector<Ratio> phase_sr;  // phase_sr[k-1] = phase-k success; empty unless composite
  std::vector<EpisodeOutcome> episodes;  // per-episode rows only, in file order
  std::string source;           // "path:line" of the first row, for messages

  // "task" or "task/split": the key a suite file refers to.
  std::string TaskKey() const { return split.empty() ? task : task + "/" + split; }
};

class Results {
 public:
  const std::vector<Record>& records() const { return records_; }
  // Non-fatal observations made while loading (e.g. ignored columns); one line each.
  const std::vector<std::string>& notes() const { return notes_; }

  // Distinct values in first-appearance order.
  std::vector<std::string> Architectures() const;
  std::vector<std::string> TaskKeys(std::string_view architecture) const;
  std::vector<std::string> Conditions(std::string_view architecture) const;
  // The record for a key, or nullptr.
  const Record* Find(std::string_view architecture, std::string_view task_key, std::string_view condition) const;

  // Used by the parsers; keeps first-appearance order.
  void Add(Record r) { records_.push_back(std::move(r)); }
  void AddNote(std::string n) { notes_.push_back(std::move(n)); }

 private:
  std::vector<Record> records_;
  std::vector<std::string> notes_;
};

// Reads a RESULTS file; the format comes from the extension (.jsonl/.ndjson/.json -> JSONL,
// anything else CSV).
Result<Results> LoadResults(const std::string& path, const LoadOptions& options = {});
// Parses RESULTS text; `name` is used in messages ("path" in "path:line").
Result<Results> ParseResultsCsv(std::string_view text, std::string_view name, const LoadOptions& options = {});
Result<Results> ParseResultsJsonl(std::string_view text, std::string_view name, const LoadOptions& options = {});

// RFC 4180 CSV: rows of fields. `line_of_row[i]` is the 1-based line where row i starts.
// Corrupt on an unterminated quote or a stray quote inside an unquoted field.
struct CsvTable {
  std::vector<std::vector<std::string>> rows;
  std::vector<size_t> line_of_row;
};
Result<CsvTable> ParseCsv(std::string_view text, std::string_view name);

}  // namespace demian::results
