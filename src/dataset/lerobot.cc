// lerobot.cc — LeRobot v3.0 and v2.0/v2.1 reader (see lerobot.h for the rules it follows).
#include "dataset/lerobot.h"

#include <algorithm>
#include <atomic>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <system_error>
#include <utility>

#include "common/hash.h"
#include "common/log.h"
#include "dataset/ep_meta.h"
#include "dataset/lerobot_features.h"
#include "sql/duck.h"

namespace demian::dataset {

namespace fs = std::filesystem;

namespace {

// Bounds on untrusted metadata: far above any real dataset, low enough to refuse garbage.
constexpr uintmax_t kMaxJsonBytes = 64u << 20;     // info.json, ep_meta.json
constexpr int64_t kMaxVectorDim = 1 << 16;          // state/action length
constexpr int64_t kMaxEpisodeFrames = 100'000'000;  // one episode's length
constexpr int64_t kMaxEpisodesReserved = 2'000'000;  // info.json's total_episodes, trusted up to this
// Episode metadata rows per streamed block.
constexpr size_t kEpisodeBlockRows = 8192;

// DuckDB errors span several lines (the SQL with a caret); keep the first for our one-liners.
std::string FirstLine(const std::string& s) {
  size_t n = s.find('\n');
  std::string line = n == std::string::npos ? s : s.substr(0, n);
  while (!line.empty() && (line.back() == ' ' || line.back() == '\r')) line.pop_back();
  return line;
}

Status Annotate(const Status& s, StatusCode code, const std::string& file) {
  return Status(code, file + ": " + FirstLine(s.message()));
}

Result<sql::Connection> NewConnection() {
  DEMIAN_ASSIGN_OR_RETURN(auto con, sql::Connection::Open("", /*threads=*/1));
  // One thread: a dataset's queries are one file or one run of episodes at a time (a row group or
  // two), read by a caller that has its own threads; DuckDB's second thread only added task
  // scheduling. Measured against 2: `demian annotate` on a 60-episode v2.0 copy of gr00t, CPU
  // 0.46 -> 0.39 s; on a 100K-episode v3.0 dataset 15.0 -> 13.7 s, wall unchanged
  // (docs/performance.md).
  return con;
}

std::string ReadParquet(const std::string& file) { return "read_parquet(" + sql::Quote(file) + ")"; }

// Loads a JSON document, bounded in size, and parses it.
Result<nlohmann::json> LoadJson(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return Status::NotFound(path + ": missing");
  uintmax_t size = fs::file_size(path, ec);
  if (ec) return Status::Io(path + ": cannot stat: " + ec.message());
  if (size > kMaxJsonBytes)
    return Status::Corrupt(path + ": " + std::to_string(size) + " bytes is too large for a JSON metadata file");
  // A plain read: a DuckDB query per small JSON file cost more than the parse.
  std::ifstream in(path, std::ios::binary);
  std::string text;
  text.resize(static_cast<size_t>(size));
  if (!in || !in.read(text.data(), static_cast<std::streamsize>(size))) return Status::Io(path + ": cannot read");
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return Status::Corrupt(path + ": not valid JSON");
  return j;
}

// Column names and DuckDB types of a parquet file, from its footer (DESCRIBE reads no data).
struct Schema {
  std::map<std::string, std::string> columns;  // name -> DuckDB type
  bool Has(const std::string& name) const { return columns.count(name) > 0; }
  // The column that orders an episode's rows: global index, then frame index, then time.
  std::string OrderColumn() const {
    for (const char* c : {"index", "frame_index", "timestamp"})
      if (Has(c)) return c;
    return "";
  }
};

Result<Schema> DescribeParquet(sql::Connection& con, const std::string& file) {
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) return Status::NotFound(file + ": missing");
  auto t = con.Query("DESCRIBE SELECT * FROM " + ReadParquet(file));
  if (!t.ok()) return Annotate(t.status(), StatusCode::kCorrupt, file + ": unreadable parquet");
  Schema s;
  int name = t->Find("column_name"), type = t->Find("column_type");
  if (name < 0 || type < 0) return Status::Internal("DESCRIBE returned unexpected columns");
  for (size_t r = 0; r < t->rows(); ++r) s.columns[t->String(name, r)] = t->String(type, r);
  return s;
}

// Feature names in info.json come as a list, a dict of lists ({"motors": [...]}) or null.
void CollectNames(const nlohmann::json& j, std::vector<std::string>& out) {
  if (j.is_string()) {
    out.push_back(j.get<std::string>());
  } else if (j.is_array() || j.is_object()) {
    for (const auto& v : j) CollectNames(v, out);
  }
}

// Product of a feature's `shape`, or 0 when absent/malformed.
int64_t ShapeProduct(const nlohmann::json& feature) {
  if (!feature.is_object() || !feature.contains("shape") || !feature["shape"].is_array()) return 0;
  int64_t n = 1;
  for (const auto& d : feature["shape"]) {
    if (!d.is_number_integer()) return 0;
    int64_t v = d.get<int64_t>();
    if (v < 0 || v > kMaxVectorDim) return -1;
    n *= v;
    if (n > kMaxVectorDim) return -1;
  }
  return n;
}

std::string StringField(const nlohmann::json& obj, const char* key) {
  if (obj.is_object() && obj.contains(key) && obj[key].is_string()) return obj[key].get<std::string>();
  return "";
}

int IntField(const nlohmann::json& obj, const char* key) {
  if (obj.is_object() && obj.contains(key) && obj[key].is_number()) {
    double v = obj[key].get<double>();
    if (v > 0 && v < 1e6) return static_cast<int>(v);
  }
  return 0;
}

Camera ParseCamera(const std::string& key, const nlohmann::json& f) {
  Camera c;
  c.key = key;
  // Current writers: features[key].info {"video.codec", "video.height", "video.width"};
  // older ones (v2.0): features[key].video_info {"video.codec", ...}.
  for (const char* block : {"info", "video_info"}) {
    if (!f.contains(block) || !f[block].is_object()) continue;
    const auto& b = f[block];
    if (c.codec.empty()) c.codec = StringField(b, "video.codec");
    if (!c.width) c.width = IntField(b, "video.width");
    if (!c.height) c.height = IntField(b, "video.height");
  }
  if ((!c.width || !c.height) && f.contains("shape") && f["shape"].is_array() && f["shape"].size() == 3) {
    // Shape order follows `names` when given (["height","width","channel"] or channel-first).
    int h = 0, w = 1;
    if (f.contains("names") && f["names"].is_array() && f["names"].size() == 3) {
      for (int i = 0; i < 3; ++i) {
        const auto& n = f["names"][static_cast<size_t>(i)];
        if (!n.is_string()) continue;
        if (n.get<std::string>() == "height") h = i;
        if (n.get<std::string>() == "width") w = i;
      }
    }
    const auto& s = f["shape"];
    auto dim = [&](int i) {
      const auto& d = s[static_cast<size_t>(i)];
      int64_t v = d.is_number_integer() ? d.get<int64_t>() : 0;
      return v > 0 && v < 1000000 ? static_cast<int>(v) : 0;
    };
    if (!c.height) c.height = dim(h);
    if (!c.width) c.width = dim(w);
  }
  return c;
}

// Per-episode locations that are not part of the public Episode.
struct EpisodeFiles {
  int64_t data_chunk = 0;  // v3.0: data/chunk_index; v2: the standard chunk
  int64_t data_file = 0;   // v3.0: data/file_index
  struct VideoRef {
    bool known = false;  // the episode row gives this camera's file
    int64_t chunk = 0, file = 0;
    double from_timestamp = 0;
  };
  std::vector<VideoRef> videos;  // parallel to Info::cameras
};

class LeRobotDataset final : public Dataset {
 public:
  const Info& info() const override { return info_; }
  const std::vector<Episode>& episodes() const override { return episodes_; }
  std::string id() const override { return id_; }
  Result<FrameData> ReadFrames(int64_t episode_index) const override;
  Result<VideoSource> Video(int64_t episode_index, const std::string& camera) const override;
  Result<std::vector<LabelSpan>> Labels(int64_t episode_index) const override;
  Result<std::optional<EpisodeMeta>> Metadata(int64_t episode_index) const override;

