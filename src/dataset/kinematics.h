// kinematics.h — forward kinematics of a serial arm, from an embodiment preset's "kinematics"
// block: where the end-effector is, in the arm's base frame, for recorded joint positions.
//
// Joint-space datasets (SO-100, ALOHA, xArm, Franka, ... recorded as joint angles) say nothing
// about where the gripper goes; with the arm's published link geometry the kinematic annotator
// turns the joint path into an end-effector path and describes it in Cartesian words
// ("the gripper moves forward and down"). Two descriptions of the geometry are read:
//   * "dh_modified": Craig's modified Denavit-Hartenberg rows, one per joint, each
//     {a, alpha, d, offset}: T_i = RotX(alpha) TransX(a) RotZ(theta_i + offset) TransZ(d), and a
//     "tool" translation [x, y, z] in the last joint's frame (flange, fingertip centre);
//   * "poe": the product of exponentials (Lynch & Park): one space-frame screw axis
//     [wx, wy, wz, vx, vy, vz] per joint and the end-effector's "home" position [x, y, z] when
//     every joint is at zero.
// theta_i = sign_i * value_i * (pi/180 if "units" is "degrees" else 1); lengths are in
// "length_unit" ("m" or "mm") and positions come out in metres.
//
// Preset JSON (every key but "model", "indices" and the geometry is optional):
//   "kinematics": {"model": "dh_modified", "indices": [0, 1, 2, 3, 4, 5, 6], "units": "radians",
//                  "length_unit": "m", "signs": [1, ...], "rows": [{"a": 0, "alpha": 0,
//                  "d": 0.333, "offset": 0}, ...], "tool": [0, 0, 0.107],
//                  "min_displacement": 0.01, "names_contain": "joint"}
// "names_contain": when the dataset names its state values, every chain index's name must
// contain this text (case-insensitively), or the chain is not used (a dataset of the same
// robot recorded in Cartesian space must not be pushed through the joint chain).
//
// Thread-safety: values and pure functions.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"

namespace demian::dataset {

struct KinematicChain {
  enum class Model { kModifiedDh, kProductOfExponentials };
  struct DhRow {
    double a = 0, alpha = 0, d = 0, offset = 0;
  };
  Model model = Model::kModifiedDh;
  std::vector<int> indices;    // observation.state index of each joint, base first
  std::vector<double> signs;   // per joint, +1 or -1
  bool degrees = false;        // joint values are degrees (else radians)
  double length_scale = 1.0;   // lengths * length_scale = metres
  std::vector<DhRow> rows;                   // dh_modified
  std::array<double, 3> tool{0, 0, 0};       // dh_modified: in the last frame
  std::vector<std::array<double, 6>> screws; // poe: (w, v) per joint, space frame
  std::array<double, 3> home{0, 0, 0};       // poe: end-effector position at zero
  double min_displacement = 0.01;  // metres: the described path's motion floor
  std::string names_contain;       // see above; "" = no check
};

// Parses a preset's "kinematics" object. kCorrupt names `file` and the key.
Result<KinematicChain> ParseKinematicChain(const nlohmann::json& j, const std::string& file);

// The end-effector position (metres, base frame) for one frame's state row `state` (at least
// max(indices)+1 values).
std::array<double, 3> ForwardPosition(const KinematicChain& chain, const double* state);

// "" when the chain can read a dataset with this state width and these names; otherwise why
// not (for a log line).
std::string ChainMismatch(const KinematicChain& chain, int state_dim, const std::vector<std::string>& state_names);

}  // namespace demian::dataset
