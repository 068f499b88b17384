// store.h — the annotation store: one DuckDB file holding segments and their annotations.
//
// Tables (stable; users query them with DuckDB directly):
//   meta(key PRIMARY KEY, value)                      — schema version, dataset ids annotated
//   segments(segment_id PRIMARY KEY, dataset_id, dataset_root, episode_index, from_frame,
//            to_frame, task, label, prev_label, next_label, primitive_index, primitive_count,
//            strategy)
//   annotations(segment_id, aspect, status, text, backend, model, prompt_hash, tokens_in,
//               tokens_out, tokens_cached, latency_ms, attempts, error, grounding, created_at,
//               PRIMARY KEY(segment_id, aspect, backend, model, prompt_hash))
// `status` is ok | failed | abstained | unavailable; `text` is NULL unless ok (or abstained: '');
// `tokens_cached` NULL means the server did not report it; `grounding` is consistent |
// contradicted | unknown (NULL when not checked).
//
// Durability: every Put* commits before it returns, in one transaction per call, so a process
// killed at any moment (SIGKILL included) loses only what was not yet handed to the store;
// DuckDB's write-ahead log replays committed transactions on the next open. Rows are upserts
// keyed by the primary key, so a rerun never duplicates an annotation.
//
// Ownership: Store owns its DuckDB connection. Thread-safety: one thread at a time (the job
// runner funnels writes through a single writer thread).
#pragma once

#include <cstdint>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "common/status.h"
#include "segment/segment.h"
#include "sql/duck.h"

namespace demian::store {

struct AnnotationRow {
  std::string segment_id;
  std::string aspect;
  std::string status;  // ok | failed | abstained | unavailable
  std::string text;
  std::string backend;
  std::string model;
  std::string prompt_hash;
  int64_t tokens_in = 0;
  int64_t tokens_out = 0;
  std::optional<int64_t> tokens_cached;
  double latency_ms = 0;
  int attempts = 0;
  std::string error;
  std::string grounding;  // "" = not checked
};

struct SegmentRow {
  segment::Segment segment;
  std::string dataset_id;
  std::string dataset_root;
};

// Identifies one annotation configuration: a (backend, model, prompt_hash) triple.
struct RunKey {
  std::string backend;
  std::string model;
  std::string prompt_hash;  // per aspect hash is stored with each row; this is a filter
};

class Store {
 public:
  // Opens or creates the store at `path` and creates the tables if absent. kIo when the file
  // cannot be opened (e.g. locked by another process); kCorrupt when it is not a DeMiAn store.
  static Result<Store> Open(const std::string& path);

  Status PutSegments(const std::vector<SegmentRow>& rows);
  Status PutAnnotations(const std::vector<AnnotationRow>& rows);

  // (segment_id, aspect) pairs already present for this backend/model whose prompt hash is
  // `prompt_hash_of(aspect)`, with a status counted as done: ok/abstained/unavailable always,
  // failed only when `include_failed`.
  Result<std::set<std::pair<std::string, std::string>>> DoneKeys(
      const std::string& backend, const std::string& model,
      const std::vector<std::pair<std::string, std::string>>& aspect_prompt_hashes,
      bool include_failed) const;

  Result<std::vector<SegmentRow>> Segments() const;
  Result<std::vector<AnnotationRow>> Annotations() const;

  // Copies every segment and annotation of the store file at `other` into this one (upsert).
  Status MergeFrom(const std::string& other);

  sql::Connection& connection() { return con_; }
  const std::string& path() const { return path_; }

 private:
  Store(sql::Connection con, std::string path) : con_(std::move(con)), path_(std::move(path)) {}
  mutable sql::Connection con_;
  std::string path_;
};

}  // namespace demian::store