  Status Load(const std::string& root);
  void SetOptions(const OpenOptions& options) { options_ = options; }

 private:
  bool v3() const { return v3_; }
  std::string MetaPath(const std::string& rel) const { return (fs::path(info_.root) / rel).string(); }
  Status ParseInfo(sql::Connection& con);
  Status LoadEpisodesV3(sql::Connection& con);
  Status LoadEpisodesV2(sql::Connection& con);
  // Appends one block of the v3.0 episode rows (LoadEpisodesV3's columns) to episodes_/files_;
  // kCorrupt naming `dir` for a row that cannot be an episode.
  Status AppendEpisodesV3(const sql::Table& t, const std::string& dir);
  // The same for v2.0's episodes.jsonl (`path`); `line` counts the lines read so far.
  Status AppendEpisodesV2(const sql::Table& t, const std::string& path, int64_t& line);
  // Orders episodes_ (and files_ with them) by episode index, keeping the read order of equal
  // ones; kCorrupt naming `where` when an index is listed twice.
  Status SortEpisodes(const std::string& where);
  Status LoadTasks(sql::Connection& con, std::map<int64_t, std::string>& tasks);
  Status FillTasksFromData(sql::Connection& con, const std::map<int64_t, std::string>& tasks);
  TemplateVars VarsFor(size_t pos) const;
  // Absolute path of `tmpl` for the episode at `pos`, with the v2 chunk fallback; kNotFound
  // names the templated path when neither exists.
  Result<std::string> ResolvePath(const std::string& tmpl, const char* what, size_t pos,
                                  const std::string& video_key = "") const;
  // " FROM ... [WHERE episode_index = e] [ORDER BY the order column]" for one episode's rows.
  std::string FramesFrom(const std::string& file, const Schema& schema, int64_t episode_index) const;
  // A connection to the dataset's one DuckDB database (created by Load; connections are cheap,
  // a database is not).
  Result<sql::Connection> Connect() const;
  // The numeric columns of the run of a data file's episodes that starts at `pos` (a few MB
  // decoded at most, at least that episode), read once and kept while ReadFrames asks for
  // episodes of the same run. Never nullptr.
  struct FileFrames;
  Result<std::shared_ptr<const FileFrames>> FileColumns(size_t pos, const std::string& file) const;
  // The estimated decoded size of the episode at `pos` in a run (8 bytes per value read).
  int64_t DecodedBytes(size_t pos) const {
    return std::max<int64_t>(1, episodes_[pos].length) * 8 *
           (4 + std::max(0, info_.state_dim) + std::max(0, info_.action_dim));
  }
  // v2.0: the run of episode files from `pos` (whose file is `file`) on, read in one query, or
  // nullptr when they cannot be (fewer than two, or rows that are not exactly theirs in order).
  std::shared_ptr<const FileFrames> EpisodeFilesRun(sql::Connection& con, size_t pos, const std::string& file) const;
  // FrameData of rows [begin, begin + rows) of `t` (columns: episode_index, timestamp, state,
  // action, task_index).
  struct HasColumns {
    bool state = false, action = false, task_index = false;
  };
  Result<FrameData> ToFrames(const sql::Table& t, size_t begin, int64_t rows, HasColumns has, const std::string& file,
                             int64_t episode_index) const;

