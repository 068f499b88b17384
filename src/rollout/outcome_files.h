// outcome_files.h — the files a `demian eval` run writes: the results CSV, its JSONL log, and the
// attention figure's JSON (their columns and fields are documented in rollout/harness.h).
//
// INTERNAL to src/rollout/; the harness (harness.cc) runs the episodes and hands each finished
// one to OutcomeFiles::Add.
//
// OutcomeFiles appends every outcome to both files as it arrives (flushed, so an interrupted run
// keeps what is done) and, at Finish, rewrites both in episode order through a temporary file and
// a rename. With `append` the rows an earlier run wrote stay ahead of this run's; they must not
// hold any of this run's conditions (a repeated episode is an error in `demian rewards`).
//
// Ownership: an OutcomeFiles owns its two open files. Thread-safety: Add and Finish may be
// called from any thread (one mutex); outcomes() and Lines() after Finish.
// Errors: Io when a file cannot be created or replaced; InvalidArgument when `append` meets a
// file demian eval did not write, or one that already holds a condition of this run.
#pragma once

#include <fstream>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"
#include "rollout/episodes.h"

namespace demian::rollout {

class OutcomeFiles {
 public:
  static Result<std::unique_ptr<OutcomeFiles>> Open(const std::string& csv, const std::string& jsonl, bool append,
                                                    const std::vector<std::string>& conditions);

  void Add(EpisodeOutcome o);
  Status Finish();

  // This run's outcomes, in the order they finished (after Finish: in episode order).
  const std::vector<EpisodeOutcome>& outcomes() const { return done_; }
  // The per-episode log objects, earlier runs' (append) first.
  std::vector<nlohmann::ordered_json> Lines() const;

 private:
  OutcomeFiles() = default;
  Status ReadPrior(const std::vector<std::string>& conditions);

  std::mutex mu_;
  std::string csv_path_, jsonl_path_;
  std::ofstream csv_, jsonl_;
  std::string prior_csv_, prior_jsonl_;  // append: rows of earlier runs, kept first
  std::vector<EpisodeOutcome> done_;
};

// OUT.jsonl and OUT.attention.json beside the results CSV OUT.
std::string JsonlPathFor(const std::string& csv);
std::string AttentionPathFor(const std::string& csv);

// The attention figure's input (harness.h, OUT.attention.json) from a run's outcomes.
nlohmann::ordered_json AttentionJson(const EvalOptions& o, const std::vector<EpisodeOutcome>& outcomes);

}  // namespace demian::rollout
