// lerobot.cc — opening a LeRobot v3.0 or v2.0/v2.1 dataset (see lerobot.h for the rules it
// follows): info.json, the episode and task rows, path templates, video locations and the
// ep_meta sidecars. Reading an episode's frame rows is lerobot_frames.cc's.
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
#include "dataset/lerobot_reader.h"
#include "sql/duck.h"

namespace demian::dataset {

namespace fs = std::filesystem;

namespace lerobot {

namespace {

// Bounds on untrusted metadata: far above any real dataset, low enough to refuse garbage.
constexpr uintmax_t kMaxJsonBytes = 64u << 20;     // info.json, ep_meta.json
constexpr int64_t kMaxVectorDim = 1 << 16;          // state/action length
constexpr int64_t kMaxEpisodeFrames = 100'000'000;  // one episode's length
constexpr int64_t kMaxEpisodesReserved = 2'000'000;  // info.json's total_episodes, trusted up to this
// Episode metadata rows per streamed block.
constexpr size_t kEpisodeBlockRows = 8192;

}  // namespace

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

namespace {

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

}  // namespace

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

}  // namespace lerobot

// ---------------------------------------------------------------------------------------------

Result<std::unique_ptr<Dataset>> OpenLeRobot(const std::string& root, const OpenOptions& options) {
  auto ds = std::make_unique<lerobot::LeRobotDataset>();
  ds->SetOptions(options);
  Status s;
  try {
    s = ds->Load(root);
  } catch (const std::exception& e) {  // nlohmann / filesystem errors on hostile metadata
    s = Status::Corrupt(root + ": " + lerobot::FirstLine(e.what()));
  }
  if (!s.ok()) return s;
  return std::unique_ptr<Dataset>(std::move(ds));
}

std::string Fnv1aHex(std::string_view data) { return Hex64(Fnv1a64(data)); }

}  // namespace demian::dataset

