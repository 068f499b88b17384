// lerobot_reader.h — the LeRobot reader's dataset class (lerobot.h says what it reads and the
// rules it follows), shared by its two halves: lerobot.cc opens a dataset (info.json, the episode
// and task rows, path templates, video locations, ep_meta sidecars) and lerobot_frames.cc reads
// an episode's rows from the data parquet (frame columns in cached runs, subtask labels).
//
// Internal to src/dataset/: OpenLeRobot (lerobot.h) is the way in.
// Thread-safety: Load runs once, before the dataset is shared; after it every const method may be
// called from several threads (the frame-run cache, schemas and file groups are guarded by
// file_mu_; each call opens its own DuckDB connection to the one database).
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "dataset/dataset.h"
#include "dataset/path_template.h"
#include "sql/duck.h"

namespace demian::dataset::lerobot {

// The first line of a DuckDB error (they span several lines: the SQL with a caret), for
// one-line messages.
std::string FirstLine(const std::string& s);
// `s`'s first line prefixed with `file`, as `code`.
Status Annotate(const Status& s, StatusCode code, const std::string& file);
// A one-thread in-memory DuckDB connection (lerobot.cc says why one thread).
Result<sql::Connection> NewConnection();
// "read_parquet('<file>')".
std::string ReadParquet(const std::string& file);
// A JSON metadata file, bounded in size. Errors: NotFound, Io, Corrupt.
Result<nlohmann::json> LoadJson(const std::string& path);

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

// The schema of `file` (DESCRIBE reads no data). Errors: NotFound, Corrupt naming the file.
Result<Schema> DescribeParquet(sql::Connection& con, const std::string& file);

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
  std::string MetaPath(const std::string& rel) const { return (std::filesystem::path(info_.root) / rel).string(); }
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

  mutable std::mutex file_mu_;  // guards file_cache_, schemas_, members_, solo_span_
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

}  // namespace demian::dataset::lerobot
