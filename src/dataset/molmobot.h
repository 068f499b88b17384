// molmobot.h — the MolmoBot / MolmoSpaces trajectory reader behind Dataset::Open (format
// "molmobot"). Layout from the authors' docs/data_format.md and their writer
// (molmo_spaces/utils/save_utils.py), checked field by field; docs/molmobot.md has the details.
//
// On disk (one directory per house):
//   house_<h>/trajectories_batch_<k>_of_<n>.h5
//   house_<h>/episode_<traj:08d>_<camera>_batch_<k>_of_<n>.mp4   one per trajectory and camera
// Inside an .h5, per trajectory group traj_<i> (T = its number of recorded steps):
//   actions/{commanded_action, joint_pos, joint_pos_rel, ee_pose, ee_twist}
//                          (T, K) uint8: one JSON dict per row, NUL-padded ("list[dict]")
//   obs/agent/qpos         (T, K) uint8 JSON dicts {"arm": [7], "gripper": [2], ...}
//   obs/extra/tcp_pose     (T, 7) float: end-effector pose in the robot base frame,
//                          x, y, z, qw, qx, qy, qz (scalar-first quaternion)
//   obs/extra/policy_phase (T,) int: the planner's phase id per step (undocumented upstream)
//   obs/extra/task_info    (T, K) uint8 JSON dicts (may hold the bare token Infinity)
//   obs/sensor_data/<cam>  (100,) uint8 (or a string): the camera's mp4 file name, beside the
//                          .h5. The datagen leaves this group empty; the authors'
//                          scripts/data/repair_video_paths.py fills it in afterwards.
//   obs/sensor_param/<cam>/{cam2world_gl, extrinsic_cv, intrinsic_cv}
//   obs_scene              scalar UTF-8 string: JSON (task_description, policy_dt_ms,
//                          policy_phases {name: id}, referral_expressions, object_name, ...)
//   rewards, success, terminated, truncated (T,), env_states/ (not read)
// and, after the authors' postprocessing, a root `valid_traj_mask` (N,) bool.
// Almost every dataset is LZF-compressed (the filter is registered on open, hdf5_lzf.h).
//
// What the Dataset view makes of it:
//   * Path: one .h5 file whose root holds traj_<i> groups, or a directory searched recursively
//     for traj*.h5 files (files in relative-path order). Episodes: one per trajectory, the
//     trajectories of a file in numeric order; trajectories that valid_traj_mask marks invalid
//     are skipped (logged). Episode::index is i for a single file and the running ordinal
//     (0, 1, ... over files then trajectories) for a directory.
//   * Alignment: state i pairs with action row i + 1; row 0 of every action field is a dummy and
//     the last recorded state has no action after it. An episode therefore has T - 1 frames:
//     frame f is state f (and video frame f) with action row f + 1.
//   * observation.state = tcp_pose (when the first trajectory has it; names tcp_pose.x, .y, .z,
//     .qw, .qx, .qy, .qz) followed by the qpos dict flattened in key order
//     (qpos.arm.0 ... qpos.gripper.1).
//   * action = commanded_action (else joint_pos) flattened in key order (commanded_action.arm.0
//     ... commanded_action.gripper.0); the keys are the union over the first trajectory's rows,
//     because the planner commands only the arm during moves and every actuator in gripper
//     actions. A group a row does not command keeps its previous value (before its first
//     command, the first value commanded; never commanded in an episode: NaN). Only the last row
//     of joint_pos, joint_pos_rel, ee_pose and ee_twist is the `{}` done sentinel; the last
//     commanded_action row is a real action. A `{}` last row is read as "every command still
//     holds" (frame T - 2 repeats frame T - 3's); `{}` anywhere else is an error.
//   * fps = 1000 / obs_scene.policy_dt_ms (rounded when within 0.01 of an integer) of the first
//     trajectory; 15 (the DROID rate the MolmoBot Franka setup uses) when absent, with a warning.
//   * Episode::task = obs_scene.task_description.
//   * Cameras: the names under obs/sensor_param and obs/sensor_data of the first trajectory
//     (depth streams "<cam>_depth" and non-name entries such as segmentation arrays are not
//     cameras). Video(): the file named by obs/sensor_data/<cam>, else by the naming convention
//     above, resolved beside the .h5 (symlinks followed). Codec and size are read from the
//     first episode's mp4 boxes (mp4_probe.h); the .h5 does not record them.
//   * Labels(): runs of obs/extra/policy_phase (or a top-level policy_phase), named by
//     obs_scene.policy_phases (else the planner's numbering, see molmobot_parse.h PhaseName);
//     empty without policy_phase.
//   * Metadata(): objects from obs_scene (referral expressions, object names); raw = obs_scene
//     as read, plus "task_info" = the last obs/extra/task_info row (Infinity/NaN read as null).
//   * id(): FNV-1a 64 of "molmobot\n<relative file names>\n<episodes>\n<frames>".
//
// Work done by Open: every file and trajectory group is opened, shapes of the arrays above are
// checked against T, obs_scene is parsed; the first trajectory's qpos row 0 and action rows fix
// the vector layouts. The other rows are parsed by ReadFrames (a bad row is reported with its
// index).
//
// Bounds on untrusted files: at most 1,000,000 files, 10,000,000 trajectories, 10,000,000 steps
// per trajectory, 16 MiB per JSON row or obs_scene, vectors of at most 4096 values.
//
// Thread-safety: as Dataset. Every call opens its own read-only handle on the file concerned.
// Errors name the file and the HDF5 path (and row) concerned: kCorrupt for a missing or
// wrongly shaped array, JSON that does not parse, an obs_scene that is not a JSON object;
// kNotFound for a missing file, episode, camera or mp4.
#pragma once

#include <memory>
#include <string>

#include "common/status.h"
#include "dataset/dataset.h"

namespace demian::dataset {

// Opens a MolmoBot .h5 file or a directory of them.
Result<std::unique_ptr<Dataset>> OpenMolmoBot(const std::string& path);

// True when `path` is an HDF5 file whose root has a traj_<i> group.
bool IsMolmoBotFile(const std::string& path);

// True when directory `path` holds, within three levels, a traj*.h5 file that IsMolmoBotFile.
bool IsMolmoBotDirectory(const std::string& path);

}  // namespace demian::dataset
