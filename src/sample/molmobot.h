// molmobot.h — writes a small synthetic MolmoBot trajectories file (`demian sample --format
// molmobot`), laid out exactly as the authors' writer (molmo_spaces/utils/save_utils.py) and
// docs/data_format.md describe, so the MolmoBot reader (dataset/molmobot.h) and the commands
// can be exercised without the real corpus, which has no public sample.
//
// Written under `out`:
//   house_0/trajectories_batch_1_of_1.h5
//   house_0/episode_0000000<i>_<camera>_batch_1_of_1.mp4     per trajectory and camera
// Each traj_<i> is a scripted Franka pick-and-place through the planner's phases (gripper-open,
// pregrasp, grasp, gripper-close, lift, preplace, place, gripper-open, retreat, go_home) with:
//   obs/agent/qpos, obs/agent/qvel, actions/{commanded_action, joint_pos, joint_pos_rel, ee_pose,
//   ee_twist}, obs/extra/task_info: (T, K) uint8 NUL-padded sorted-key JSON rows (dummy first
//   action: commanded_action row 0 is {}; the four other action fields end with the {} done
//   sentinel; commanded_action's last row is a real action and, as the planner's, commands only
//   the arm during moves ({"arm"}) and every actuator in gripper phases ({"arm", "gripper"});
//   task_info holds Infinity until the object is grasped);
//   obs/extra/tcp_pose (T, 7) float32 x y z qw qx qy qz; obs/extra/policy_phase (T,) int64;
//   obs/sensor_data/<camera> (100,) uint8 file names (as the repair script writes them);
//   obs/sensor_param/<camera>/{cam2world_gl, extrinsic_cv, intrinsic_cv};
//   obs_scene: scalar variable-length UTF-8 string (task_type, task_description, policy_dt_ms,
//   policy_phases {name: id}, referral_expressions, object_name, place_receptacle_name, text);
//   rewards (T,) float32; success, terminated, truncated, fail (T,) bool (h5py's enum);
//   env_states/{actors, articulations/panda}.
// Every dataset except obs_scene (scalar) is LZF-compressed with the filter of
// dataset/hdf5_lzf.h. Frames are drawn, not rendered: a flat background per camera with a
// square that follows the end-effector's x/y (and a bar showing the gripper opening).
//
// Ground truth the tests use: the gripper command (commanded_action.gripper, 0 open, 255 closed)
// is 255 from the gripper-close phase through place; tcp_pose moves down (-z) in grasp and up
// (+z) in lift; phases are contiguous.
//
// Thread-safety: one call per output directory. Errors: kInvalidArgument (bad options, `out`
// already holds the sample and `force` is not set), kIo (cannot write), kInternal (libhdf5 or
// the encoder refused).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"

namespace demian::sample {

struct MolmoBotSampleOptions {
  std::string out;
  int trajectories = 2;  // [1, 50]
  std::vector<std::string> cameras = {"exo_camera_1", "wrist_camera"};
  int width = 64;                           // even, [16, 512]
  int height = 48;                          // even, [16, 512]
  double policy_dt_ms = 66.66666666666667;  // 15 fps, as MolmoBot's DROID setup
  bool force = false;
};

struct MolmoBotSampleSummary {
  std::string root;  // absolute path of `out`
  std::string h5;    // absolute path of the trajectories file
  int64_t trajectories = 0;
  std::vector<int64_t> steps;  // T per trajectory
  std::vector<std::string> mp4s;
};

// The phase script of trajectory `traj`: phase id per step (the planner's numbering).
std::vector<int64_t> MolmoBotSamplePhases(int traj);

Result<MolmoBotSampleSummary> WriteMolmoBotSample(const MolmoBotSampleOptions& options);

}  // namespace demian::sample
