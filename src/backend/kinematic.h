// kinematic.h — the embedded annotator: captions from proprioception and metadata, no model.
//
// The `kinematic` backend answers the four DeMiAn aspects from the recorded numbers alone, in
// the register of a VLM caption and never more than request.max_sentences sentences
// (SPEC.md §11, docs/kinematic.md):
//
//   physical_motion    end-effector displacement (base-frame axis words from the embodiment
//                      preset: forward/backward/left/right/up/down, "rotates") and gripper
//                      events (closes/opens, with hysteresis). Joint-only robots are described
//                      joint by joint with the preset's words ("the shoulder pans left while the
//                      elbow flexes"). Presets with `hands` (EgoVerse) describe each hand in the
//                      camera's directions ("the right hand reaches forward, then lifts"; never a
//                      gripper; kinematic_hands.cc). A recording with none of these is `unavailable`.
//   arm_pose           the state at the start, middle and end of the segment: gripper
//                      open/closed, height within the segment, reach relative to the start.
//   reasoning          the segment's place in the episode (approach / main manipulation /
//                      retreat, chosen from primitive index, count and gripper events) and its
//                      neighbours' labels. Structure only.
//   scene_composition  objects, fixtures and scene from EpisodeMeta; `unavailable` without it.
//                      With a recorded layout (EpisodeMeta::raw "objects" / "fixture_list", as
//                      `demian sample` writes) every thing is named with its colour and place
//                      ("near the robot on the left"); the other aspects then call the handled
//                      object by colour ("the red cube"). Never invented.
//
// The pure functions below are what the backend runs; they are public so tests (and the
// grounding check) can call them directly.
//
// Errors: Describe* return kInvalidArgument when the frame range or the embodiment's indices do
// not fit the FrameData (the message names the preset and the index); the backend turns those
// into per-aspect `failed` results. "Cannot say" is not an error: it is a summary with
// available = false and a reason, which the backend reports as `unavailable`.
//
// Thread-safety: the free functions are pure and safe to call concurrently. The backend keeps
// no state between requests; Submit answers synchronously (calls `done` before returning).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "backend/backend.h"
#include "dataset/dataset.h"
#include "dataset/embodiment.h"
#include "segment/segment.h"

