// lerobot.h — the LeRobot reader behind Dataset::Open (codebase v3.0 and v2.0/v2.1). Opening a
// dataset is lerobot.cc, reading an episode's rows lerobot_frames.cc (both over lerobot_reader.h).
//
// Layouts (facts checked against real files, see SPEC.md section 5):
//   v3.0  meta/info.json, meta/episodes/chunk-*/file-*.parquet (one row per episode, with the
//         episode's data file and, per camera, its mp4 file and from_timestamp), meta/tasks.parquet
//         (task text in `task` or, from older writers, `__index_level_0__`). Many episodes share
//         one data parquet and one mp4 per camera.
//   v2.x  meta/info.json, meta/episodes.jsonl, meta/tasks.jsonl, one data parquet and one mp4 per
//         camera per episode.
// Every table is read through DuckDB (sql/duck.h); the JSON documents (info.json, RoboCasa
// ep_meta.json sidecars) are loaded with DuckDB's read_text and parsed with nlohmann::json.
//
// What OpenLeRobot() does up front (so `demian inspect` catches broken datasets): parses
// info.json, reads all episode and task rows, checks that every episode's data file exists, reads
// the parquet footer (schema) of the first data file and checks each declared camera's file for
// the first episode (Camera::present). Frame data is read only by ReadFrames/Labels, one episode
// at a time (v3.0: the shared file filtered by episode_index, so memory is bounded by one
// episode, not by the file).
//
// Rules worth knowing (each documented where it is implemented):
//   * Episode::task is the first task the episode lists; GR00T's pseudo-task "valid" comes after
//     the real one and stays in Episode::tasks. When a v3.0 episode row's `tasks` is NULL, the
//     task is the one named by the task_index of the episode's first frame.
//   * Info::total_episodes/total_frames are counted from the episode rows (sum of lengths), not
//     copied from info.json; a disagreement is logged, and raw_info keeps the declared values.
//   * v2 path templates whose chunk field is written with the episode index
//     (`chunk-{episode_index:03d}`) are resolved to the standard chunk
//     (`episode_index // chunks_size`) when the templated path does not exist; logged once.
//   * Labels(): rows of the `language_persistent` column whose `style` is "subtask" (LeRobot's
//     annotation pipeline writes role "assistant", style "subtask", `timestamp` = start time in
//     episode seconds; the same persistent list is repeated on every frame row). Each distinct
//     (timestamp, content) starts a span that runs to the next start or to the episode's end.
//   * The state and action columns are chosen from info.json's features by dtype and shape,
//     `observation.state` / `action` first, then the common variants (`state`, `actions`,
//     `observation.joint_state`, ...; lerobot_features.h); OpenOptions override. Info::state_key /
//     action_key say which were read. A camera without files gets Camera::missing_hint when
//     files with the expected names sit elsewhere (e.g. `video/` for `videos/`).
//   * id(): 16 hex digits, FNV-1a 64 of "lerobot\n<basename of root>\n<codebase_version>\n
//     <episodes>\n<frames>\n<robot_type>" — independent of where the dataset is mounted.
//
// Reading frames: the dataset keeps one in-memory DuckDB database (const methods open a cheap
// connection to it per call), and ReadFrames reads a data file's numeric columns once for every
// episode in it (LeRobot v3 packs many episodes per file), in runs of consecutive episodes of
// at most a few MB decoded, keeping the last run while the next episodes come from it. Rows are
// scanned in file order and checked to be in (episode_index, index) order; only a file that is
// not is read again sorted. A v2.0 dataset (one file per episode) takes the first file's schema
// for all its files (so Labels() looks for `language_persistent` only when the first file has
// it) and reads up to 16 consecutive episode files in one query, kept like a v3.0 run; a run
// whose rows are not exactly its files' episodes in order, or a file whose read fails under the
// shared schema, is read file by file (described on its own when it has to be).
// Thread-safety: as Dataset (the file cache is guarded by a mutex).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <variant>

#include "common/status.h"
#include "dataset/dataset.h"
#include "dataset/path_template.h"  // FormatPathTemplate, StandardChunkTemplate: the data/video paths

namespace demian::dataset {

// Opens the LeRobot dataset rooted at `root` (the directory holding meta/info.json).
// kNotFound: info.json, the episode metadata, a data file or the root is missing;
// kCorrupt: a metadata file does not parse or contradicts itself;
// kInvalidArgument: info.json names a codebase_version this reader does not know.
// `options` choose the state/action columns (lerobot_features.h); kInvalidArgument when one
// names no usable feature.
Result<std::unique_ptr<Dataset>> OpenLeRobot(const std::string& root, const OpenOptions& options = {});

// FNV-1a 64 of `data` as 16 lower-case hex digits (the dataset id hash).
std::string Fnv1aHex(std::string_view data);

}  // namespace demian::dataset
