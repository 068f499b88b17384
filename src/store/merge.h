// merge.h — joining shard stores (`demian merge`): what each store holds, whether they belong to
// the same run, and the merge itself with per-shard counts.
//
// Shards of one run (`demian annotate --shard I/N` with the same dataset, backend, model and
// prompts) merge into a store equal to a single-process run's. Stores of different runs usually
// should not be joined by accident: MergeStores refuses, naming what differs, when the inputs
// (and the output store, when it already holds rows) disagree on
//   * the datasets their segments come from (segments.dataset_id),
//   * the annotation runs (backend/model pairs), or
//   * the prompt versions (the prompt hash of an aspect both stores annotated),
// unless `allow_mixed` is set. A store without rows (an empty shard) agrees with anything.
//
// Thread-safety: functions open their own connections; one merge into a given output at a time
// (DuckDB locks the output file).
#pragma once

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "common/status.h"

namespace demian::store {

// What a store file holds, read without modifying it.
struct StoreProfile {
  std::string path;
  int64_t segments = 0;
  int64_t annotations = 0;
  std::map<std::string, int64_t> by_status;                 // ok, failed, abstained, unavailable
  std::set<std::string> datasets;                           // dataset ids of its segments
  std::set<std::string> runs;                               // "backend/model"
  std::map<std::string, std::set<std::string>> prompts;     // aspect -> prompt hashes
};

// kNotFound when `path` does not exist; kCorrupt when it is not a DeMiAn store.
Result<StoreProfile> ProfileStore(const std::string& path);

// OK when `candidate` may be merged with `reference`; otherwise kInvalidArgument naming what
// differs (datasets, runs, or the prompt hash of an aspect) and the two stores.
Status CheckMergeable(const StoreProfile& reference, const StoreProfile& candidate);

struct MergeOptions {
  bool allow_mixed = false;  // merge stores of different datasets/runs/prompt versions anyway
};

struct MergeReport {
  std::vector<StoreProfile> inputs;  // per input store, before merging
  int64_t segments = 0;              // in the output afterwards
  int64_t annotations = 0;
  // Rows present in more than one input (or already in the output): sum of inputs - added.
  int64_t overlapping_segments = 0;
  int64_t overlapping_annotations = 0;
};

// Checks every input against the first store holding rows (the output itself when it already
// does), then upserts all inputs into `out` (created if absent). Nothing is written when the
// check refuses.
Result<MergeReport> MergeStores(const std::string& out, const std::vector<std::string>& inputs,
                                const MergeOptions& options = {});

// The report as one JSON object (what `demian merge` prints on stdout).
std::string MergeReportJson(const MergeReport& report);

}  // namespace demian::store