  Info info_;
  std::vector<Episode> episodes_;
  std::vector<EpisodeFiles> files_;
  std::string id_;
  bool v3_ = true;
  int64_t chunks_size_ = 1000;
  std::string data_template_;
  std::string video_template_;
  OpenOptions options_;
  std::string state_key_, action_key_;  // the columns read as state/action (lerobot_features.h)
  mutable std::atomic<bool> fallback_logged_{false};
  std::optional<sql::Connection> base_con_;  // set by Load; Another() is thread-safe
  // The parquet schema of a data file, described once per file (not once per episode).
  Result<Schema> FileSchema(sql::Connection* con, const std::string& file) const;
  // The positions (in episodes_) of the episodes stored in the data file of the episode at
  // `pos`, by ascending episode index (caller holds file_mu_).
  const std::vector<size_t>& FileMembersLocked(size_t pos) const;

  mutable std::mutex file_mu_;                // guards file_cache_, schemas_, members_, solo_span_
  mutable std::shared_ptr<const FileFrames> file_cache_;
  mutable std::map<std::string, Schema> schemas_;
  // v2.0: the first data file's schema, taken for every episode file (one file per episode, all
  // written with info.json's features), so a file is not described before each read; a file
  // whose read fails under it is described on its own (FileColumns). Set by Load.
  std::optional<Schema> v2_schema_;
  // v2.0: positions [first, second) of the last episode-file run that could not be read as one.
  mutable std::pair<size_t, size_t> solo_span_{0, 0};
  mutable std::map<std::pair<int64_t, int64_t>, std::vector<size_t>> members_;  // (chunk, file) -> positions
};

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

Result<sql::Connection> LeRobotDataset::Connect() const {
  if (base_con_) return base_con_->Another();
  return NewConnection();
}

// ---------------------------------------------------------------------------------------------

Status LeRobotDataset::Load(const std::string& root) {
  info_.format = Format::kLeRobot;
  info_.root = root;
  DEMIAN_ASSIGN_OR_RETURN(auto base, NewConnection());
  base_con_.emplace(std::move(base));
  DEMIAN_ASSIGN_OR_RETURN(auto con, Connect());
  DEMIAN_RETURN_IF_ERROR(ParseInfo(con));
  DEMIAN_RETURN_IF_ERROR(v3() ? LoadEpisodesV3(con) : LoadEpisodesV2(con));
  if (episodes_.empty()) return Status::Corrupt(MetaPath(v3() ? "meta/episodes" : "meta/episodes.jsonl") + ": no episodes");

  std::map<int64_t, std::string> tasks;
  DEMIAN_RETURN_IF_ERROR(LoadTasks(con, tasks));
  DEMIAN_RETURN_IF_ERROR(FillTasksFromData(con, tasks));

  // Totals come from the rows: info.json's counters are advisory and sometimes stale.
  int64_t frames = 0, next_from = 0;
  for (auto& e : episodes_) {
    if (!v3()) e.global_from = next_from;  // v2 rows carry no index range
    next_from = e.global_from + e.length;
    frames += e.length;
  }
  const auto& raw = info_.raw_info;
  if (raw.contains("total_frames") && raw["total_frames"].is_number_integer() &&
      raw["total_frames"].get<int64_t>() != frames)
    spdlog::warn("{}: info.json says total_frames={} but the episodes sum to {}", root,
                 raw["total_frames"].get<int64_t>(), frames);
  if (raw.contains("total_episodes") && raw["total_episodes"].is_number_integer() &&
      raw["total_episodes"].get<int64_t>() != static_cast<int64_t>(episodes_.size()))
    spdlog::warn("{}: info.json says total_episodes={} but the episode metadata lists {}", root,
                 raw["total_episodes"].get<int64_t>(), episodes_.size());
  info_.total_episodes = static_cast<int64_t>(episodes_.size());
  info_.total_frames = frames;
  if (info_.total_tasks == 0) {
    std::set<std::string> distinct;
    for (const auto& e : episodes_)
      for (const auto& t : e.tasks) distinct.insert(t);
    info_.total_tasks = static_cast<int64_t>(distinct.size());
  }

  // Every episode's data file must exist; a template that points nowhere fails here, naming
  // the path, rather than in the middle of a long run.
  std::set<std::string> data_files;
  for (size_t i = 0; i < episodes_.size(); ++i) {
    DEMIAN_ASSIGN_OR_RETURN(std::string f, ResolvePath(data_template_, "data_path", i));
    data_files.insert(f);
  }
  // The first file's footer tells us whether the parquet is readable at all.
  DEMIAN_ASSIGN_OR_RETURN(std::string first, ResolvePath(data_template_, "data_path", 0));
  DEMIAN_ASSIGN_OR_RETURN(Schema schema, DescribeParquet(con, first));
  if (!v3()) v2_schema_ = schema;
  for (const std::string* key : {&state_key_, &action_key_})
    if (!key->empty() && !schema.Has(*key))
      spdlog::warn("{}: info.json declares {} but the data has no such column", first, *key);

  for (size_t c = 0; c < info_.cameras.size(); ++c) {
    auto p = Video(episodes_[0].index, info_.cameras[c].key);
    info_.cameras[c].present = p.ok();
    if (!p.ok()) spdlog::info("camera {} has no video for episode {}: {}", info_.cameras[c].key,
                              episodes_[0].index, p.status().message());
    // ResolvePath's kNotFound message starts with the expected path.
    if (!p.ok() && p.status().code() == StatusCode::kNotFound) {
      const std::string& m = p.status().message();
      info_.cameras[c].missing_hint = MisplacedFileHint(root, m.substr(0, m.find(": missing (")));
      if (!info_.cameras[c].missing_hint.empty())
        spdlog::warn("camera {}: {}", info_.cameras[c].key, info_.cameras[c].missing_hint);
    }
  }

  id_ = Fnv1aHex("lerobot\n" + fs::path(root).filename().string() + "\n" + info_.codebase_version + "\n" +
                 std::to_string(info_.total_episodes) + "\n" + std::to_string(info_.total_frames) + "\n" +
                 info_.robot_type);
  return Status::Ok();
}

Status LeRobotDataset::ParseInfo(sql::Connection& con) {
  const std::string path = MetaPath("meta/info.json");
  DEMIAN_ASSIGN_OR_RETURN(info_.raw_info, LoadJson(path));
  const auto& j = info_.raw_info;
  if (!j.is_object()) return Status::Corrupt(path + ": expected a JSON object");

  info_.codebase_version = StringField(j, "codebase_version");
  const std::string& v = info_.codebase_version;
  if (v.rfind("v3", 0) == 0) {
    v3_ = true;
  } else if (v.rfind("v2", 0) == 0) {
    v3_ = false;
  } else if (v.empty()) {
    // Some exporters omit the version; the metadata layout decides.
    std::error_code ec;
    if (fs::is_directory(MetaPath("meta/episodes"), ec)) v3_ = true;
    else if (fs::exists(MetaPath("meta/episodes.jsonl"), ec)) v3_ = false;
    else return Status::Corrupt(path + ": no codebase_version and no episode metadata to tell the layout");
  } else {
    return Status::InvalidArgument(path + ": codebase_version '" + v +
                                   "' is not supported (DeMiAn reads LeRobot v2.0, v2.1 and v3.0)");
  }

  info_.robot_type = StringField(j, "robot_type");
  if (!j.contains("fps") || !j["fps"].is_number() || !(j["fps"].get<double>() > 0) ||
      !(j["fps"].get<double>() < 1e5))
    return Status::Corrupt(path + ": `fps` must be a positive number");
  info_.fps = j["fps"].get<double>();
  if (j.contains("chunks_size") && j["chunks_size"].is_number_integer() && j["chunks_size"].get<int64_t>() > 0)
    chunks_size_ = j["chunks_size"].get<int64_t>();

  data_template_ = StringField(j, "data_path");
  if (data_template_.empty())
    data_template_ = v3_ ? "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
                         : "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet";
  video_template_ = StringField(j, "video_path");
  if (video_template_.empty())
    video_template_ = v3_ ? "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
                          : "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4";

  if (!j.contains("features") || !j["features"].is_object())
    return Status::Corrupt(path + ": `features` must be an object");
  DEMIAN_ASSIGN_OR_RETURN(VectorKeys keys,
                          ChooseVectorKeys(j["features"], options_.state_key, options_.action_key, path));
  LogVectorKeys(path, keys);
  state_key_ = info_.state_key = keys.state_key;
  action_key_ = info_.action_key = keys.action_key;
  for (const auto& [key, f] : j["features"].items()) {
    if (!f.is_object()) return Status::Corrupt(path + ": feature '" + key + "' is not an object");
    std::string dtype = StringField(f, "dtype");
    if (dtype == "video") {
      info_.cameras.push_back(ParseCamera(key, f));
      continue;
    }
    if (dtype == "image") {
      spdlog::info("{}: feature {} stores images inside the parquet; not read as a camera", path, key);
      continue;
    }
    if (key != state_key_ && key != action_key_) continue;
    int64_t dim = ShapeProduct(f);
    if (dim < 0) return Status::Corrupt(path + ": feature '" + key + "' has an implausible shape");
    std::vector<std::string> names;
    if (f.contains("names")) CollectNames(f["names"], names);
    if (static_cast<int64_t>(names.size()) != dim) names.clear();  // names must index the vector
    if (key == state_key_) {
      info_.state_dim = static_cast<int>(dim);
      info_.state_names = std::move(names);
    } else {
      info_.action_dim = static_cast<int>(dim);
      info_.action_names = std::move(names);
    }
  }
  return Status::Ok();
}

Status LeRobotDataset::LoadEpisodesV3(sql::Connection& con) {
  const fs::path dir = fs::path(info_.root) / "meta" / "episodes";
  std::vector<std::string> files;
  std::error_code ec;
  if (fs::is_directory(dir, ec)) {
    for (fs::recursive_directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
      if (it->is_regular_file() && it->path().extension() == ".parquet") files.push_back(it->path().string());
  }
  if (files.empty()) return Status::NotFound((dir / "chunk-*/file-*.parquet").string() + ": no episode metadata files");
  std::sort(files.begin(), files.end());

  // Read footers one by one so a broken file is named exactly; union the columns.
  Schema all;
  for (const auto& f : files) {
    DEMIAN_ASSIGN_OR_RETURN(Schema s, DescribeParquet(con, f));
    for (const auto& [n, t] : s.columns) all.columns.emplace(n, t);
  }
  for (const char* required : {"episode_index", "length"})
    if (!all.Has(required))
      return Status::Corrupt(files[0] + ": episode metadata has no `" + std::string(required) + "` column");

  std::string list = "[";
  for (size_t i = 0; i < files.size(); ++i) list += (i ? ", " : "") + sql::Quote(files[i]);
  list += "]";
  auto col = [&](const std::string& name, const char* cast) {
    if (!all.Has(name)) return std::string("NULL::") + cast + " AS " + sql::QuoteIdent(name);
    return "CAST(" + sql::QuoteIdent(name) + " AS " + cast + ") AS " + sql::QuoteIdent(name);
  };
  std::string select = "SELECT " + col("episode_index", "BIGINT") + ", " + col("length", "BIGINT") + ", " +
                       col("tasks", "VARCHAR[]") + ", " + col("dataset_from_index", "BIGINT") + ", " +
                       col("data/chunk_index", "BIGINT") + ", " + col("data/file_index", "BIGINT");
  for (const auto& cam : info_.cameras) {
    select += ", " + col("videos/" + cam.key + "/chunk_index", "BIGINT");
    select += ", " + col("videos/" + cam.key + "/file_index", "BIGINT");
    select += ", " + col("videos/" + cam.key + "/from_timestamp", "DOUBLE");
  }
  // Streamed in blocks, without ORDER BY: a sorted query would have DuckDB hold every row and us
  // a copy of them (at 100K episodes 22 MB of the open's peak; docs/performance.md). The files
  // list their episodes in order in every dataset seen; when they do not, the rows are sorted
  // here.
  select += " FROM read_parquet(" + list + ", union_by_name = true)";
  if (const auto& raw = info_.raw_info; raw.contains("total_episodes") && raw["total_episodes"].is_number_integer()) {
    const int64_t hint = raw["total_episodes"].get<int64_t>();  // advisory; bounded before trusting it
    if (hint > 0 && hint <= kMaxEpisodesReserved) {
      episodes_.reserve(static_cast<size_t>(hint));  // a corpus-sized vector: no doubling reallocations
      files_.reserve(static_cast<size_t>(hint));
    }
  }
  Status bad_row;  // the first row refused below: returned as it is, not as a DuckDB error
  Status read = con.QueryBlocks(select, kEpisodeBlockRows, [&](const sql::Table& t) -> Status {
    bad_row = AppendEpisodesV3(t, dir.string());
    return bad_row;
  });
  if (!bad_row.ok()) return bad_row;
  if (!read.ok()) return Annotate(read, StatusCode::kCorrupt, dir.string());
  DEMIAN_RETURN_IF_ERROR(SortEpisodes(dir.string()));
  // Rows without dataset_from_index get the running sum, like v2.
  int64_t next = 0;
  for (auto& e : episodes_) {
    if (e.global_from < 0) e.global_from = next;
    next = e.global_from + e.length;
  }
  return Status::Ok();
}

Status LeRobotDataset::AppendEpisodesV3(const sql::Table& t, const std::string& dir) {
  for (size_t r = 0; r < t.rows(); ++r) {
    if (t.IsNull(0, r) || t.IsNull(1, r))
      return Status::Corrupt(dir + ": an episode row has a NULL episode_index or length");
    Episode e;
    e.index = t.Int(0, r);
    e.length = t.Int(1, r);
    if (e.length <= 0 || e.length > kMaxEpisodeFrames)
      return Status::Corrupt(dir + ": episode " + std::to_string(e.index) + " has length " +
                             std::to_string(e.length));
    if (!t.IsNull(2, r)) e.tasks = t.StringList(2, r);
    if (!e.tasks.empty()) e.task = e.tasks.front();
    e.global_from = t.IsNull(3, r) ? -1 : t.Int(3, r);
    EpisodeFiles files_row;
    files_row.data_chunk = t.IsNull(4, r) ? 0 : t.Int(4, r);
    files_row.data_file = t.IsNull(5, r) ? 0 : t.Int(5, r);
    for (size_t c = 0; c < info_.cameras.size(); ++c) {
      size_t base = 6 + 3 * c;
      EpisodeFiles::VideoRef v;
      v.known = !t.IsNull(base, r) && !t.IsNull(base + 1, r);
      if (v.known) {
        v.chunk = t.Int(base, r);
        v.file = t.Int(base + 1, r);
        v.from_timestamp = t.IsNull(base + 2, r) ? 0.0 : t.Double(base + 2, r);
      }
      files_row.videos.push_back(v);
    }
    episodes_.push_back(std::move(e));
    files_.push_back(std::move(files_row));
  }
  return Status::Ok();
}

Status LeRobotDataset::LoadEpisodesV2(sql::Connection& con) {
  const std::string path = MetaPath("meta/episodes.jsonl");
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return Status::NotFound(path + ": missing");
  // Explicit columns: no sampling-based type guess, unknown keys ignored. Streamed in file order
  // (so an error names the line) and sorted afterwards, as for v3.0.
  int64_t line = 0;
  Status bad_row;  // the first line refused below: returned as it is, not as a DuckDB error
  Status read = con.QueryBlocks(
      "SELECT episode_index, length, tasks FROM read_json(" + sql::Quote(path) +
          ", format = 'newline_delimited', maximum_object_size = 16777216, "
          "columns = {episode_index: 'BIGINT', length: 'BIGINT', tasks: 'VARCHAR[]'})",
      kEpisodeBlockRows, [&](const sql::Table& t) -> Status {
        bad_row = AppendEpisodesV2(t, path, line);
        return bad_row;
      });
  if (!bad_row.ok()) return bad_row;
  if (!read.ok()) return Annotate(read, StatusCode::kCorrupt, path);
  return SortEpisodes(path);
}

Status LeRobotDataset::AppendEpisodesV2(const sql::Table& t, const std::string& path, int64_t& line) {
  for (size_t r = 0; r < t.rows(); ++r) {
    ++line;
    if (t.IsNull(0, r) || t.IsNull(1, r))
      return Status::Corrupt(path + ": line " + std::to_string(line) + " lacks episode_index or length");
    Episode e;
    e.index = t.Int(0, r);
    e.length = t.Int(1, r);
    if (e.index < 0 || e.length <= 0 || e.length > kMaxEpisodeFrames)
      return Status::Corrupt(path + ": episode " + std::to_string(e.index) + " has length " +
                             std::to_string(e.length));
    if (!t.IsNull(2, r)) e.tasks = t.StringList(2, r);
    // The first listed task is the instruction; GR00T appends a pseudo-task ("valid").
    if (!e.tasks.empty()) e.task = e.tasks.front();
    EpisodeFiles f;
    f.data_chunk = e.index / chunks_size_;
    f.videos.resize(info_.cameras.size());
    episodes_.push_back(std::move(e));
    files_.push_back(std::move(f));
  }
  return Status::Ok();
}

Status LeRobotDataset::SortEpisodes(const std::string& where) {
  auto by_index = [&](size_t a, size_t b) { return episodes_[a].index < episodes_[b].index; };
  bool sorted = true;
  for (size_t i = 1; i < episodes_.size() && sorted; ++i) sorted = episodes_[i - 1].index <= episodes_[i].index;
  if (!sorted) {
    std::vector<size_t> order(episodes_.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), by_index);
    std::vector<Episode> episodes;
    std::vector<EpisodeFiles> files;
    episodes.reserve(order.size());
    files.reserve(order.size());
    for (size_t i : order) {
      episodes.push_back(std::move(episodes_[i]));
      files.push_back(std::move(files_[i]));
    }
    episodes_ = std::move(episodes);
    files_ = std::move(files);
  }
  for (size_t i = 1; i < episodes_.size(); ++i)
    if (episodes_[i - 1].index == episodes_[i].index)
      return Status::Corrupt(where + ": episode " + std::to_string(episodes_[i].index) + " is listed twice");
  return Status::Ok();
}

Status LeRobotDataset::LoadTasks(sql::Connection& con, std::map<int64_t, std::string>& tasks) {
  std::error_code ec;
  if (v3()) {
    const std::string path = MetaPath("meta/tasks.parquet");
    if (!fs::exists(path, ec)) {
      spdlog::warn("{}: missing; task texts come from the episode rows only", path);
      return Status::Ok();
    }
    DEMIAN_ASSIGN_OR_RETURN(Schema s, DescribeParquet(con, path));
    // pandas-written files keep the task string as the index column.
    std::string text = s.Has("task") ? "task" : s.Has("__index_level_0__") ? "__index_level_0__" : "";
    if (text.empty() || !s.Has("task_index"))
      return Status::Corrupt(path + ": expected columns task_index and task (or __index_level_0__)");
    auto t = con.Query("SELECT CAST(task_index AS BIGINT), CAST(" + sql::QuoteIdent(text) + " AS VARCHAR) FROM " +
                       ReadParquet(path) + " ORDER BY 1");
    if (!t.ok()) return Annotate(t.status(), StatusCode::kCorrupt, path);
    for (size_t r = 0; r < t->rows(); ++r)
      if (!t->IsNull(0, r)) tasks[t->Int(0, r)] = t->IsNull(1, r) ? "" : t->String(1, r);
  } else {
    const std::string path = MetaPath("meta/tasks.jsonl");
    if (!fs::exists(path, ec)) {
      spdlog::warn("{}: missing; task texts come from the episode rows only", path);
      return Status::Ok();
    }
    auto t = con.Query("SELECT task_index, task FROM read_json(" + sql::Quote(path) +
                       ", format = 'newline_delimited', columns = {task_index: 'BIGINT', task: 'VARCHAR'}) ORDER BY 1");
    if (!t.ok()) return Annotate(t.status(), StatusCode::kCorrupt, path);
    for (size_t r = 0; r < t->rows(); ++r)
      if (!t->IsNull(0, r)) tasks[t->Int(0, r)] = t->IsNull(1, r) ? "" : t->String(1, r);
  }
  info_.total_tasks = static_cast<int64_t>(tasks.size());
  return Status::Ok();
}

// v3.0 writers may leave an episode row's `tasks` NULL; the frames still carry task_index.
Status LeRobotDataset::FillTasksFromData(sql::Connection& con, const std::map<int64_t, std::string>& tasks) {
  std::map<std::string, std::vector<size_t>> by_file;  // data file -> episode positions lacking tasks
  for (size_t i = 0; i < episodes_.size(); ++i) {
    if (!episodes_[i].tasks.empty()) continue;
    DEMIAN_ASSIGN_OR_RETURN(std::string f, ResolvePath(data_template_, "data_path", i));
    by_file[f].push_back(i);
  }
  for (const auto& [file, positions] : by_file) {
    DEMIAN_ASSIGN_OR_RETURN(Schema s, DescribeParquet(con, file));
    if (!s.Has("task_index")) continue;
    std::string order = s.OrderColumn();
    std::string first = order.empty() ? "min(task_index)" : "arg_min(task_index, " + sql::QuoteIdent(order) + ")";
    std::string sql = "SELECT " + std::string(s.Has("episode_index") ? "episode_index" : "NULL::BIGINT") +
                      ", CAST(" + first + " AS BIGINT) FROM " + ReadParquet(file);
    if (s.Has("episode_index")) {
      sql += " WHERE episode_index IN (";
      for (size_t k = 0; k < positions.size(); ++k)
        sql += (k ? "," : "") + std::to_string(episodes_[positions[k]].index);
      sql += ") GROUP BY 1";
    }
    auto t = con.Query(sql);
    if (!t.ok()) return Annotate(t.status(), StatusCode::kCorrupt, file);
    for (size_t r = 0; r < t->rows(); ++r) {
      if (t->IsNull(1, r)) continue;
      auto it = tasks.find(t->Int(1, r));
      if (it == tasks.end()) continue;
      for (size_t pos : positions) {
        if (!t->IsNull(0, r) && episodes_[pos].index != t->Int(0, r)) continue;
        episodes_[pos].tasks = {it->second};
        episodes_[pos].task = it->second;
      }
    }
  }
  return Status::Ok();
}

TemplateVars LeRobotDataset::VarsFor(size_t pos) const {
  const Episode& e = episodes_[pos];
  const EpisodeFiles& f = files_[pos];
  TemplateVars vars;
  vars["episode_index"] = e.index;
  vars["episode_chunk"] = e.index / chunks_size_;
  vars["chunk_index"] = v3() ? f.data_chunk : e.index / chunks_size_;
  vars["file_index"] = v3() ? f.data_file : e.index;
  return vars;
}

Result<std::string> LeRobotDataset::ResolvePath(const std::string& tmpl, const char* what, size_t pos,
                                                const std::string& video_key) const {
  TemplateVars vars = VarsFor(pos);
  if (!video_key.empty()) {
    vars["video_key"] = video_key;
    if (v3()) {
      for (size_t c = 0; c < info_.cameras.size(); ++c) {
        if (info_.cameras[c].key != video_key) continue;
        vars["chunk_index"] = files_[pos].videos[c].chunk;
        vars["file_index"] = files_[pos].videos[c].file;
      }
    }
  }
  const std::string info_path = MetaPath("meta/info.json");
  auto rel = FormatPathTemplate(tmpl, vars);
  if (!rel.ok()) return Status::Corrupt(info_path + ": " + what + ": " + rel.status().message());
  std::string path = (fs::path(info_.root) / *rel).string();
  std::error_code ec;
  if (fs::is_regular_file(path, ec)) return path;
  if (!v3()) {
    std::string standard = StandardChunkTemplate(tmpl);
    if (standard != tmpl) {
      auto alt = FormatPathTemplate(standard, vars);
      if (alt.ok()) {
        std::string alt_path = (fs::path(info_.root) / *alt).string();
        if (fs::is_regular_file(alt_path, ec)) {
          if (!fallback_logged_.exchange(true))
            spdlog::info("{}: {} template '{}' gives {}, which does not exist; using the standard chunk "
                         "(episode_index // {}) instead, e.g. {}",
                         info_path, what, tmpl, *rel, chunks_size_, *alt);
          return alt_path;
        }
      }
    }
  }
  return Status::NotFound(path + ": missing (" + what + " template '" + tmpl + "' in " + info_path + ")");
}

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

Result<VideoSource> LeRobotDataset::Video(int64_t episode_index, const std::string& camera) const {
  DEMIAN_ASSIGN_OR_RETURN(size_t pos, Position(episode_index));
  size_t cam = info_.cameras.size();
  for (size_t c = 0; c < info_.cameras.size(); ++c)
    if (info_.cameras[c].key == camera) cam = c;
  if (cam == info_.cameras.size()) {
    std::string known;
    for (const auto& c : info_.cameras) known += (known.empty() ? "" : ", ") + c.key;
    return Status::NotFound(MetaPath("meta/info.json") + ": no camera '" + camera + "' (cameras: " +
                            (known.empty() ? "none" : known) + ")");
  }
  VideoSource v;
  v.camera = camera;
  v.frames = episodes_[pos].length;
  v.fps = info_.fps;
  if (v3()) {
    const auto& ref = files_[pos].videos[cam];
    if (!ref.known)
      return Status::NotFound(MetaPath("meta/episodes") + ": episode " + std::to_string(episode_index) +
                              " has no videos/" + camera + "/chunk_index,file_index");
    v.from_timestamp = ref.from_timestamp;
  }
  DEMIAN_ASSIGN_OR_RETURN(v.path, ResolvePath(video_template_, "video_path", pos, camera));
  return v;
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

// RoboCasa's ep_meta.json sidecar: parsed by ParseRoboCasaEpMeta (ep_meta.h, shared with the
// HDF5 reader).
Result<std::optional<EpisodeMeta>> LeRobotDataset::Metadata(int64_t episode_index) const {
  DEMIAN_RETURN_IF_ERROR(Position(episode_index).status());
  char rel[64];
  std::snprintf(rel, sizeof rel, "extras/episode_%06" PRId64 "/ep_meta.json", episode_index);
  const std::string path = MetaPath(rel);
  std::error_code ec;
  if (!fs::exists(path, ec)) return std::optional<EpisodeMeta>();
  DEMIAN_ASSIGN_OR_RETURN(nlohmann::json j, LoadJson(path));
  try {
    return std::optional<EpisodeMeta>(ParseRoboCasaEpMeta(std::move(j)));
  } catch (const std::exception& e) {  // e.g. dump() of a value holding invalid UTF-8
    return Status::Corrupt(path + ": " + FirstLine(e.what()));
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------

Result<std::unique_ptr<Dataset>> OpenLeRobot(const std::string& root, const OpenOptions& options) {
  auto ds = std::make_unique<LeRobotDataset>();
  ds->SetOptions(options);
  Status s;
  try {
    s = ds->Load(root);
  } catch (const std::exception& e) {  // nlohmann / filesystem errors on hostile metadata
    s = Status::Corrupt(root + ": " + FirstLine(e.what()));
  }
  if (!s.ok()) return s;
  return std::unique_ptr<Dataset>(std::move(ds));
}

Result<std::string> FormatPathTemplate(std::string_view tmpl, const TemplateVars& vars) {
  std::string out;
  auto bad = [&](const std::string& why) {
    return Status::InvalidArgument("path template '" + std::string(tmpl) + "': " + why);
  };
  for (size_t i = 0; i < tmpl.size(); ++i) {
    char c = tmpl[i];
    if (c == '}') {
      if (i + 1 < tmpl.size() && tmpl[i + 1] == '}') {
        out += '}';
        ++i;
        continue;
      }
      return bad("unmatched '}'");
    }
    if (c != '{') {
      out += c;
      continue;
    }
    if (i + 1 < tmpl.size() && tmpl[i + 1] == '{') {
      out += '{';
      ++i;
      continue;
    }
    size_t close = tmpl.find('}', i);
    if (close == std::string_view::npos) return bad("unmatched '{'");
    std::string_view field = tmpl.substr(i + 1, close - i - 1);
    std::string_view name = field, spec;
    if (size_t colon = field.find(':'); colon != std::string_view::npos) {
      name = field.substr(0, colon);
      spec = field.substr(colon + 1);
    }
    auto it = vars.find(name);
    if (it == vars.end()) return bad("unknown field '" + std::string(name) + "'");
    if (const auto* s = std::get_if<std::string>(&it->second)) {
      if (!spec.empty()) return bad("format spec on text field '" + std::string(name) + "'");
      out += *s;
    } else {
      int64_t v = std::get<int64_t>(it->second);
      size_t width = 0;
      bool zero = false;
      if (!spec.empty()) {
        if (spec.back() != 'd') return bad("unsupported format spec '" + std::string(spec) + "'");
        std::string_view digits = spec.substr(0, spec.size() - 1);
        if (!digits.empty() && digits[0] == '0') {
          zero = true;
          digits.remove_prefix(1);
        }
        for (char d : digits) {
          if (d < '0' || d > '9' || width > 64) return bad("unsupported format spec '" + std::string(spec) + "'");
          width = width * 10 + static_cast<size_t>(d - '0');
        }
      }
      std::string num = std::to_string(v < 0 ? -v : v);
      std::string sign = v < 0 ? "-" : "";
      if (num.size() + sign.size() < width)
        num = (zero ? sign + std::string(width - num.size() - sign.size(), '0') + num
                    : std::string(width - num.size() - sign.size(), ' ') + sign + num);
      else
        num = sign + num;
      out += num;
    }
    i = close;
  }
  return out;
}

std::string StandardChunkTemplate(std::string_view tmpl) {
  std::string out;
  size_t i = 0;
  while (i < tmpl.size()) {
    size_t at = tmpl.find("chunk-{", i);
    if (at == std::string_view::npos) break;
    size_t close = tmpl.find('}', at);
    if (close == std::string_view::npos) break;
    out.append(tmpl.substr(i, at - i));
    out += "chunk-{episode_chunk:03d}";
    i = close + 1;
  }
  out.append(tmpl.substr(i));
  return out;
}

std::string Fnv1aHex(std::string_view data) { return Hex64(Fnv1a64(data)); }

}  // namespace demian::dataset
