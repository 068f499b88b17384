// kinematic_analysis.h — the kinematic backend's reading of proprioception: a segment's frames
// become channels (end-effector axes and rotation, or joints), the gripper's opening and events,
// and motion phases in time order. The motion captions (kinematic_motion.cc) and the arm-pose
// captions (kinematic_pose.cc) are both written from one Analysis.
//
// The analysis, per channel (an end-effector axis, the orientation angle, or a joint):
//   1. Smooth with a centred moving average of smoothing_seconds (the preset's window), so
//      sensor jitter does not look like motion.
//   2. Find strokes with a zig-zag filter: a stroke is a monotone run between two turning
//      points whose travel exceeds the channel's threshold max(motion_fraction * range,
//      min_displacement). A turn is only confirmed once the signal has come back by that
//      threshold, so jitter around a plateau never splits or starts a stroke.
//   3. Trim each stroke to its active part (from 10% to 90% of its travel): the plateau before
//      and after is not motion.
// Strokes of different channels that overlap in time form one movement ("forward and down");
// a gripper event between them, or a second stroke on the same channel, starts a new one.
// Gripper events come from the normalised opening with hysteresis (close_below / open_above).
//
// Not part of the public API (kinematic.h is). Thread-safety: a pure function over values.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "backend/kinematic.h"

namespace demian::backend::kinematic {

// At most this many joints are named in one movement (and in an arm pose's net change).
inline constexpr size_t kJointsPerPhase = 3;

struct Channel {
  std::string pos_word, neg_word;           // what a movement says: "forward", "shoulder pans left"
  std::string display, pos_verb, neg_verb;  // joints only: "shoulder", "pans left", "pans right"
  std::vector<double> signal;               // smoothed, one value per local frame
  double range = 0;
  double threshold = 0;
  bool rotation = false;
};

// Everything the captions are made from. Frames are local (0 = the segment's first frame)
// except in `phases`, which are episode-relative.
struct Analysis {
  MotionSource source = MotionSource::kNone;
  std::string reason;  // why nothing can be said (source == kNone)
  int64_t from = 0;
  int64_t n = 0;
  int window = 1;
  std::vector<Channel> channels;  // eef x, y, z (+ rotation) or joints
  bool has_gripper = false;
  std::vector<double> opening;  // smoothed normalised opening
  std::vector<int> grip;        // -1 closed, 0 in between since the start, +1 open
  struct Event {
    int64_t frame = 0;  // local frame of the change
    GripperEvent event = GripperEvent::kNone;
    bool grasped = false;  // kCloses: the fingers stopped on something
  };
  std::vector<Event> events;
  bool holding_at_start = false;  // closed on something at the start, released later
  std::vector<MotionPhase> phases;
};

// The analysis of frames [from, to) of `frames` for `embodiment` (not a hands preset: those are
// kinematic_hands.cc's). `fps` <= 0 or non-finite falls back to options.fallback_fps (then 30).
// Errors: InvalidArgument for a range outside the episode or a preset whose indices do not fit
// the episode's vectors (naming the preset). A preset with nothing to read is not an error:
// source kNone and `reason`.
Result<Analysis> Analyse(const dataset::FrameData& frames, int64_t from, int64_t to,
                         const dataset::Embodiment& embodiment, double fps, const KinematicOptions& options);

}  // namespace demian::backend::kinematic
