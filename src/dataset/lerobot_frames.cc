// lerobot_frames.cc — reading a LeRobot episode's rows from the data parquet: the frame columns
// (timestamp, state, action, task_index), read in cached runs of a file's consecutive episodes,
// and the subtask labels of `language_persistent` (lerobot.h: "Reading frames", Labels()).
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "common/log.h"
#include "dataset/lerobot_reader.h"
#include "sql/duck.h"

namespace demian::dataset::lerobot {

namespace {

// Cached file columns are bounded: a v3 file holds ~100 MB of parquet by default, which can be
// far more once decoded, so a file is read in runs of consecutive episodes of at most this many
// decoded bytes (estimated as 8 bytes per value), one query per run instead of one per episode.
// Small enough that a run's table stays a few MB (peak RSS independent of the corpus: the
// query's sort, DuckDB's result and the table copied from it are alive at once, ~4x this),
// large enough that a query covers hundreds of episodes. 16 MB runs cost 38 MB more peak RSS
// than 4 MB runs at 100K segments (kinematic_bench, docs/performance.md) for ~4% less CPU.
constexpr int64_t kMaxCachedFileBytes = 4ll << 20;

// v2.0 keeps one data file per episode; up to this many consecutive episode files are read in one
// query (read_parquet of a list). Alone, each file cost DuckDB ~0.4 ms more of bind and scan
// set-up than as one of eight (a gr00t episode: 0.85 -> 0.50 ms, docs/performance.md).
constexpr size_t kMaxFilesPerRun = 16;

}  // namespace

struct LeRobotDataset::FileFrames {
  std::string file;
  int64_t first_episode = 0, last_episode = -1;  // the episode_index range read (v3: a run of the file's episodes)
  // A v2.0 run of several episode files: (episode_index, its file), in the order read; `file`
  // is then empty.
  std::vector<std::pair<int64_t, std::string>> members;
  HasColumns has;
  sql::Table table;
  std::map<int64_t, std::pair<size_t, size_t>> rows;  // episode_index -> [first row, count)

