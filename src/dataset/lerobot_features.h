// lerobot_features.h — reading LeRobot datasets as they are found: which features are the state
// and action vectors, and where a camera's videos are when info.json points elsewhere.
//
// State and action columns. Writers name them `observation.state` / `action` (LeRobot's own
// robots), `state` / `actions`, `observation.joint_state`, `observation.eef_pos`, ... What
// decides is the feature's declaration in info.json: a usable vector has a numeric dtype (float*,
// int*, uint*; not bool, string, video, image or language) and a one-dimensional shape (every
// other dimension 1). Bookkeeping columns (timestamp, frame_index, episode_index, index,
// task_index, next.*) never are. Among the usable features the name only orders the candidates:
//   state:  observation.state; state; observation.{joint_state(s), joints, joint_positions, qpos,
//           proprio, proprioception, robot_state, states}; observation.{eef_pos, ee_pos, eef_pose,
//           ee_pose, cartesian_position, tcp_pose}; any other name containing "state"; any other
//           observation.* vector of 2 or more values.
//   action: action; actions; any other name starting with "action"; any other containing "action".
// Ties go to the alphabetically first name. A scalar (shape [1]) is taken only under one of the
// two first names of each list. An explicit key (--state-key / --action-key) must name a usable
// feature; otherwise kInvalidArgument lists the usable ones.
//
// Thread-safety: pure functions (MisplacedFileHint reads the directory tree).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"

namespace demian::dataset {

struct VectorKeys {
  std::string state_key;   // "" = no usable state vector
  std::string action_key;  // "" = no usable action vector
  int64_t state_dim = 0, action_dim = 0;
  // Every feature name with its dtype and shape as declared ("state float32[34]", "observation.
  // images.top video"), for messages.
  std::vector<std::string> seen;
};

// Picks the state and action features of info.json's `features` object. `state_key` /
// `action_key` override the choice ("" = detect). `info_path` only names the file in errors.
Result<VectorKeys> ChooseVectorKeys(const nlohmann::json& features, const std::string& state_key,
                                    const std::string& action_key, const std::string& info_path);

// Says which columns were chosen when they are not LeRobot's default names (info), and warns
// with the feature names seen when there is no usable state (or neither vector).
void LogVectorKeys(const std::string& info_path, const VectorKeys& keys);

// When a file the metadata expects at `expected` (absolute, under `root`) is missing: where
// files with the same trailing path (e.g. chunk-000/file-000.mp4 under the same camera key) are,
// as "found <rel> instead (info.json's video_path says <expected rel>)"; "" when none is. Looks
// at most a few directory levels deep and at a bounded number of entries.
std::string MisplacedFileHint(const std::string& root, const std::string& expected);

}  // namespace demian::dataset
