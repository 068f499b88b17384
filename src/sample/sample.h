// sample.h — writes DeMiAn's own small LeRobot v3.0 dataset (`demian sample`).
//
// Scripted episodes of a simple two-finger gripper (MJCF in scene.cc) doing the atomic tasks of
// the task suite (suites/sample.json, sample/tasks.h) in turn: episode i does task i mod N
// ("pick up the red cube and place it on the green pad", "open the drawer", "press the button",
// "pick up the blue cube and place it on the yellow pad", "close the drawer", ...). These are the
// tasks `demian eval --suite sample` measures, on the same simulator and controller. Simulated with MuJoCo 2.2.2, rendered headless with
// OSMesa from two cameras, encoded as H.264 mp4 (all episodes of a camera in one file, as v3.0
// does). Same options -> same numbers (parquet values, metadata); the mp4 bytes are also
// reproducible with the same FFmpeg/x264 build.
//
// Layout written under `out`:
//   meta/info.json                    codebase_version "v3.0", robot_type "demian_sample_gripper",
//                                     fps, features (observation.state float32[4] names
//                                     eef.x eef.y eef.z gripper.opening; action float32[4] names
//                                     target.x target.y target.z gripper.command; timestamp,
//                                     frame_index, episode_index, index, task_index; video features
//                                     with info{video.codec, video.height, video.width, video.fps,
//                                     video.pix_fmt, ...}), data_path, video_path, totals, splits
//   meta/stats.json                   per feature min/max/mean/std/count (+ q01..q99 for numbers)
//   meta/tasks.parquet                task_index BIGINT, task VARCHAR
//   meta/episodes/chunk-000/file-000.parquet
//                                     episode_index, tasks VARCHAR[], length, dataset_from_index,
//                                     dataset_to_index, data/chunk_index, data/file_index,
//                                     videos/<key>/{chunk_index, file_index, from_timestamp,
//                                     to_timestamp}, meta/episodes/{chunk_index, file_index}
//   data/chunk-000/file-000.parquet   one row per frame: action FLOAT[], observation.state FLOAT[],
//                                     timestamp FLOAT, frame_index, episode_index, index,
//                                     task_index BIGINT
//   videos/<key>/chunk-000/file-000.mp4   keys observation.images.front, observation.images.wrist
//   extras/episode_XXXXXX/ep_meta.json    see below
//   meta/demian_script.jsonl          the controller's ground truth, see below
//
// Units: metres in the robot base frame, +x forward (away from the base), +y left, +z up; the
// table top is z = 0. gripper.opening is in [0, 1] (1 fully open, 0 fingers touching);
// holding the cube reads about 0.3, the drawer handle about 0.16. gripper.command is 1 (open)
// or 0 (close); the action of frame f is the command held from frame f to f + 1 (what the
// controller wants the end-effector at by frame f + 1). Frame f of an episode is at timestamp f / fps; in the mp4 it is at
// videos/<key>/from_timestamp + f / fps.
//
// extras/episode_XXXXXX/ep_meta.json (XXXXXX = episode index, 6 digits), one JSON object:
//   "lang": task text (as RoboCasa), "episode_index": int, "task_index": int,
//   "objects": [{"name", "category", "color", "pos": [x,y,z]}]            (the cubes present:
//                                                                         "cube" red, "blue_cube")
//   "fixture_list": [{"name", "category", "color", "pos": [x,y,z]}]       (table, pads present
//                                                                         "pad" green, "yellow_pad";
//                                                                         drawer, button)
//   "object_cfgs": [{"name", "info": {"cat", "color"}, "placement": {"pos": [x,y,z]}}]
//                                                                         (RoboCasa's shape)
//   "fixtures": {"<name>": {"cls", "category", "color", "pos": [x,y,z]}}  (RoboCasa's shape)
//   "layout_id": 0, "style_id": 0
//
// meta/demian_script.jsonl, one line per episode:
//   {"episode_index": int, "task": text, "task_index": int, "length": frames,
//    "phases": [{"name": "approach", "from": 0, "to": 23, "motion": ["forward", "down"],
//                "gripper": "none"|"close"|"open", "label": "move above the red cube",
//                "target": [x,y,z]}, ...]}
//   With --noise, each line also has "noise" (the perturbation's standard deviation the episode
//   was recorded with, 0 when every draw failed) and "noise_draws".
//   Phases are contiguous episode-relative frame ranges [from, to). "motion" lists, in x, y, z
//   order, the words for the axes whose commanded displacement in the phase exceeds 2 cm
//   (forward/backward, left/right, up/down); "gripper" is "close" or "open" when the phase
//   changes the gripper command, else "none". The measured state follows the command with a
//   lag of a few frames.
//
// Thread-safety: WriteSampleDataset renders with OSMesa on the calling thread; do not run two
// at once in one thread. Errors: kInvalidArgument for out-of-range options or an `out` that
// already holds a dataset (without `force`); kIo when files cannot be written; kUnavailable when
// headless rendering is unavailable; kInternal for a bug (MuJoCo or DuckDB refusing our input).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"
#include "sample/tasks.h"

namespace demian::sample {

struct SampleOptions {
  std::string out;        // directory to create (parents are created too)
  int episodes = 6;       // [1, 5000]; episode i does the i-th task of `tasks` (cyclically)
  std::string suite = "sample";     // task suite: built-in name or path (sample/tasks.h)
  std::vector<std::string> tasks;   // atomic task names or texts; empty = every atomic task
  uint64_t seed = 0;
  int width = 128;        // even, [16, 1024]
  int height = 128;       // even, [16, 1024]
  int fps = 20;           // [5, 60]
  bool force = false;     // replace a dataset already in `out`
  // Noise-injected demonstrations (DART, Laskey et al. 2017): > 0 adds to the executed target a
  // perturbation of this standard deviation (metres per axis; an Ornstein-Uhlenbeck process
  // with a 0.5 s time constant, drawn per episode from the seed) while the recorded action
  // stays the plan's command, so the demonstrations show the expert correcting from states off
  // its path. An episode whose perturbed run fails the task is drawn again (up to 8 draws),
  // then recorded unperturbed; meta/demian_script.jsonl gives each episode's "noise" and
  // "noise_draws". [0, 0.05].
  double noise = 0;
};

struct SampleSummary {
  std::string root;                  // absolute path of the dataset
  int64_t episodes = 0;
  int64_t frames = 0;
  std::vector<std::string> tasks;    // by task_index
  std::vector<std::string> cameras;  // feature keys
  std::string codec;                 // "h264" (or "mpeg4" without libx264)
};

constexpr const char* kRobotType = "demian_sample_gripper";

Result<SampleSummary> WriteSampleDataset(const SampleOptions& options);

// The extras/episode_XXXXXX/ep_meta.json document of an episode (also what `demian eval` hands
// the kinematic annotator for ground-truth injection).
nlohmann::ordered_json EpisodeMetaJson(int episode, int task_index, const AtomicTask& task, const Layout& layout);

// Where things are in `layout`: {"objects": [...], "fixtures": [...]}, each {name, category,
// color, pos [x, y, z] in metres} — ep_meta.json's "objects" and "fixture_list" (`demian eval`
// writes it with every episode's outcome).
nlohmann::ordered_json LayoutJson(const Layout& layout);

}  // namespace demian::sample
