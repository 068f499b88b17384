#include "store/store.h"

#include <cctype>
#include <filesystem>
#include <unordered_map>

namespace demian::store {

namespace {

constexpr const char* kSchemaVersion = "1";

constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS meta(key VARCHAR PRIMARY KEY, value VARCHAR);
CREATE TABLE IF NOT EXISTS segments(
  segment_id VARCHAR PRIMARY KEY,
  dataset_id VARCHAR, dataset_root VARCHAR,
  episode_index BIGINT, from_frame BIGINT, to_frame BIGINT,
  task VARCHAR, label VARCHAR, prev_label VARCHAR, next_label VARCHAR,
  primitive_index INTEGER, primitive_count INTEGER, strategy VARCHAR);
CREATE TABLE IF NOT EXISTS annotations(
  segment_id VARCHAR, aspect VARCHAR, status VARCHAR, text VARCHAR,
  backend VARCHAR, model VARCHAR, prompt_hash VARCHAR,
  tokens_in BIGINT, tokens_out BIGINT, tokens_cached BIGINT,
  latency_ms DOUBLE, attempts INTEGER, error VARCHAR, grounding VARCHAR,
  created_at TIMESTAMP DEFAULT current_timestamp,
  PRIMARY KEY(segment_id, aspect, backend, model, prompt_hash));
)sql";

constexpr const char* kSegmentColumns =
    "segment_id, dataset_id, dataset_root, episode_index, from_frame, to_frame, task, label, "
    "prev_label, next_label, primitive_index, primitive_count, strategy";
constexpr const char* kAnnotationColumns =
    "segment_id, aspect, status, text, backend, model, prompt_hash, tokens_in, tokens_out, "
    "tokens_cached, latency_ms, attempts, error, grounding, created_at";

// Runs `body` inside one transaction; rolls back on failure.
template <typename F>
Status InTransaction(sql::Connection& con, F body) {
  DEMIAN_RETURN_IF_ERROR(con.Execute("BEGIN TRANSACTION"));
  Status s = body();
  if (!s.ok()) {
    (void)con.Execute("ROLLBACK");
    return s;
  }
  return con.Execute("COMMIT");
}

}  // namespace

Result<Store> Store::Open(const std::string& path) {
  std::error_code ec;
  auto parent = std::filesystem::path(path).parent_path();
  if (!parent.empty() && !std::filesystem::exists(parent, ec))
    return Status::NotFound("store directory does not exist: " + parent.string());
  // One DuckDB thread: the store's statements are batches of small rows; more threads only add
  // task scheduling and idle spinning to every commit (store.h).
  auto con = sql::Connection::Open(path, /*threads=*/1);
  if (!con.ok()) return con.status();
  Status s = con->Execute(kSchema);
  if (!s.ok()) return Status::Corrupt(path + ": not a DeMiAn annotation store (" + s.message() + ")");
  auto version = con->Query("SELECT value FROM meta WHERE key = 'schema_version'");
  if (!version.ok()) return version.status().WithContext(path);
  if (version->rows() == 0) {
    DEMIAN_RETURN_IF_ERROR(con->Execute(std::string("INSERT INTO meta VALUES ('schema_version', '") +
                                        kSchemaVersion + "')"));
  } else if (version->String(0, 0) != kSchemaVersion) {
    return Status::Corrupt(path + ": store schema version " + version->String(0, 0) +
                           ", this DeMiAn reads version " + kSchemaVersion);
  }
  return Store(std::move(con).value(), path);
}

// Writes go through DuckDB's query appender: the batch is buffered in memory and handed to one
// set-based INSERT OR REPLACE per call, inside one transaction (one plan, one index probe pass
// and one WAL commit per batch instead of one per row). A key may appear once per statement, so
// a batch holding a key twice keeps its last row (what row-by-row upserts did).
namespace {

// Indices of `n` rows keeping the last occurrence of each key, in their original order.
template <typename KeyOf>
std::vector<size_t> LastOfEachKey(size_t n, KeyOf key_of) {
  std::vector<size_t> keep;
  keep.reserve(n);
  std::unordered_map<std::string, size_t> last;
  last.reserve(n);
  for (size_t i = 0; i < n; ++i) last[key_of(i)] = i;
  if (last.size() == n) {
    for (size_t i = 0; i < n; ++i) keep.push_back(i);
    return keep;
  }
  for (size_t i = 0; i < n; ++i)
    if (last[key_of(i)] == i) keep.push_back(i);
  return keep;
}

}  // namespace

