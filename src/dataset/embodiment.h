// embodiment.h — which recorded numbers are the end-effector, the gripper and the joints.
//
// Presets are JSON files (presets/embodiments/*.json), not code, so a user can add a robot
// without rebuilding. A preset names where the end-effector position (and optionally its
// orientation quaternion) and the gripper live in `observation.state` or `action`, how to
// normalise the gripper to an opening in [0, 1] (1 = fully open), the base-frame axis words
// (RoboCasa PandaOmron: +x forward, +y left, +z up), and the thresholds the segmenter and the
// kinematic annotator use. Resolve() picks the preset matching a dataset (robot_type, feature
// names) or the generic one (any state name containing "gripper"); --embodiment overrides.
//
// Thread-safety: value types; Load/Resolve read files and may run concurrently.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "common/status.h"
#include "dataset/dataset.h"
#include "dataset/kinematics.h"

namespace demian::dataset {

struct VectorRef {
  std::string source = "state";  // "state" (observation.state) or "action"
  std::vector<int> indices;      // into that vector
};

struct GripperSpec {
  std::string source = "state";
  int index = -1;
  // Instead of an index: the first name in the source's names (Info::state_names or
  // action_names) containing this text, case-insensitively; ResolveEmbodiment sets `index`.
  std::string name_contains;
  double open_value = 1.0;    // raw value when fully open
  double closed_value = 0.0;  // raw value when fully closed
  double close_below = 0.35;  // hysteresis on the normalised opening: "closed" below this,
  double open_above = 0.65;   // "open" above this, unchanged in between
  // Normalise by the episode's own range instead of open_value/closed_value: the opening is
  // (v - min) / (max - min) over the episode, flipped when open_value < closed_value (so the
  // sign of open_value - closed_value still says which way is open). For robots whose gripper
  // units are unknown (the generic preset). JSON: "normalise": "episode_range".
  bool normalise_episode_range = false;
};

struct JointSpec {
  std::string name;    // e.g. "shoulder_pan"
  int index = -1;      // into observation.state
  std::string positive_word;  // e.g. "pans left", "flexes"
  std::string negative_word;  // e.g. "pans right", "extends"
};

// A human hand (EgoVerse): where its position is. A preset with hands describes them instead of
// an end-effector and gripper ("the right hand reaches forward, then lifts").
struct HandSpec {
  std::string side;  // "left" or "right": the caption says "the left hand"
  VectorRef pos;     // 3 indices: x, y, z
};

// The egocentric camera's pose. With it, hand directions are taken in the camera frame at the
// segment's first frame (EgoVerse's head frame: +x right, +y down, +z forward), so "forward" is
// where the wearer looks; without it, in the recorded frame with the preset's axis words.
struct HeadSpec {
  VectorRef pos;   // 3 indices: x, y, z
  VectorRef quat;  // 4 indices, in the order x, y, z, w (EgoVerse stores w first: list it last)
};

struct Embodiment {
  std::string name;
  std::string file;  // the preset it came from ("" for built-in)
  std::optional<VectorRef> eef_pos;   // 3 indices
  std::optional<VectorRef> eef_quat;  // 4 indices (x, y, z, w)
  std::optional<GripperSpec> gripper;
  std::vector<JointSpec> joints;      // used when eef_pos is absent
  std::vector<HandSpec> hands;        // human hands; when set, eef_pos, gripper and joints are not used
  std::optional<HeadSpec> head;       // the camera pose the hand directions are relative to
  // The arm's link geometry (kinematics.h): joint-space recordings are then described by the
  // end-effector path it gives. Dropped (with a log line) when it does not fit the dataset.
  std::optional<KinematicChain> kinematics;
  // Axis words for +x/-x, +y/-y, +z/-z in the preset's base frame.
  std::string pos_x = "forward", neg_x = "backward";
  std::string pos_y = "left", neg_y = "right";
  std::string pos_z = "up", neg_z = "down";
  double smoothing_seconds = 0.2;     // motion window
  double motion_fraction = 0.25;      // an axis moves in a window if |d| > fraction * segment range
  double min_displacement = 0.01;     // ... and more than this many units (m, or joint units)
  double min_segment_seconds = 0.5;   // the gripper strategy never makes clips shorter than this

  // Normalised gripper opening of a frame in [0, 1], or nullopt without a gripper (no spec,
  // index outside the recorded vector, a NaN value, or an episode-range gripper that never
  // moves). With normalise_episode_range each call scans the episode: use GripperOpenings.
  std::optional<double> GripperOpening(const FrameData& f, int64_t frame) const;
  // The openings of every frame of an episode, or an empty vector when GripperOpening would be
  // nullopt for any frame. One pass, so the segmenter and annotator use this.
  std::vector<double> GripperOpenings(const FrameData& f) const;
};

// Loads one preset file (schema: presets/embodiments/README.md). kNotFound: no such file;
// kCorrupt: not JSON, or a key with the wrong type or value (the message names file and key).
// A gripper given by "name_contains" instead of "index" keeps index -1 until resolved.
Result<Embodiment> LoadEmbodiment(const std::string& path);

// The preset for a dataset: `override_name_or_path` ("" = auto) is a preset name from the
// presets directory or a path to a JSON file. Auto picks, in file-name order, the first preset
// whose match.robot_type lists info.robot_type, else the first whose state-name rules match,
// else generic.json (else a built-in generic). Name-based fields ("name_contains") are resolved
// against info's state/action names. kInvalidArgument: the override names no preset, or the
// preset's indices do not fit the dataset's vectors; errors of LoadEmbodiment otherwise.
Result<Embodiment> ResolveEmbodiment(const Info& info, const std::string& override_name_or_path = "");

// Directory holding the preset JSON files: DEMIAN_PRESETS if set, else
// DataDir()/presets/embodiments.
std::string PresetsDir();

}  // namespace demian::dataset