namespace demian::backend {

// Bump when the wording or the analysis changes, so stores keep old and new texts apart.
inline constexpr const char* kKinematicModel = "kinematic-v2";

// Knobs that are properties of the annotator rather than of a robot (robot thresholds live in
// the embodiment preset: smoothing_seconds, motion_fraction, min_displacement, gripper
// close_below/open_above).
struct KinematicOptions {
  // "rotates" is said when the orientation turns by more than this over a stroke.
  double rotation_degrees = 20.0;
  // Within one movement, an axis whose travel is below this fraction of the largest axis' travel
  // is not named (a 1 cm sag during a 25 cm reach is not "down"). Kept small: a 3 cm sidestep
  // during a 30 cm reach is real motion and the sample generator's script names it.
  double minor_axis_fraction = 0.05;
  // A measured gripper that closes below this opening closed on nothing (no "closes on it").
  double empty_grip_below = 0.05;
  // Frame rate used when the timestamps do not give one (missing, constant or non-finite).
  double fallback_fps = 30.0;
  // Scene layouts (EpisodeMeta::raw "objects" / "fixture_list", robot base frame): a thing whose x is below this
  // (metres) is "near the robot", else "far from the robot". The default lies between the sample
  // world's two rows of cubes and pads (x 0.35-0.38 and 0.48-0.51, sample/scene.cc).
  double near_far_x = 0.43;
  // ... and within this distance of y = 0 it is "in the middle", else on the left (+y) or right.
  double centre_band_y = 0.04;
};

// Where the motion facts come from.
enum class MotionSource {
  kNone,         // nothing to say: no end-effector, joints or gripper (available == false)
  kEndEffector,  // Cartesian words from eef_pos (+ eef_quat)
  kJoints,       // per-joint words from the preset's joints
  kGripperOnly,  // only gripper events
  kHands,        // human hands (Embodiment::hands): per-hand movements, no gripper
};

enum class GripperEvent { kNone, kCloses, kOpens };
const char* GripperEventName(GripperEvent e);  // "" | "closes" | "opens"

// One step of a segment's motion: either a movement (words non-empty, gripper_event kNone) or
// a gripper event (words empty). Frames are episode-relative; [from, to).
struct MotionPhase {
  int64_t from = 0;
  int64_t to = 0;
  // Cartesian: axis words from the preset, in axis order x, y, z, then "rotates".
  // Joints: "<joint> <word>" phrases, e.g. "shoulder pans left", in preset order.
  std::vector<std::string> words;
  GripperEvent gripper_event = GripperEvent::kNone;
  // kCloses only: the fingers stopped on something (the measured opening stayed at or above
  // KinematicOptions::empty_grip_below until the next event; always true for a gripper read
  // from `action`, whose command cannot tell).
  bool grasped = false;
};

struct MotionSummary {
  bool available = false;
  std::string unavailable_reason;  // set when !available
  MotionSource source = MotionSource::kNone;
  std::vector<MotionPhase> phases;  // in time order
  bool gripper_read = false;        // the gripper opening was read (events are then meaningful)
  bool holding_at_start = false;    // closed on something at the start and released later
  std::string text;                 // the physical_motion caption ("" when !available)
};

struct ArmPoseSummary {
  bool available = false;
  std::string unavailable_reason;
  std::string text;
};

// How the caption refers to things; derived from the request by the backend.
struct DescribeOptions {
  std::string object = "the object";  // noun phrase with article, e.g. "the cube"
  std::string surface;                // "the table", "the counter" or "" when unknown
  int max_sentences = 2;              // >= 1
  KinematicOptions kinematic;
};

// Motion of frames [from, to) of one episode. fps is the recording rate (frames per second);
// values <= 0 fall back to options.kinematic.fallback_fps.
Result<MotionSummary> DescribeMotion(const dataset::FrameData& frames, int64_t from, int64_t to,
                                     const dataset::Embodiment& embodiment, double fps,
                                     const DescribeOptions& options = {});

// Arm pose at the start, middle and end of frames [from, to).
Result<ArmPoseSummary> DescribeArmPose(const dataset::FrameData& frames, int64_t from, int64_t to,
                                       const dataset::Embodiment& embodiment, double fps,
                                       const DescribeOptions& options = {});

// The reasoning caption from the segment's place in its episode. `episode_labels` are the labels
// of every segment of the episode in order (used when the segment's own prev/next are empty);
// `events` are the segment's grasps (kCloses on something) and releases (kOpens of something
// held) when known (nullptr: decide by position only); `object` names what is grasped.
std::string DescribeReasoning(const segment::Segment& segment, const std::vector<std::string>& episode_labels,
                              const std::vector<GripperEvent>* events = nullptr, int max_sentences = 2,
                              const std::string& object = "the object");

// The scene caption from episode metadata, or nullopt when there is nothing to say (no
// metadata, or metadata without objects, fixtures or a descriptive scene; identifiers like
// "layout 0, style 0" are not descriptive). With a layout (raw "objects" / "fixture_list":
// [{"name", "category", "color", "pos": [x, y, z]}], robot base frame):
// "The table holds a red cube near the robot on the left and a blue cube far from the robot on
// the left. There are also a green pad near the robot on the right, ..." (near/far and
// left/right from `options`); without one, the names alone ("a cube lies on it").
std::optional<std::string> DescribeScene(const dataset::EpisodeMeta* metadata, int max_sentences = 2,
                                         const KinematicOptions& options = {});

// The metadata object that best matches the task text ("the cube" for "pick up the red cube"
// when the objects include "cube"; "the red cube" when a layout gives the colours), or "the
// object" when none matches or there is no metadata.
std::string PickObject(const dataset::EpisodeMeta* metadata, const std::string& task);

// The support surface named by the metadata fixtures ("the counter", "the table"), or "".
std::string PickSurface(const dataset::EpisodeMeta* metadata);

// Frames per second estimated from the timestamps of [from, to) (median step); 0 when they do
// not give a rate.
double EstimateFps(const dataset::FrameData& frames, int64_t from, int64_t to);

// The backend: name() "kinematic", model() kKinematicModel, needs_frames() false.
Result<std::unique_ptr<Backend>> MakeKinematicBackend(const KinematicOptions& options = {});

}  // namespace demian::backend