Status Store::PutSegmentsWith(const char* verb, const std::vector<SegmentRow>& rows) {
  if (rows.empty()) return Status::Ok();
  using T = sql::AppendType;
  const std::vector<size_t> keep = LastOfEachKey(rows.size(), [&](size_t i) { return rows[i].segment.id; });
  return InTransaction(con_, [&]() -> Status {
    DEMIAN_ASSIGN_OR_RETURN(
        auto app, con_.QueryAppender(std::string(verb) + " segments (" + kSegmentColumns +
                                         ") SELECT * FROM appended_data",
                                     {T::kVarchar, T::kVarchar, T::kVarchar, T::kBigint, T::kBigint, T::kBigint,
                                      T::kVarchar, T::kVarchar, T::kVarchar, T::kVarchar, T::kInteger, T::kInteger,
                                      T::kVarchar}));
    for (size_t i : keep) {
      const SegmentRow& r = rows[i];
      const auto& s = r.segment;
      DEMIAN_RETURN_IF_ERROR(app.AppendString(s.id));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(r.dataset_id));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(r.dataset_root));
      DEMIAN_RETURN_IF_ERROR(app.AppendInt(s.episode));
      DEMIAN_RETURN_IF_ERROR(app.AppendInt(s.from));
      DEMIAN_RETURN_IF_ERROR(app.AppendInt(s.to));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(s.task));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(s.label));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(s.prev_label));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(s.next_label));
      DEMIAN_RETURN_IF_ERROR(app.AppendInt(s.primitive_index));
      DEMIAN_RETURN_IF_ERROR(app.AppendInt(s.primitive_count));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(segment::StrategyName(s.strategy)));
      DEMIAN_RETURN_IF_ERROR(app.EndRow());
    }
    return app.Flush();
  });
}

namespace {

bool IsConstraintViolation(const Status& s) {
  std::string m = s.message();
  for (auto& c : m) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return m.find("constraint") != std::string::npos;
}

// New keys (a run's normal case) go in with a plain INSERT: DuckDB's conflict handling costs
// several ms per statement even when nothing conflicts. A batch that holds a key the store
// already has (--retry-failed, a rerun with replaced rows) fails that INSERT as a whole; it is
// rolled back and the batch upserted with INSERT OR REPLACE instead. Segment rows the same way:
// a run's new block inserts; a resumed run's blocks, whose segments are all there already, fall
// back to the upsert (which keeps a moved dataset's root current).
template <typename Put>
Status InsertElseUpsert(Put put) {
  Status s = put("INSERT INTO");
  if (s.ok() || !IsConstraintViolation(s)) return s;
  return put("INSERT OR REPLACE INTO");
}

}  // namespace

Status Store::PutAnnotations(const std::vector<AnnotationRow>& rows) {
  return InsertElseUpsert([&](const char* verb) { return PutAnnotationsWith(verb, rows); });
}

Status Store::PutSegments(const std::vector<SegmentRow>& rows) {
  return InsertElseUpsert([&](const char* verb) { return PutSegmentsWith(verb, rows); });
}

