// lerobot_test_dataset.h — builds small LeRobot datasets for tests (header-only, tests only).
//
// WriteSyntheticV30(dir) writes a LeRobot v3.0 dataset whose every value is known:
//   fps 10; 3 episodes: 0 (20 frames) and 1 (15 frames) share data chunk-000/file-000.parquet
//   and videos/observation.images.front/chunk-000/file-000.mp4 (episode 1 starts at 2.0 s);
//   episode 2 (10 frames) is alone in file-001 (data and video).
//   observation.state float[3] = {episode, frame, 0.5}, names {"motors": [x, y, gripper]};
//   action float[2] = {frame * 0.1, episode}, names null; timestamp = frame / 10.
//   tasks.parquet keeps the text in `task`: 0 "pick the cube", 1 "push the button",
//   2 "open the drawer", 3 "valid". Episode rows: 0 ["pick the cube"], 1 NULL (frames carry
//   task_index 1), 2 ["open the drawer", "valid"].
//   language_persistent: episode 0 has subtasks "reach" @0.0 s, "grasp" @0.8 s, "lift" @1.5 s and
//   a "plan" atom (not a subtask); episode 1 has an empty list; file-001 has no such column.
//   extras/episode_000000/ep_meta.json: RoboCasa-style object_cfgs and fixture_refs.
// Videos are made with the ffmpeg CLI (testsrc, 64x64, 10 fps, H.264).
// Ownership: writes under the directory it is given and keeps nothing. Thread-safety: concurrent
// calls must write to distinct directories.
#pragma once

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "sql/duck.h"
#include "testing/testing.h"

namespace demian::dataset::testdata {

inline const char* kSyntheticInfoJson = R"({
  "codebase_version": "v3.0",
  "robot_type": "toy_gripper",
  "total_episodes": 3,
  "total_frames": 45,
  "total_tasks": 4,
  "chunks_size": 1000,
  "fps": 10,
  "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
  "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
  "features": {
    "observation.images.front": {"dtype": "video", "shape": [64, 64, 3],
      "names": ["height", "width", "channels"],
      "info": {"video.height": 64, "video.width": 64, "video.codec": "h264", "video.fps": 10}},
    "observation.state": {"dtype": "float32", "shape": [3], "names": {"motors": ["x", "y", "gripper"]}},
    "action": {"dtype": "float32", "shape": [2], "names": null},
    "timestamp": {"dtype": "float32", "shape": [1], "names": null},
    "frame_index": {"dtype": "int64", "shape": [1], "names": null},
    "episode_index": {"dtype": "int64", "shape": [1], "names": null},
    "index": {"dtype": "int64", "shape": [1], "names": null},
    "task_index": {"dtype": "int64", "shape": [1], "names": null},
    "language_persistent": {"dtype": "language", "shape": [1], "names": null}
  }
})";

inline ::testing::AssertionResult MakeVideo(const std::string& path, double seconds) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  auto r = ::demian::testing::Run({"ffmpeg", "-v", "error", "-y", "-f", "lavfi", "-i", "testsrc=size=64x64:rate=10",
                                   "-t", std::to_string(seconds), "-c:v", "libx264", "-pix_fmt", "yuv420p", path});
  if (r.exit_code != 0) return ::testing::AssertionFailure() << "ffmpeg failed: " << r.err;
  return ::testing::AssertionSuccess();
}

// Frames of one episode as a SQL query (range() rows -> frame columns).
inline std::string FramesSql(int episode, int length, int global_from, int task_index, const std::string& language) {
  std::string e = std::to_string(episode);
  return "SELECT [" + e + "::FLOAT, i::FLOAT, 0.5::FLOAT] AS \"observation.state\", [(i * 0.1)::FLOAT, " + e +
         "::FLOAT] AS action, (i / 10.0)::FLOAT AS timestamp, i::BIGINT AS frame_index, " + e +
         "::BIGINT AS episode_index, (i + " + std::to_string(global_from) + ")::BIGINT AS \"index\", " +
         std::to_string(task_index) + "::BIGINT AS task_index" + (language.empty() ? "" : ", " + language) +
         " FROM range(" + std::to_string(length) + ") t(i)";
}

inline std::string Atom(const std::string& content, const std::string& style, double ts) {
  return "{'role': 'assistant', 'content': '" + content + "', 'style': '" + style +
         "', 'timestamp': " + std::to_string(ts) + "::DOUBLE, 'camera': NULL::VARCHAR, 'tool_calls': NULL::VARCHAR}";
}

