// grounding.h — does a VLM caption agree with the robot's own proprioception?
//
// For `physical_motion` and `arm_pose` captions, the claims a caption makes about the gripper
// (grasp / close vs release / open) and about the direction of end-effector motion (up, down,
// forward, backward, left, right) are compared with what the recorded state shows over the
// segment: gripper events with hysteresis and net displacement per axis. The verdict is
//   consistent    at least one checkable claim, and none contradicted
//   contradicted  a claim the numbers rule out (e.g. "closes on the cube" while the gripper
//                 never closed; "lifts" while the end-effector only went down)
//   unknown       nothing checkable (no claims, no gripper/eef data, other aspects)
// Pure functions; thread-safe.
#pragma once

#include <string>

#include "dataset/dataset.h"
#include "dataset/embodiment.h"

namespace demian::annotate {

enum class Grounding { kConsistent, kContradicted, kUnknown };
const char* GroundingName(Grounding g);

// What the numbers show over frames [from, to).
struct Proprioception {
  bool has_gripper = false;
  bool closed_at_start = false, closed_at_end = false;
  bool closes = false, opens = false;  // events inside the segment
  bool has_eef = false;
  double net[3] = {0, 0, 0};  // end displacement minus start, base frame
  double max_pos[3] = {0, 0, 0}, max_neg[3] = {0, 0, 0};  // largest excursion either way from start
};

Proprioception Summarise(const dataset::FrameData& f, int64_t from, int64_t to, const dataset::Embodiment& e);

Grounding CheckGrounding(const std::string& aspect, const std::string& text, const Proprioception& p,
                         const dataset::Embodiment& e);

}  // namespace demian::annotate