Status Store::PutAnnotationsWith(const char* verb, const std::vector<AnnotationRow>& rows) {
  if (rows.empty()) return Status::Ok();
  using T = sql::AppendType;
  const std::vector<size_t> keep = LastOfEachKey(rows.size(), [&](size_t i) {
    const AnnotationRow& r = rows[i];
    std::string k;
    k.reserve(r.segment_id.size() + r.aspect.size() + r.backend.size() + r.model.size() + r.prompt_hash.size() + 5);
    for (const std::string* p : {&r.segment_id, &r.aspect, &r.backend, &r.model, &r.prompt_hash}) {
      k += *p;
      k += '\0';
    }
    return k;
  });
  return InTransaction(con_, [&]() -> Status {
    DEMIAN_ASSIGN_OR_RETURN(
        auto app,
        con_.QueryAppender(std::string(verb) + " annotations (" + kAnnotationColumns +
                               ") SELECT *, current_timestamp FROM appended_data",
                           {T::kVarchar, T::kVarchar, T::kVarchar, T::kVarchar, T::kVarchar, T::kVarchar, T::kVarchar,
                            T::kBigint, T::kBigint, T::kBigint, T::kDouble, T::kInteger, T::kVarchar, T::kVarchar}));
    for (size_t i : keep) {
      const AnnotationRow& r = rows[i];
      DEMIAN_RETURN_IF_ERROR(app.AppendString(r.segment_id));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(r.aspect));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(r.status));
      if (r.status == "ok" || r.status == "abstained") DEMIAN_RETURN_IF_ERROR(app.AppendString(r.text));
      else DEMIAN_RETURN_IF_ERROR(app.AppendNull());
      DEMIAN_RETURN_IF_ERROR(app.AppendString(r.backend));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(r.model));
      DEMIAN_RETURN_IF_ERROR(app.AppendString(r.prompt_hash));
      DEMIAN_RETURN_IF_ERROR(app.AppendInt(r.tokens_in));
      DEMIAN_RETURN_IF_ERROR(app.AppendInt(r.tokens_out));
      if (r.tokens_cached) DEMIAN_RETURN_IF_ERROR(app.AppendInt(*r.tokens_cached));
      else DEMIAN_RETURN_IF_ERROR(app.AppendNull());
      DEMIAN_RETURN_IF_ERROR(app.AppendDouble(r.latency_ms));
      DEMIAN_RETURN_IF_ERROR(app.AppendInt(r.attempts));
      if (r.error.empty()) DEMIAN_RETURN_IF_ERROR(app.AppendNull());
      else DEMIAN_RETURN_IF_ERROR(app.AppendString(r.error));
      if (r.grounding.empty()) DEMIAN_RETURN_IF_ERROR(app.AppendNull());
      else DEMIAN_RETURN_IF_ERROR(app.AppendString(r.grounding));
      DEMIAN_RETURN_IF_ERROR(app.EndRow());
    }
    return app.Flush();
  });
}

Result<std::set<std::pair<std::string, std::string>>> Store::DoneKeys(
    const std::string& backend, const std::string& model,
    const std::vector<std::pair<std::string, std::string>>& aspect_prompt_hashes, bool include_failed,
    const std::vector<std::string>& segment_ids) const {
  std::set<std::pair<std::string, std::string>> done;
  if (segment_ids.empty()) return done;
  // The block's ids go into a per-connection TEMP table (never written to the store file) and
  // the annotations are joined with it: one scan of the backend/model's rows per block, and
  // only the block's rows come back.
  // The table is created and dropped per call: DuckDB never reclaims a TEMP table's deleted
  // rows, so one emptied with DELETE and refilled per block kept every id ever probed in memory
  // (~33 MB after 100 blocks of 8,192 ids; docs/performance.md).
  DEMIAN_RETURN_IF_ERROR(con_.Execute("CREATE OR REPLACE TEMP TABLE done_probe(segment_id VARCHAR)"));
  {
    DEMIAN_ASSIGN_OR_RETURN(auto app, con_.QueryAppender("INSERT INTO done_probe SELECT col1 FROM appended_data",
                                                         {sql::AppendType::kVarchar}));
    for (const auto& id : segment_ids) {
      DEMIAN_RETURN_IF_ERROR(app.AppendString(id));
      DEMIAN_RETURN_IF_ERROR(app.EndRow());
    }
    DEMIAN_RETURN_IF_ERROR(app.Flush());
  }
  DEMIAN_ASSIGN_OR_RETURN(auto stmt, con_.Prepare("SELECT a.segment_id, a.aspect, a.prompt_hash, a.status "
                                                  "FROM annotations a SEMI JOIN done_probe p "
                                                  "ON a.segment_id = p.segment_id "
                                                  "WHERE a.backend = $1 AND a.model = $2"));
  DEMIAN_RETURN_IF_ERROR(stmt.BindString(1, backend));
  DEMIAN_RETURN_IF_ERROR(stmt.BindString(2, model));
  DEMIAN_ASSIGN_OR_RETURN(auto t, stmt.ExecuteQuery());
  DEMIAN_RETURN_IF_ERROR(con_.Execute("DROP TABLE done_probe"));
  std::set<std::pair<std::string, std::string>> wanted(aspect_prompt_hashes.begin(), aspect_prompt_hashes.end());
  for (size_t r = 0; r < t.rows(); ++r) {
    const std::string& aspect = t.String(1, r);
    if (!wanted.count({aspect, t.String(2, r)})) continue;
    const std::string& status = t.String(3, r);
    if (status == "failed" && !include_failed) continue;
    done.insert({t.String(0, r), aspect});
  }
  return done;
}

