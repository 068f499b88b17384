// egoverse.h — the EgoVerse reader behind Dataset::Open (format "egoverse").
//
// Layout (GaTech-RL2/EgoVerse CONTRIBUTING_DATA.md §6 and egomimic/rldb/zarr/zarr_writer.py; no
// public sample was at hand, docs/egoverse.md lists what was checked against what):
//   <episode_hash>.zarr/              one Zarr v3 group per episode (zarr.h reads it)
//     zarr.json                       attributes: embodiment, total_frames, fps, task_name,
//                                     task_description (older writers: task), features, ...
//     images.<camera>/                variable_length_bytes, one JPEG per element, inner chunk
//                                     (1,), one shard per array
//     left.obs_ee_pose, right.obs_ee_pose, obs_head_pose
//                                     float64 (T, 7): x, y, z, qw, qx, qy, qz in the SLAM world
//                                     frame; 1e9 marks a frame whose hand was not tracked
//     annotations/                    variable_length_bytes, each a UTF-8 JSON object
//                                     {"text", "start_idx", "end_idx"}
//   Arrays are padded to a multiple of the 100-frame chunk (numbers with zeros, images with
//   copies of the last frame): `total_frames` is the episode's length, never the array's.
//
// `path` is one episode group, or a directory (optionally itself a Zarr group) whose child
// directories are episode groups (a zarr.json whose attributes hold total_frames).
//
// What the Dataset view makes of it:
//   * Episodes: the episode groups sorted by directory name (episode hashes are UTC times, so
//     this is recording order); Episode::index is the position 0..n-1; length = total_frames;
//     task = task_description, else task, else task_name.
//   * Info: robot_type = `embodiment` of the first episode (human_bimanual, human_left_arm,
//     human_right_arm, eva_*), fps = its `fps`; raw_info = {"first_episode": its directory
//     name, "attributes": its attributes}. Cameras = the
//     `images.*` arrays of the first episode, codec "jpeg", size from features[key].shape
//     [H, W, 3] when given, else from decoding its frame 0.
//   * ReadFrames: observation.state is 21 values per frame, always in this order —
//     left.obs_ee_pose (0-6), right.obs_ee_pose (7-13), obs_head_pose (14-20), each
//     x, y, z, qw, qx, qy, qz; names "left.obs_ee_pose.x" ... An absent array and a frame
//     carrying the missing sentinel (any |value| >= 1e8: the writers use 1e9) are NaN for the
//     whole pose. No action vector; timestamps are frame / fps.
//   * Video: a VideoSource whose `decode` reads one JPEG element of the camera's array.
//   * Labels: the `annotations` spans. end_idx is INCLUSIVE, as the loader that reads them for
//     training treats it (egomimic ZarrDataset._annotation_text_for_frame: start <= frame <=
//     end), so a span is frames [start_idx, end_idx + 1). CONTRIBUTING_DATA.md §8.1 calls the end
//     exclusive and later loader versions use start <= frame < end; the difference is one frame
//     per span. An end_idx equal to total_frames (an exclusive end at the episode's end) is
//     taken as the last frame. Spans are sorted by start.
//   * Metadata: nullopt (the episode attributes name no objects or fixtures).
//   * id(): FNV-1a 64 of "egoverse\n<root dir name>\n<episode names>\n<frames>".
//
// Bounds: at most 1,000,000 episodes, total_frames at most 10,000,000, 100,000 spans, JPEGs of
// at most 16384 pixels a side; every array must have at least total_frames rows and the pose
// arrays exactly 7 columns.
//
// Thread-safety: as Dataset; the reader keeps only metadata, and each call opens the arrays it
// reads (the decoders it hands out keep theirs).
#pragma once

#include <memory>
#include <string>

#include "common/status.h"
#include "dataset/dataset.h"

namespace demian::dataset {

// True when `dir` is an EgoVerse store: it has a zarr.json, or a child directory does.
bool LooksLikeEgoVerse(const std::string& dir);

// Opens an episode group or a directory of them. kNotFound: no episode group under `path`;
// kCorrupt: a zarr.json that does not parse, a missing or wrong attribute (the message names
// the file and the attribute).
Result<std::unique_ptr<Dataset>> OpenEgoVerse(const std::string& path);

}  // namespace demian::dataset
