// hdf5.h — the robomimic / RoboCasa HDF5 reader behind Dataset::Open (format "hdf5").
//
// Layout (robomimic's dataset format, which RoboCasa's HDF5 demos use):
//   /data                       group; attributes `env_args` (JSON string: env_name,
//                               env_kwargs.robots, env_kwargs.control_freq, ...) and `total`
//   /data/demo_N                one episode; attributes `num_samples` (frames) and, RoboCasa,
//                               `ep_meta` (JSON string: lang, layout_id, style_id, object_cfgs,
//                               fixtures / fixture_refs)
//   /data/demo_N/actions        float [frames, action_dim]
//   /data/demo_N/states         float [frames, sim_state_dim] (MuJoCo state; not read)
//   /data/demo_N/obs/<key>      per-frame observations: robot0_eef_pos [frames, 3],
//                               robot0_eef_quat [frames, 4] (x, y, z, w), robot0_gripper_qpos
//                               [frames, 2], <camera>_image uint8 [frames, H, W, 3]
//
// What the Dataset view makes of it:
//   * Episodes are the demo_N groups sorted by N; Episode::index is N; frames come from
//     `num_samples` (else the length of `actions`); the task is ep_meta's `lang` (else
//     env_args' env_name).
//   * observation.state is the concatenation of robot0_eef_pos, robot0_eef_quat and
//     robot0_gripper_qpos, in that order, for those present in the first demo; state_names are
//     "robot0_eef_pos.x/.y/.z", "robot0_eef_quat.x/.y/.z/.w", "robot0_gripper_qpos.0/.1" (so
//     the robomimic_panda preset resolves). Every demo must have the same keys and widths.
//   * Cameras are the obs keys ending in "_image" with a [frames, H, W, 3] uint8 shape, codec
//     "raw"; Video() returns a VideoSource whose `decode` reads one frame's hyperslab (images
//     are returned as stored; robosuite's OpenGL convention may store them upside down).
//   * fps = env_args.env_kwargs.control_freq when present, else 20 (RoboCasa's default).
//   * Metadata() parses ep_meta (objects, fixtures, scene = layout/style); Labels() is empty
//     (robomimic files carry no phase labels).
//   * id(): FNV-1a 64 of "hdf5\n<file name>\n<episodes>\n<frames>\n<robot_type>".
//   * LZF-compressed datasets read: the filter is registered on open (hdf5_lzf.h).
//
// Bounds on untrusted files: at most 1,000,000 demos, 10,000,000 frames per demo, vectors of
// at most 4096 values, images of at most 4096 x 4096 pixels.
//
// Thread-safety: as Dataset. The reader keeps one read-only file handle for its lifetime (shared
// with the decoders it hands out, which keep it open); Debian's libhdf5 is built thread-safe
// and serialises calls internally.
#pragma once

#include <memory>
#include <string>

#include "common/status.h"
#include "dataset/dataset.h"

namespace demian::dataset {

// Opens a robomimic/RoboCasa HDF5 file. kCorrupt: not an HDF5 file, no /data group, no demos,
// or a dataset with the wrong rank, width or length (the message names the file and the HDF5
// path); kNotFound: the file does not exist.
Result<std::unique_ptr<Dataset>> OpenHdf5(const std::string& path);

}  // namespace demian::dataset
