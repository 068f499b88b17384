// dataset.h — the one view of a demonstration corpus that the rest of DeMiAn uses.
//
// Open() detects the format from what is on disk and returns a Dataset:
//   * LeRobot v3.0  (meta/info.json, meta/episodes/chunk-*/file-*.parquet, meta/tasks.parquet,
//                    many episodes per data parquet and per mp4)
//   * LeRobot v2.0/v2.1 (meta/info.json, meta/episodes.jsonl, meta/tasks.jsonl, one parquet and
//                    one mp4 per episode)
//   * robomimic / RoboCasa HDF5 (data/demo_N/{actions,obs/*,states}, attributes ep_meta, env_args)
//   * MolmoBot trajectories HDF5 and EgoVerse Zarr v3 (issue 7)
// Parquet and JSON are read through DuckDB (sql/duck.h), HDF5 through libhdf5.
//
// Frame indices handed to and returned by this API are episode-relative: 0 .. length-1.
//
// Ownership: the caller owns the Dataset. Values returned are owned copies.
// Thread-safety: const methods may be called from several threads at once; ReadFrames and
// Metadata open their own DuckDB connection or HDF5 handle per call.
//
// Errors: every failure names the file concerned. kNotFound: a file the layout requires is
// missing (or an episode/camera that does not exist); kCorrupt: a file exists but does not parse
// (bad JSON, unreadable parquet, wrong HDF5 layout); kInvalidArgument: the path is not a
// dataset of any known format.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/image.h"
#include "common/status.h"

namespace demian::dataset {

enum class Format { kLeRobot, kHdf5, kMolmoBot, kEgoVerse };
// "lerobot", "hdf5", "molmobot", "egoverse" — the `format` field of `demian inspect --json`.
const char* FormatName(Format f);

struct Camera {
  std::string key;     // e.g. "observation.images.ego_view"
  std::string codec;   // "h264", "av1", "mpeg4", "jpeg" (per-frame images), "raw" (HDF5 arrays)
  int width = 0;
  int height = 0;
  bool present = false;  // its files (or arrays) exist for at least the first episode
  std::string missing_hint = "";  // when !present: where files with the expected names are
};

struct Info {
  Format format = Format::kLeRobot;
  std::string root;              // absolute path of the dataset
  std::string codebase_version;  // "v3.0", "v2.1", "v2.0"; "" for non-LeRobot formats
  std::string robot_type;
  double fps = 0;
  int64_t total_episodes = 0;
  int64_t total_frames = 0;
  int64_t total_tasks = 0;
  std::vector<Camera> cameras;
  int state_dim = 0;
  int action_dim = 0;
  std::vector<std::string> state_names;   // per index, when the metadata names them
  std::vector<std::string> action_names;
  // LeRobot: the feature columns read as state and action (detected or chosen, see
  // lerobot_features.h); "" when none is usable, and for other formats.
  std::string state_key;
  std::string action_key;
  nlohmann::json raw_info;  // meta/info.json as read (LeRobot), or the file's attributes
};

// Longest episode any reader accepts (frames): bounds what a hostile file's declared length can
// make a reader allocate.
inline constexpr int64_t kMaxEpisodeFrames = 10'000'000;

struct Episode {
  int64_t index = 0;
  int64_t length = 0;           // frames
  std::string task;             // the episode's task description (first real task)
  std::vector<std::string> tasks;  // every task the episode lists, in order
  int64_t global_from = 0;      // dataset-wide frame index of frame 0 (LeRobot `index`)
};

// Per-frame numeric columns of one episode, row-major.
struct FrameData {
  int64_t frames = 0;
  std::vector<double> timestamp;  // seconds, `frames` values
  int state_dim = 0;
  std::vector<double> state;      // frames * state_dim
  int action_dim = 0;
  std::vector<double> action;     // frames * action_dim
  std::vector<int64_t> task_index;  // per frame, when the dataset has it (else empty)

  double State(int64_t frame, int i) const { return state[static_cast<size_t>(frame) * state_dim + i]; }
  double Action(int64_t frame, int i) const { return action[static_cast<size_t>(frame) * action_dim + i]; }
};

// Where the frames of (episode, camera) come from.
struct VideoSource {
  std::string camera;
  int64_t frames = 0;        // the episode's length
  double fps = 0;
  // Encoded video: the file, and the time of the episode's frame 0 inside it (LeRobot v3.0:
  // from_timestamp; 0 for per-episode files). Frame i is at from_timestamp + i / fps.
  std::string path;
  double from_timestamp = 0;
  // Datasets that store frames as arrays or per-frame JPEGs supply a decoder instead; `path`
  // is then empty. Called from the caller's thread.
  std::function<Result<Image>(int64_t frame)> decode;
};

// A labelled span inside an episode, episode-relative [from, to).
struct LabelSpan {
  int64_t from = 0;
  int64_t to = 0;
  std::string label;
};

// Scene facts about an episode (RoboCasa ep_meta.json, MolmoBot obs_scene, ...).
struct EpisodeMeta {
  std::string scene;                 // e.g. layout/style or room description; may be empty
  std::vector<std::string> objects;  // object names/categories
  std::vector<std::string> fixtures; // fixture names (counter, cabinet, ...)
  nlohmann::json raw;                // the sidecar as read
};

// Choices a user can make when opening (the CLI's --state-key / --action-key).
struct OpenOptions {
  std::string state_key;   // LeRobot feature to read as the state ("" = detect)
  std::string action_key;  // ... as the action ("" = detect)
};

class Dataset {
 public:
  // Detects the format of `path` and opens it; reads and validates the metadata.
  // kInvalidArgument when `options` name keys for a format that has no feature columns (only
  // LeRobot datasets do), or keys that are not usable features.
  static Result<std::unique_ptr<Dataset>> Open(const std::string& path);
  static Result<std::unique_ptr<Dataset>> Open(const std::string& path, const OpenOptions& options);

  virtual ~Dataset() = default;

  virtual const Info& info() const = 0;
  virtual const std::vector<Episode>& episodes() const = 0;

  // A stable identifier of the dataset (the same for the same data wherever it is mounted),
  // used in segment ids so reruns and shards agree.
  virtual std::string id() const = 0;

  // Numeric columns of one episode (state/action/timestamp).
  virtual Result<FrameData> ReadFrames(int64_t episode_index) const = 0;

  // Where (episode, camera) frames are; kNotFound if the camera has no files for it.
  virtual Result<VideoSource> Video(int64_t episode_index, const std::string& camera) const = 0;

  // Subtask spans recorded in the dataset (LeRobot `language_persistent` rows, HDF5 phase
  // labels, EgoVerse annotations); empty when there are none.
  virtual Result<std::vector<LabelSpan>> Labels(int64_t episode_index) const = 0;

  // Episode metadata sidecar, or nullopt when the dataset has none.
  virtual Result<std::optional<EpisodeMeta>> Metadata(int64_t episode_index) const = 0;

  // Index into episodes() of the episode with this index, or -1.
  int64_t Find(int64_t episode_index) const;
  // The same as a Result: kNotFound "<root>: no episode N (the dataset has K)" when absent. The
  // readers' per-episode calls start with it.
  Result<size_t> Position(int64_t episode_index) const;
};

}  // namespace demian::dataset
