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

namespace demian::dataset {

struct VectorRef {
  std::string source = "state";  // "state" (observation.state) or "action"
  std::vector<int> indices;      // into that vector
};

struct GripperSpec {
  std::string source = "state";
  int index = -1;
  double open_value = 1.0;    // raw value when fully open
  double closed_value = 0.0;  // raw value when fully closed
  double close_below = 0.35;  // hysteresis on the normalised opening: "closed" below this,
  double open_above = 0.65;   // "open" above this, unchanged in between
};

struct JointSpec {
  std::string name;    // e.g. "shoulder_pan"
  int index = -1;      // into observation.state
  std::string positive_word;  // e.g. "pans left", "flexes"
  std::string negative_word;  // e.g. "pans right", "extends"
};

struct Embodiment {
  std::string name;
  std::string file;  // the preset it came from ("" for built-in)
  std::optional<VectorRef> eef_pos;   // 3 indices
  std::optional<VectorRef> eef_quat;  // 4 indices (x, y, z, w)
  std::optional<GripperSpec> gripper;
  std::vector<JointSpec> joints;      // used when eef_pos is absent
  // Axis words for +x/-x, +y/-y, +z/-z in the preset's base frame.
  std::string pos_x = "forward", neg_x = "backward";
  std::string pos_y = "left", neg_y = "right";
  std::string pos_z = "up", neg_z = "down";
  double smoothing_seconds = 0.2;     // motion window
  double motion_fraction = 0.25;      // an axis moves in a window if |d| > fraction * segment range
  double min_displacement = 0.01;     // ... and more than this many units (m, or joint units)
  double min_segment_seconds = 0.5;   // the gripper strategy never makes clips shorter than this

  // Normalised gripper opening of a frame in [0, 1], or nullopt without a gripper.
  std::optional<double> GripperOpening(const FrameData& f, int64_t frame) const;
};

// Loads one preset file.
Result<Embodiment> LoadEmbodiment(const std::string& path);

// The preset for a dataset: `override_name_or_path` ("" = auto) is a preset name from the
// presets directory or a path to a JSON file.
Result<Embodiment> ResolveEmbodiment(const Info& info, const std::string& override_name_or_path = "");

// Directory holding the shipped presets (DEMIAN_PRESETS env var, else <source>/presets).
std::string PresetsDir();

}  // namespace demian::dataset
