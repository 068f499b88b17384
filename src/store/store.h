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
// Writes: each Put* call is one transaction: its rows go through DuckDB's appender into one
// set-based INSERT, or, when a row's primary key is already stored, into one INSERT OR REPLACE
// instead (DuckDB's conflict handling costs several ms per statement, so new keys skip it); a
// call holding a key twice keeps the last row. A call costs one plan and one WAL commit however
// many rows it holds. Callers batch: the job runner's writer thread commits what arrived in the
// last `--commit-ms` (250 ms; group commit, annotate/job.h).
//
// Durability: every Put* commits before it returns, so a process killed at any moment (SIGKILL
// included) loses only rows not yet handed to a Put* that returned, never a committed row;
// DuckDB's write-ahead log replays committed transactions on the next open. A Put* interrupted
// by the kill is lost whole (all or nothing). Rows are upserts keyed by the primary key, so a
// rerun never duplicates an annotation.
//
// Readers: OpenReadOnly opens an existing store without writing it (view, export, cost, sft,
// mix, the embedded instructor, frontier); LatestAnnotations applies the one rule for which of
// several annotations of a (segment, aspect) a reader shows — an `ok` one first, then the most
// recent — and TokenTotals sums what a run spent, per backend and model.
//
// Ownership: Store owns its DuckDB connection (a writable store's database runs one DuckDB
// thread: its statements are small, and extra threads only add scheduling CPU). Thread-safety:
// one thread at a time per Store object; Connect() gives another thread its own connection to
// the same file (the job runner: annotations from its writer thread through one, segment rows
// and done-key lookups from the planning thread through the other).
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

// Restricts the annotations a reader considers; "" = any.
struct AnnotationFilter {
  std::string backend;
  std::string model;
};

// The annotation LatestAnnotations chose for one (segment, aspect), and how many the store
// holds for it (passing the filter), the chosen one included.
struct LatestAnnotation {
  AnnotationRow row;
  int versions = 1;
};

// What one (backend, model) spent, summed over the store's annotations.
struct RunTotals {
  std::string backend;
  std::string model;
  int64_t annotations = 0;
  int64_t segments = 0;   // distinct segments annotated
  int64_t calls = 0;      // annotations that made at least one attempt and spent tokens
  int64_t tokens_in = 0;
  int64_t tokens_out = 0;
  std::optional<int64_t> tokens_cached;  // nullopt when no row reported it
  int64_t ok = 0;
  int64_t failed = 0;
};

// A SELECT over `table` (the annotations table, qualified as the caller's connection names it)
// yielding one row per (segment_id, aspect) passing `filter`: every annotations column plus
// `versions` (the count of candidates). The chosen row is an ok one first, then the most recent
// (created_at), then by backend, model, prompt_hash. Readers that build their own SQL over the
// store (export, the instructor corpus) select FROM (this).
std::string LatestAnnotationsSql(const AnnotationFilter& filter, const std::string& table = "annotations");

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

  // Opens an existing store for reading; never creates or modifies the file. The store is
  // attached to an in-memory database as `st` (and made the default), so callers' own SQL may
  // name st.segments / st.annotations and create TEMP views beside it. Errors: kNotFound (no
  // file), kInvalidArgument (a directory), kLocked (another process has it open for writing,
  // e.g. a running `demian annotate`), kCorrupt (not a DeMiAn store, or another schema version).
  // Put*, MergeFrom fail on a read-only store.
  static Result<Store> OpenReadOnly(const std::string& path);

  Status PutSegments(const std::vector<SegmentRow>& rows);
  Status PutAnnotations(const std::vector<AnnotationRow>& rows);

  // The (segment_id, aspect) pairs, among the segments `segment_ids`, already present for this
  // backend/model whose prompt hash is the one `aspect_prompt_hashes` gives for the aspect,
  // with a status counted as done: ok/abstained/unavailable always, failed only when
  // `include_failed`. Only those segments' rows are read and returned (the ids go into a TEMP
  // table joined with annotations), so the result and its memory are bounded by the caller's
  // block of segments, not by the store: the job runner asks block by block.
  Result<std::set<std::pair<std::string, std::string>>> DoneKeys(
      const std::string& backend, const std::string& model,
      const std::vector<std::pair<std::string, std::string>>& aspect_prompt_hashes, bool include_failed,
      const std::vector<std::string>& segment_ids) const;

  // Ordered by dataset_id, episode_index, from_frame, segment_id.
  Result<std::vector<SegmentRow>> Segments() const;
  Result<std::vector<AnnotationRow>> Annotations() const;
  // One annotation per (segment, aspect), see LatestAnnotationsSql; ordered by segment_id, aspect.
  Result<std::vector<LatestAnnotation>> LatestAnnotations(const AnnotationFilter& filter = {}) const;
  // Per (backend, model), ordered by backend, model.
  Result<std::vector<RunTotals>> TokenTotals() const;

  // Copies every segment and annotation of the store file at `other` into this one (upsert).
  Status MergeFrom(const std::string& other);

  // A second connection to the same open store, for another thread: each Store object is used
  // by one thread at a time, and DuckDB serialises their transactions (the job runner's writer
  // thread commits annotations on one while the planner writes segment rows and reads done keys
  // on the other). Fails on a read-only store.
  Result<Store> Connect() const;

  sql::Connection& connection() { return con_; }
  const std::string& path() const { return path_; }
  bool read_only() const { return read_only_; }

 private:
  // One transaction: `verb` ("INSERT INTO" or "INSERT OR REPLACE INTO") over the batch.
  Status PutAnnotationsWith(const char* verb, const std::vector<AnnotationRow>& rows);
  Status PutSegmentsWith(const char* verb, const std::vector<SegmentRow>& rows);
  Store(sql::Connection con, std::string path) : con_(std::move(con)), path_(std::move(path)) {}
  mutable sql::Connection con_;
  std::string path_;
  bool read_only_ = false;
};

}  // namespace demian::store