Result<Store> Store::Connect() const {
  if (read_only_) return Status::InvalidArgument(path_ + ": a read-only store has no second writing connection");
  DEMIAN_ASSIGN_OR_RETURN(auto con, con_.Another());
  return Store(std::move(con), path_);
}

Result<std::vector<SegmentRow>> Store::Segments() const {
  DEMIAN_ASSIGN_OR_RETURN(auto t, con_.Query(std::string("SELECT ") + kSegmentColumns +
                                             " FROM segments ORDER BY dataset_id, episode_index, from_frame, segment_id"));
  std::vector<SegmentRow> out;
  out.reserve(t.rows());
  for (size_t r = 0; r < t.rows(); ++r) {
    SegmentRow row;
    auto& s = row.segment;
    s.id = t.String(0, r);
    row.dataset_id = t.String(1, r);
    row.dataset_root = t.String(2, r);
    s.episode = t.Int(3, r);
    s.from = t.Int(4, r);
    s.to = t.Int(5, r);
    s.task = t.String(6, r);
    s.label = t.String(7, r);
    s.prev_label = t.String(8, r);
    s.next_label = t.String(9, r);
    s.primitive_index = static_cast<int>(t.Int(10, r));
    s.primitive_count = static_cast<int>(t.Int(11, r));
    auto st = segment::ParseStrategy(t.String(12, r));
    s.strategy = st.ok() ? *st : segment::Strategy::kEpisode;
    out.push_back(std::move(row));
  }
  return out;
}

namespace {

// What readers select: kAnnotationColumns without created_at (a TIMESTAMP Table does not hold).
constexpr const char* kReadAnnotationColumns =
    "segment_id, aspect, status, text, backend, model, prompt_hash, tokens_in, tokens_out, "
    "tokens_cached, latency_ms, attempts, error, grounding";

// Columns 0..13 of `t` in the order of kReadAnnotationColumns.
AnnotationRow AnnotationAt(const sql::Table& t, size_t r) {
  AnnotationRow a;
  a.segment_id = t.String(0, r);
  a.aspect = t.String(1, r);
  a.status = t.String(2, r);
  a.text = t.String(3, r);
  a.backend = t.String(4, r);
  a.model = t.String(5, r);
  a.prompt_hash = t.String(6, r);
  a.tokens_in = t.Int(7, r);
  a.tokens_out = t.Int(8, r);
  if (!t.IsNull(9, r)) a.tokens_cached = t.Int(9, r);
  a.latency_ms = t.IsNull(10, r) ? 0 : t.Double(10, r);
  a.attempts = static_cast<int>(t.Int(11, r));
  a.error = t.String(12, r);
  a.grounding = t.String(13, r);
  return a;
}

}  // namespace

Result<std::vector<AnnotationRow>> Store::Annotations() const {
  DEMIAN_ASSIGN_OR_RETURN(
      auto t, con_.Query(std::string("SELECT ") + kReadAnnotationColumns +
                         " FROM annotations ORDER BY segment_id, aspect, backend, model, prompt_hash"));
  std::vector<AnnotationRow> out;
  out.reserve(t.rows());
  for (size_t r = 0; r < t.rows(); ++r) out.push_back(AnnotationAt(t, r));
  return out;
}

Status Store::MergeFrom(const std::string& other) {
  std::error_code ec;
  if (!std::filesystem::exists(other, ec)) return Status::NotFound("store not found: " + other);
  {
    // Validate the other file as a store first (schema, version) without modifying it.
    auto probe = Store::Open(other);
    if (!probe.ok()) return probe.status();
  }
  DEMIAN_RETURN_IF_ERROR(con_.Execute("ATTACH " + sql::Quote(other) + " AS merge_src (READ_ONLY)"));
  Status s = InTransaction(con_, [&]() -> Status {
    DEMIAN_RETURN_IF_ERROR(con_.Execute(std::string("INSERT OR REPLACE INTO segments (") + kSegmentColumns +
                                        ") SELECT " + kSegmentColumns + " FROM merge_src.segments"));
    return con_.Execute(std::string("INSERT OR REPLACE INTO annotations (") + kAnnotationColumns + ") SELECT " +
                        kAnnotationColumns + " FROM merge_src.annotations");
  });
  Status d = con_.Execute("DETACH merge_src");
  if (!s.ok()) return s.WithContext("merging " + other);
  return d;
}