inline ::testing::AssertionResult WriteSyntheticV30(const std::filesystem::path& dir) {
  namespace fs = std::filesystem;
  fs::create_directories(dir / "meta/episodes/chunk-000");
  fs::create_directories(dir / "data/chunk-000");
  fs::create_directories(dir / "extras/episode_000000");
  ::demian::testing::WriteFile((dir / "meta/info.json").string(), kSyntheticInfoJson);
  auto con = ::demian::sql::Connection::Open("");
  if (!con.ok()) return ::testing::AssertionFailure() << con.status().ToString();
  auto q = [&](const std::string& sql) { return ::demian::sql::Quote(sql); };
  std::string d = dir.string();
  std::string ep0_lang = "[" + Atom("reach", "subtask", 0.0) + ", " + Atom("grasp", "subtask", 0.8) + ", " +
                         Atom("think first", "plan", 0.0) + ", " + Atom("lift", "subtask", 1.5) +
                         "] AS language_persistent";
  std::string ep1_lang = "CAST([] AS STRUCT(role VARCHAR, content VARCHAR, style VARCHAR, timestamp DOUBLE, "
                         "camera VARCHAR, tool_calls VARCHAR)[]) AS language_persistent";
  std::string sql =
      "COPY (" + FramesSql(0, 20, 0, 0, ep0_lang) + " UNION ALL " + FramesSql(1, 15, 20, 1, ep1_lang) +
      " ORDER BY \"index\") TO " + q(d + "/data/chunk-000/file-000.parquet") + " (FORMAT parquet);" +
      "COPY (" + FramesSql(2, 10, 35, 2, "") + ") TO " + q(d + "/data/chunk-000/file-001.parquet") +
      " (FORMAT parquet);" +
      "COPY (SELECT * FROM (VALUES (0::BIGINT, 'pick the cube'), (1, 'push the button'), (2, 'open the drawer'), "
      "(3, 'valid')) t(task_index, task)) TO " + q(d + "/meta/tasks.parquet") + " (FORMAT parquet);" +
      "COPY (SELECT * FROM (VALUES "
      "(0::BIGINT, ['pick the cube'], 20::BIGINT, 0::BIGINT, 20::BIGINT, 0::BIGINT, 0::BIGINT, 0::BIGINT, 0::BIGINT, 0.0::DOUBLE, 2.0::DOUBLE),"
      "(1, NULL, 15, 20, 35, 0, 0, 0, 0, 2.0, 3.5),"
      "(2, ['open the drawer', 'valid'], 10, 35, 45, 0, 1, 0, 1, 0.0, 1.0)) "
      "t(episode_index, tasks, length, dataset_from_index, dataset_to_index, \"data/chunk_index\", "
      "\"data/file_index\", \"videos/observation.images.front/chunk_index\", "
      "\"videos/observation.images.front/file_index\", \"videos/observation.images.front/from_timestamp\", "
      "\"videos/observation.images.front/to_timestamp\")) TO " +
      q(d + "/meta/episodes/chunk-000/file-000.parquet") + " (FORMAT parquet);";
  auto s = con->Execute(sql);
  if (!s.ok()) return ::testing::AssertionFailure() << s.ToString();
  ::demian::testing::WriteFile((dir / "extras/episode_000000/ep_meta.json").string(), R"({
    "layout_id": 3, "style_id": 7, "lang": "pick the cube",
    "object_cfgs": [
      {"name": "obj", "type": "object", "info": {"cat": "apple", "mjcf_path": "x.xml"}},
      {"name": "container", "obj_groups": "plate"},
      {"name": "distr_counter"}
    ],
    "fixture_refs": {"counter": "counter_main_group", "sink": "sink_main", "counter2": "counter_main_group"}
  })");
  auto v0 = MakeVideo(d + "/videos/observation.images.front/chunk-000/file-000.mp4", 3.5);
  if (!v0) return v0;
  return MakeVideo(d + "/videos/observation.images.front/chunk-000/file-001.mp4", 1.0);
}

// Copies a (read-only) fixture into `dest` and makes the copy writable, so a test may corrupt it.
inline void CopyWritable(const std::string& from, const std::filesystem::path& dest) {
  namespace fs = std::filesystem;
  // fs::copy would carry the fixture's read-only directory modes over and then fail to fill them.
  fs::create_directories(dest);
  for (auto& e : fs::recursive_directory_iterator(from)) {
    fs::path target = dest / fs::relative(e.path(), from);
    if (e.is_directory()) {
      fs::create_directories(target);
    } else if (e.is_regular_file()) {
      fs::copy_file(e.path(), target, fs::copy_options::overwrite_existing);
      fs::permissions(target, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::add);
    }
  }
}

}  // namespace demian::dataset::testdata