  bool Holds(const std::string& f, int64_t episode_index) const {
    if (members.empty()) return file == f && episode_index >= first_episode && episode_index <= last_episode;
    for (const auto& [e, mf] : members)
      if (e == episode_index) return mf == f;
    return false;
  }
};

std::string LeRobotDataset::FramesFrom(const std::string& file, const Schema& schema, int64_t episode_index) const {
  // v3 files hold many episodes; the filter is pushed into the parquet scan (row-group
  // statistics on episode_index), so only this episode's rows are materialised.
  std::string sql = " FROM " + ReadParquet(file);
  if (schema.Has("episode_index")) sql += " WHERE episode_index = " + std::to_string(episode_index);
  std::string order = schema.OrderColumn();
  if (!order.empty()) sql += " ORDER BY " + sql::QuoteIdent(order);
  return sql;
}

namespace {

// The select list of the frame columns ToFrames reads; the sixth is the row order key
// (Schema::OrderColumn), which InFileOrder checks.
std::string FrameColumns(const Schema& schema, const std::string& state_key, const std::string& action_key) {
  std::string select = schema.Has("episode_index") ? "SELECT CAST(episode_index AS BIGINT)" : "SELECT NULL::BIGINT";
  select += schema.Has("timestamp") ? ", CAST(\"timestamp\" AS DOUBLE)" : ", NULL::DOUBLE";
  select += schema.Has(state_key) ? ", " + sql::QuoteIdent(state_key) : std::string(", NULL::DOUBLE[]");
  select += schema.Has(action_key) ? ", " + sql::QuoteIdent(action_key) : std::string(", NULL::DOUBLE[]");
  select += schema.Has("task_index") ? ", CAST(task_index AS BIGINT)" : ", NULL::BIGINT";
  const std::string order = schema.OrderColumn();
  select += order.empty() ? ", NULL::DOUBLE" : ", CAST(" + sql::QuoteIdent(order) + " AS DOUBLE)";
  return select;
}

// Whether the rows of a FrameColumns result already come in the order the readers need
// (episode_index, then the order key, both ascending, no NULL key). LeRobot writers store rows
// in that order and a one-thread scan keeps file order, so the readers ask for it without an
// ORDER BY — a sort of every list column was ~60% of a v2.0 episode's read (1.7 -> 0.75 ms,
// docs/performance.md) — and fall back to the sorted query only when this says no.
bool InFileOrder(const sql::Table& t, bool by_episode, bool has_order) {
  for (size_t r = 0; r < t.rows(); ++r) {
    if ((by_episode && t.IsNull(0, r)) || (has_order && t.IsNull(5, r))) return false;
    if (r == 0) continue;
    if (by_episode) {
      const int64_t a = t.Int(0, r - 1), b = t.Int(0, r);
      if (b < a) return false;
      if (b > a) continue;
    }
    if (has_order && t.Double(5, r) < t.Double(5, r - 1)) return false;
  }
  return true;
}

}  // namespace

Result<Schema> LeRobotDataset::FileSchema(sql::Connection* con, const std::string& file) const {
  {
    std::lock_guard<std::mutex> lock(file_mu_);
    if (auto it = schemas_.find(file); it != schemas_.end()) return it->second;
    if (v2_schema_) return *v2_schema_;
  }
  Schema schema;
  if (con) {
    DEMIAN_ASSIGN_OR_RETURN(schema, DescribeParquet(*con, file));
  } else {
    DEMIAN_ASSIGN_OR_RETURN(auto own, Connect());
    DEMIAN_ASSIGN_OR_RETURN(schema, DescribeParquet(own, file));
  }
  std::lock_guard<std::mutex> lock(file_mu_);
  schemas_.emplace(file, schema);
  return schema;
}

const std::vector<size_t>& LeRobotDataset::FileMembersLocked(size_t pos) const {
  const EpisodeFiles& mine = files_[pos];
  if (!v3()) {
    auto& single = members_[{-1, static_cast<int64_t>(pos)}];
    if (single.empty()) single.push_back(pos);
    return single;
  }
  if (members_.empty()) {  // one pass over the episodes groups them all by data file
    for (size_t i = 0; i < episodes_.size(); ++i) members_[{files_[i].data_chunk, files_[i].data_file}].push_back(i);
    for (auto& [key, v] : members_)
      std::sort(v.begin(), v.end(), [&](size_t a, size_t b) { return episodes_[a].index < episodes_[b].index; });
  }
  return members_[{mine.data_chunk, mine.data_file}];
}

Result<std::shared_ptr<const LeRobotDataset::FileFrames>> LeRobotDataset::FileColumns(size_t pos,
                                                                                      const std::string& file) const {
  const int64_t episode_index = episodes_[pos].index;
  // The run of this file's episodes to read: from this one on (readers go in episode order),
  // as many as fit in kMaxCachedFileBytes once decoded (at least this one).
  int64_t first = episode_index, last = episode_index;
  bool whole_file = false;
  {
    std::lock_guard<std::mutex> lock(file_mu_);
    if (file_cache_ && file_cache_->Holds(file, episode_index)) return file_cache_;
    const std::vector<size_t>& members = FileMembersLocked(pos);
    auto at = std::lower_bound(members.begin(), members.end(), episode_index,
                               [&](size_t p, int64_t e) { return episodes_[p].index < e; });
    int64_t bytes = 0;
    for (auto it = at; it != members.end(); ++it) {
      const int64_t b = DecodedBytes(*it);
      if (it != at && bytes + b > kMaxCachedFileBytes) break;
      bytes += b;
      last = episodes_[*it].index;
    }
    whole_file = at == members.begin() && (members.empty() || last == episodes_[members.back()].index);
    file_cache_.reset();  // the run read before is done with: do not hold two runs at once
  }

  DEMIAN_ASSIGN_OR_RETURN(auto con, Connect());
  if (!v3()) {
    if (auto run = EpisodeFilesRun(con, pos, file)) {
      std::lock_guard<std::mutex> lock(file_mu_);
      file_cache_ = run;
      return run;
    }
  }
  DEMIAN_ASSIGN_OR_RETURN(Schema schema, FileSchema(&con, file));
  auto read = [&](const Schema& schema) -> Result<sql::Table> {
    std::string sql = FrameColumns(schema, state_key_, action_key_) + " FROM " + ReadParquet(file);
    const std::string order = schema.OrderColumn();
    std::string order_by;
    if (schema.Has("episode_index")) {
      if (!whole_file)
        sql += " WHERE episode_index BETWEEN " + std::to_string(first) + " AND " + std::to_string(last);
      order_by = " ORDER BY episode_index" + (order.empty() ? "" : ", " + sql::QuoteIdent(order));
    } else if (!order.empty()) {
      order_by = " ORDER BY " + sql::QuoteIdent(order);
    }
    auto t = con.Query(sql);
    if (t.ok() && !order_by.empty() && !InFileOrder(*t, schema.Has("episode_index"), !order.empty())) {
      t = sql::Table();  // let the unsorted result go before the sorted one is built
      t = con.Query(sql + order_by);
    }
    return t;
  };
  auto t = read(schema);
  bool own_schema;
  {
    std::lock_guard<std::mutex> lock(file_mu_);
    own_schema = v3() || schemas_.count(file) > 0;
  }
  if (!t.ok() && !own_schema) {  // read under the first file's schema: describe this one, retry
    DEMIAN_ASSIGN_OR_RETURN(schema, DescribeParquet(con, file));
    {
      std::lock_guard<std::mutex> lock(file_mu_);
      schemas_.emplace(file, schema);
    }
    t = read(schema);
  }
  if (!t.ok()) return Annotate(t.status(), StatusCode::kCorrupt, file);
  auto ff = std::make_shared<FileFrames>();
  ff->file = file;
  ff->first_episode = whole_file ? std::numeric_limits<int64_t>::min() : first;
  ff->last_episode = whole_file ? std::numeric_limits<int64_t>::max() : last;
  ff->has = {schema.Has(state_key_), schema.Has(action_key_), schema.Has("task_index")};
  ff->table = std::move(t).value();
  const size_t n = ff->table.rows();
  if (!schema.Has("episode_index")) {
    ff->rows[episodes_[pos].index] = {0, n};
  } else {
    for (size_t r = 0; r < n;) {
      size_t e = r;
      const bool null = ff->table.IsNull(0, r);
      const int64_t ep = null ? -1 : ff->table.Int(0, r);
      while (e < n && ff->table.IsNull(0, e) == null && (null || ff->table.Int(0, e) == ep)) ++e;
      if (!null) ff->rows[ep] = {r, e - r};
      r = e;
    }
  }
  std::shared_ptr<const FileFrames> out = std::move(ff);
  std::lock_guard<std::mutex> lock(file_mu_);
  file_cache_ = out;
  return out;
}

std::shared_ptr<const LeRobotDataset::FileFrames> LeRobotDataset::EpisodeFilesRun(sql::Connection& con, size_t pos,
                                                                                 const std::string& file) const {
  if (!v2_schema_ || !v2_schema_->Has("episode_index")) return nullptr;
  std::vector<std::pair<int64_t, std::string>> members = {{episodes_[pos].index, file}};
  {
    std::lock_guard<std::mutex> lock(file_mu_);
    if (schemas_.count(file)) return nullptr;  // a file with a schema of its own is read alone
    // Inside the span of a run that failed, episodes go file by file: the episodes after the
    // one it started at would otherwise query the same bad file again, up to 15 more times.
    if (pos >= solo_span_.first && pos < solo_span_.second) return nullptr;
    int64_t bytes = DecodedBytes(pos);
    for (size_t p = pos + 1; p < episodes_.size() && members.size() < kMaxFilesPerRun; ++p) {
      if (episodes_[p].index <= episodes_[p - 1].index) break;  // the check below needs ascending indices
      bytes += DecodedBytes(p);
      if (bytes > kMaxCachedFileBytes) break;
      auto f = ResolvePath(data_template_, "data_path", p);
      if (!f.ok() || schemas_.count(*f)) break;
      members.push_back({episodes_[p].index, std::move(f).value()});
    }
  }
  if (members.size() < 2) return nullptr;
  std::string list;
  for (const auto& [e, f] : members) list += (list.empty() ? "[" : ", ") + sql::Quote(f);
  auto t = con.Query(FrameColumns(*v2_schema_, state_key_, action_key_) + " FROM read_parquet(" + list + "])");
  // Read as a run only when the rows are exactly the members' episodes, each file's rows
  // together and in order; anything else (a file that fails under the shared schema, an
  // episode_index that does not match its file, rows out of order) goes file by file, where
  // FileColumns describes, sorts or reports it as it always has.
  auto failed = [&]() -> std::shared_ptr<const FileFrames> {
    std::lock_guard<std::mutex> lock(file_mu_);
    solo_span_ = {pos, pos + members.size()};
    return nullptr;
  };
  if (!t.ok() || !InFileOrder(*t, /*by_episode=*/true, !v2_schema_->OrderColumn().empty())) return failed();
  auto ff = std::make_shared<FileFrames>();
  const size_t n = t->rows();
  size_t r = 0;
  for (const auto& [e, f] : members) {
    size_t end = r;
    while (end < n && t->Int(0, end) == e) ++end;
    if (end == r) return failed();
    ff->rows[e] = {r, end - r};
    r = end;
  }
  if (r != n) return failed();
  ff->members = std::move(members);
  ff->has = {v2_schema_->Has(state_key_), v2_schema_->Has(action_key_), v2_schema_->Has("task_index")};
  ff->table = std::move(t).value();
  return ff;
}

Result<FrameData> LeRobotDataset::ReadFrames(int64_t episode_index) const {
  DEMIAN_ASSIGN_OR_RETURN(size_t pos, Position(episode_index));
  DEMIAN_ASSIGN_OR_RETURN(std::string file, ResolvePath(data_template_, "data_path", pos));
  DEMIAN_ASSIGN_OR_RETURN(auto cached, FileColumns(pos, file));
  auto it = cached->rows.find(episode_index);
  const size_t begin = it == cached->rows.end() ? 0 : it->second.first;
  const int64_t rows = it == cached->rows.end() ? 0 : static_cast<int64_t>(it->second.second);
  return ToFrames(cached->table, begin, rows, cached->has, file, episode_index);
}

Result<FrameData> LeRobotDataset::ToFrames(const sql::Table& tab, size_t begin, int64_t rows, HasColumns has,
                                           const std::string& file, int64_t episode_index) const {
  const sql::Table* t = &tab;
  const size_t pos = *Position(episode_index);
  const Episode& ep = episodes_[pos];
  if (rows != ep.length)
    return Status::Corrupt(file + ": episode " + std::to_string(episode_index) + " has " + std::to_string(rows) +
                           " frame rows but its metadata says length " + std::to_string(ep.length));
  auto at = [&](int64_t r) { return begin + static_cast<size_t>(r); };
  FrameData fd;
  fd.frames = rows;
  fd.timestamp.resize(static_cast<size_t>(rows));
  for (int64_t r = 0; r < rows; ++r)
    fd.timestamp[static_cast<size_t>(r)] = t->IsNull(1, at(r)) ? static_cast<double>(r) / info_.fps : t->Double(1, at(r));

  // Copies one vector column, checking every row against the declared length.
  auto vectors = [&](size_t col, const char* name, int declared, int& dim, std::vector<double>& out) -> Status {
    const sql::Column& c = t->column(col);
    dim = declared;
    if (c.kind == sql::ColumnKind::kDouble || c.kind == sql::ColumnKind::kInt64) {
      // A shape-[1] feature stored as a scalar column.
      if (dim > 1)
        return Status::Corrupt(file + ": column " + name + " is a scalar but info.json declares length " +
                               std::to_string(dim));
      dim = 1;
      out.reserve(static_cast<size_t>(rows));
      for (int64_t r = 0; r < rows; ++r) out.push_back(t->Double(col, at(r)));
      return Status::Ok();
    }
    if (c.kind != sql::ColumnKind::kDoubleList)
      return Status::Corrupt(file + ": column " + name + " has type " + c.type_name + ", expected a numeric list");
    if (dim <= 0 && rows > 0) dim = static_cast<int>(t->DoubleList(col, at(0)).second);
    out.reserve(static_cast<size_t>(rows) * static_cast<size_t>(dim));
    for (int64_t r = 0; r < rows; ++r) {
      if (t->IsNull(col, at(r)))
        return Status::Corrupt(file + ": episode " + std::to_string(episode_index) + " frame " + std::to_string(r) +
                               ": " + name + " is NULL");
      auto [data, n] = t->DoubleList(col, at(r));
      if (static_cast<int64_t>(n) != dim)
        return Status::Corrupt(file + ": episode " + std::to_string(episode_index) + " frame " + std::to_string(r) +
                               ": " + name + " has " + std::to_string(n) + " values, expected " + std::to_string(dim));
      out.insert(out.end(), data, data + n);
    }
    return Status::Ok();
  };
  if (has.state) DEMIAN_RETURN_IF_ERROR(vectors(2, state_key_.c_str(), info_.state_dim, fd.state_dim, fd.state));
  if (has.action) DEMIAN_RETURN_IF_ERROR(vectors(3, action_key_.c_str(), info_.action_dim, fd.action_dim, fd.action));
  if (has.task_index) {
    fd.task_index.resize(static_cast<size_t>(rows));
    for (int64_t r = 0; r < rows; ++r)
      fd.task_index[static_cast<size_t>(r)] = t->IsNull(4, at(r)) ? -1 : t->Int(4, at(r));
  }
  return fd;
}

Result<std::vector<LabelSpan>> LeRobotDataset::Labels(int64_t episode_index) const {
  DEMIAN_ASSIGN_OR_RETURN(size_t pos, Position(episode_index));
  DEMIAN_ASSIGN_OR_RETURN(std::string file, ResolvePath(data_template_, "data_path", pos));
  DEMIAN_ASSIGN_OR_RETURN(Schema schema, FileSchema(nullptr, file));
  std::vector<LabelSpan> spans;
  if (!schema.Has("language_persistent")) return spans;  // no DuckDB work per episode then
  DEMIAN_ASSIGN_OR_RETURN(auto con, Connect());

  std::string where = schema.Has("episode_index") ? " WHERE episode_index = " + std::to_string(episode_index) : "";
  auto atoms = con.Query(
      "SELECT DISTINCT CAST(a.timestamp AS DOUBLE) AS ts, CAST(a.content AS VARCHAR) AS content FROM "
      "(SELECT unnest(\"language_persistent\") AS a FROM " + ReadParquet(file) + where +
      ") WHERE a.style = 'subtask' AND a.content IS NOT NULL ORDER BY ts, content");
  if (!atoms.ok()) return Annotate(atoms.status(), StatusCode::kCorrupt, file + ": language_persistent");
  if (atoms->rows() == 0) return spans;

  // Atom timestamps are episode seconds, like the frames' `timestamp` column: map each start to
  // the first frame at or after it (half a frame of tolerance for float noise).
  std::vector<double> frame_ts;
  if (schema.Has("timestamp")) {
    auto ts = con.Query("SELECT CAST(\"timestamp\" AS DOUBLE)" + FramesFrom(file, schema, episode_index));
    if (!ts.ok()) return Annotate(ts.status(), StatusCode::kCorrupt, file);
    for (size_t r = 0; r < ts->rows(); ++r) frame_ts.push_back(ts->IsNull(0, r) ? 0.0 : ts->Double(0, r));
  }
  const int64_t length = episodes_[pos].length;
  const double half = 0.5 / info_.fps;
  std::vector<std::pair<int64_t, std::string>> starts;
  for (size_t r = 0; r < atoms->rows(); ++r) {
    if (atoms->IsNull(0, r)) continue;
    double t = atoms->Double(0, r);
    int64_t frame;
    if (!frame_ts.empty()) {
      frame = std::lower_bound(frame_ts.begin(), frame_ts.end(), t - half) - frame_ts.begin();
    } else {
      frame = static_cast<int64_t>(std::llround(t * info_.fps));
    }
    frame = std::clamp<int64_t>(frame, 0, length);
    // Two subtasks that start on the same frame: the later in the list wins.
    if (!starts.empty() && starts.back().first == frame) starts.pop_back();
    starts.emplace_back(frame, atoms->String(1, r));
  }
  for (size_t i = 0; i < starts.size(); ++i) {
    int64_t to = i + 1 < starts.size() ? starts[i + 1].first : length;
    if (to > starts[i].first) spans.push_back({starts[i].first, to, starts[i].second});
  }
  return spans;
}

}  // namespace demian::dataset::lerobot