// --- readers ---------------------------------------------------------------------------------

std::string LatestAnnotationsSql(const AnnotationFilter& filter, const std::string& table) {
  std::string where = "TRUE";
  if (!filter.backend.empty()) where += " AND backend = " + sql::Quote(filter.backend);
  if (!filter.model.empty()) where += " AND model = " + sql::Quote(filter.model);
  return "SELECT * EXCLUDE (rn) FROM (SELECT *, count(*) OVER (PARTITION BY segment_id, aspect) AS versions, "
         "row_number() OVER (PARTITION BY segment_id, aspect ORDER BY (status = 'ok') DESC, created_at DESC, "
         "backend, model, prompt_hash) AS rn FROM " + table + " WHERE " + where + ") WHERE rn = 1";
}

Result<Store> Store::OpenReadOnly(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return Status::NotFound("store not found: " + path);
  if (std::filesystem::is_directory(path, ec))
    return Status::InvalidArgument(path + ": is a directory, not a store file");
  DEMIAN_ASSIGN_OR_RETURN(auto con, sql::Connection::Open(":memory:"));
  Status s = con.Execute("ATTACH " + sql::Quote(path) + " AS st (READ_ONLY)");
  if (s.code() == StatusCode::kLocked)
    return Status::Locked(path + ": the store is locked by another process (a running demian annotate?); read it "
                          "when that process ends (" + s.message() + ")");
  if (!s.ok()) return Status::Corrupt("cannot read store " + path + ": " + s.message());
  auto tables = con.Query("SELECT count(*) FROM duckdb_tables() WHERE database_name = 'st' AND "
                          "table_name IN ('segments', 'annotations')");
  if (!tables.ok() || tables->Int(0, 0) != 2) return Status::Corrupt(path + ": not a DeMiAn annotation store");
  auto version = con.Query("SELECT value FROM st.meta WHERE key = 'schema_version'");
  if (version.ok() && version->rows() > 0 && version->String(0, 0) != kSchemaVersion)
    return Status::Corrupt(path + ": store schema version " + version->String(0, 0) + ", this DeMiAn reads version " +
                           kSchemaVersion);
  DEMIAN_RETURN_IF_ERROR(con.Execute("USE st"));
  Store store(std::move(con), path);
  store.read_only_ = true;
  return store;
}

Result<std::vector<LatestAnnotation>> Store::LatestAnnotations(const AnnotationFilter& filter) const {
  DEMIAN_ASSIGN_OR_RETURN(auto t, con_.Query(std::string("SELECT ") + kReadAnnotationColumns + ", versions FROM (" +
                                             LatestAnnotationsSql(filter) + ") ORDER BY segment_id, aspect"));
  std::vector<LatestAnnotation> out;
  out.reserve(t.rows());
  for (size_t r = 0; r < t.rows(); ++r) out.push_back({AnnotationAt(t, r), static_cast<int>(t.Int(14, r))});
  return out;
}

Result<std::vector<RunTotals>> Store::TokenTotals() const {
  DEMIAN_ASSIGN_OR_RETURN(
      auto t, con_.Query("SELECT coalesce(backend, ''), coalesce(model, ''), count(*), count(DISTINCT segment_id), "
                         "sum(CASE WHEN attempts > 0 AND tokens_in + tokens_out > 0 THEN 1 ELSE 0 END), "
                         "COALESCE(sum(tokens_in), 0), COALESCE(sum(tokens_out), 0), sum(tokens_cached), "
                         "sum(CASE WHEN status = 'ok' THEN 1 ELSE 0 END), "
                         "sum(CASE WHEN status = 'failed' THEN 1 ELSE 0 END) "
                         "FROM annotations GROUP BY 1, 2 ORDER BY 1, 2"));
  std::vector<RunTotals> out;
  for (size_t r = 0; r < t.rows(); ++r) {
    RunTotals run;
    run.backend = t.String(0, r);
    run.model = t.String(1, r);
    run.annotations = t.Int(2, r);
    run.segments = t.Int(3, r);
    run.calls = t.Int(4, r);
    run.tokens_in = t.Int(5, r);
    run.tokens_out = t.Int(6, r);
    if (!t.IsNull(7, r)) run.tokens_cached = t.Int(7, r);
    run.ok = t.Int(8, r);
    run.failed = t.Int(9, r);
    out.push_back(std::move(run));
  }
  return out;
}

}  // namespace demian::store
