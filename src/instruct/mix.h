// mix.h — policy-training datasets with the five prompt conditions: `demian mix`.
//
// Writes a LeRobot v3.0 dataset at `out` that an unchanged LeRobot/openpi loader trains on, whose
// per-frame prompt (the task string behind task_index) is, for every segment of the store:
//   baseline  the episode's task description, or
//   ASPECT    task + " " + that aspect's caption of the segment (the same prompt slot),
// drawn uniformly over the five conditions with the seed (or one fixed `condition` for the
// fixed-aspect ablation datasets). A drawn aspect without a caption for the segment falls back
// to baseline and is counted (`fallbacks`). Frames no segment covers keep the task alone.
//
// What changes: meta/tasks.parquet (one row per distinct prompt, task_index 0.. in order of first
// use; the source file's column names and pandas metadata are kept so pandas readers see the task
// strings as the index as before), the task_index column of every data parquet file (cast back
// to its original type), the `tasks` list of every meta/episodes row (the distinct prompts the
// episode uses, in frame order), total_tasks in meta/info.json. Everything else — other columns
// and their types, row order, meta/stats.json, extras/ — is copied; videos are symbolic links.
//
// Errors: InvalidArgument for a non-LeRobot-v3.0 source, a non-empty `out`, an unknown condition;
// those of the store and DuckDB otherwise (naming the file being written).
// Ownership: BuildMix opens the store read-only and the source dataset itself, and closes both
// before returning. Thread-safety: one call at a time per `out`.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "common/status.h"

namespace demian::instruct {

struct MixOptions {
  std::string store;
  std::string dataset;    // "" = the dataset root recorded in the store
  std::string out;
  uint64_t seed = 0;
  std::string condition;  // "" = uniform over the five; else baseline or an aspect
};

struct MixSummary {
  int64_t segments = 0;
  int64_t tasks = 0;                         // distinct prompts written
  int64_t fallbacks = 0;                     // drawn aspect had no caption
  std::map<std::string, int64_t> conditions; // condition -> segments (after fallback)
  int64_t data_files = 0;
};

Result<MixSummary> BuildMix(const MixOptions& options);

}  // namespace demian::instruct
