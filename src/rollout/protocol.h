// protocol.h — the observation a policy receives and the reply it sends in `demian eval`, the
// sample-world closed-loop benchmark. THE contract between the harness (src/rollout/), the
// reference policies (tools/reference_policy) and any learned policy trained on `demian sample`
// data (e.g. the LibTorch policy of src/learn/): change it only together with them.
//
// Transport: openpi's websocket protocol (serve/openpi_codec.h): one binary msgpack frame per
// request and per reply; numpy arrays as `__ndarray__` maps with bin keys. The server sends a
// metadata map first. One websocket connection per episode (the harness reconnects between
// episodes), so a policy may keep per-episode state keyed by its connection.
//
// Request (msgpack map), every control-chunk boundary:
//   "observation/image"        uint8 [H, W, 3]  front camera (MJCF camera "front"), rows top first
//   "observation/wrist_image"  uint8 [H, W, 3]  wrist camera ("wrist"); H = W = 128 by default
//   "observation/state"        float32 [4]      = the dataset's `observation.state`:
//                                 [0..2] end-effector position x, y, z (metres, robot base frame:
//                                        +x forward, +y left, +z up, table top z = 0)
//                                 [3]    gripper opening in [0, 1] (1 open, 0 fingers touching)
//   "prompt"                   str              the instruction (task text, possibly with an
//                                               annotation appended by `demian serve`)
//   "observation/privileged"   float32 [20]     ONLY when the harness runs with --privileged
//                                               (the scripted expert needs it; learned policies
//                                               must not rely on it). Layout: kPriv* below;
//                                               NaN coordinates for an object absent from the layout.
//   "demian/subgoal_done"      bool             ONLY for composite tasks: true on the first request
//                                               after a phase's success predicate started to
//                                               hold (one true per completed phase), else false
//                                               (use as `demian serve --trigger-key
//                                               demian/subgoal_done`)
//
// Reply (msgpack map):
//   "actions"  float32 or float64 [horizon, action_dim], horizon >= 1 (8+ expected), action_dim >= 4:
//                 [0..2] commanded end-effector target x, y, z for the next control step (absolute,
//                        base frame, metres) = the dataset's `action` target.x/y/z
//                 [3]    gripper command: >= 0.5 open, < 0.5 close = the dataset's gripper.command
//              Columns past 4 are ignored (openpi pads actions to 32). The harness executes the
//              first min(horizon, replan_steps = 8) rows, one per control step, then asks again.
//   "demian/prompt" str (optional): the prompt the policy acted on; the harness logs it (behind
//              `demian serve` it shows what the proxy spliced in). Other keys are ignored by the
//              harness ("done" from the scripted expert can drive `demian serve --done-key done`).
//
// Control: one control step = one frame of `demian sample` (1 / fps, 20 fps by default: 25
// physics steps of 2 ms with the target held). An episode ends at success or at its step limit
// (400 control steps by default).
//
// Thread-safety: constants and pure functions.
// Errors: see each function; untrusted bytes never crash (the codec bounds sizes and nesting).
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/image.h"
#include "common/status.h"

namespace demian::rollout {

inline constexpr std::string_view kImageKey = "observation/image";
inline constexpr std::string_view kWristImageKey = "observation/wrist_image";
inline constexpr std::string_view kStateKey = "observation/state";
inline constexpr std::string_view kPromptKey = "prompt";
inline constexpr std::string_view kPrivilegedKey = "observation/privileged";
inline constexpr std::string_view kSubgoalDoneKey = "demian/subgoal_done";
inline constexpr std::string_view kActionsKey = "actions";
inline constexpr std::string_view kDoneKey = "done";  // optional reply key (scripted expert)
inline constexpr std::string_view kEchoKey = "demian/prompt";  // optional reply key: the prompt acted on
// Request key (bool): ask the policy for the action expert's attention over the prefix tokens;
// `demian policy` answers with a reply key of the same name (DecodeAttention), other openpi
// servers ignore it.
inline constexpr std::string_view kAttentionKey = "demian/attention";

inline constexpr int kStateDim = 4;   // eef.x eef.y eef.z gripper.opening
inline constexpr int kActionDim = 4;  // target.x target.y target.z gripper.command
inline constexpr int kReplanSteps = 8;
inline constexpr int kDefaultStepLimit = 400;
inline constexpr int kDefaultCameraSize = 128;

// observation/privileged, float32[kPrivilegedDim]:
inline constexpr int kPrivRedCube = 0;      // [0..2]  red cube centre
inline constexpr int kPrivBlueCube = 3;     // [3..5]  blue cube centre
inline constexpr int kPrivGreenPad = 6;     // [6..8]  green pad centre (z = 0)
inline constexpr int kPrivYellowPad = 9;    // [9..11] yellow pad centre (z = 0)
inline constexpr int kPrivHandle = 12;      // [12..14] drawer handle bar centre, current
inline constexpr int kPrivDrawerOpen = 15;  // [15] drawer opening in metres (0 closed .. 0.2)
inline constexpr int kPrivButton = 16;      // [16..18] button base origin on the table
inline constexpr int kPrivButtonDepth = 19; // [19] how far the cap is pushed down now (m)
inline constexpr int kPrivilegedDim = 20;

// One action row as the harness executes it.
struct Action {
  std::array<double, 3> target{};
  double gripper = 1.0;
};

// The request the harness sends. `privileged` empty = key absent; `subgoal_done` nullopt = absent.
struct Observation {
  const Image* front = nullptr;
  const Image* wrist = nullptr;
  std::array<float, kStateDim> state{};
  std::string prompt;
  std::vector<float> privileged;
  std::optional<bool> subgoal_done;
  bool attention = false;  // sends "demian/attention": true
};
std::string EncodeObservation(const Observation& observation);

// What a policy server reads from a request (the reference policies; images are not decoded).
struct ObservationView {
  std::string prompt;
  std::vector<float> state;       // empty when absent
  std::vector<float> privileged;  // empty when absent
};
// Errors: Corrupt for a malformed frame, InvalidArgument for a missing prompt or wrong types.
Result<ObservationView> ParseObservation(std::string_view frame);

// The reply's "actions" rows (first kActionDim columns). Errors: Corrupt/InvalidArgument naming
// what is wrong (no "actions", not a 2-D numeric array, fewer than 4 columns, no rows, NaN).
Result<std::vector<Action>> DecodeActions(std::string_view reply);
// A reply map {"actions": float32 [rows, 4]}, plus "done" when `done` is set and "demian/prompt"
// (the prompt the policy acted on, which the harness logs) when `echo` is set.
std::string EncodeActions(const std::vector<Action>& actions, std::optional<bool> done = std::nullopt,
                          const std::optional<std::string>& echo = std::nullopt);
// A reply's "demian/attention" (learn/policy_server.h): the action expert's attention over the
// prefix tokens, averaged over action tokens and flow steps, per layer and head ([layers, heads,
// tokens] row-major) and their mean; one label and kind ("image", "state", "task", "annotation")
// per non-padding prefix token.
struct AttentionReply {
  std::vector<std::string> tokens, kinds;
  int layers = 0, heads = 0;
  std::vector<float> mean;      // [tokens]
  std::vector<float> per_head;  // [layers, heads, tokens]
};
// nullopt when the reply has no "demian/attention"; InvalidArgument when it is malformed (wrong
// types, or sizes that do not agree with tokens x layers x heads).
Result<std::optional<AttentionReply>> DecodeAttention(std::string_view reply);

// The prompt a reply echoes ("demian/prompt", else the fake policy server's "demian_fake/prompt").
std::optional<std::string> EchoedPrompt(std::string_view reply);

}  // namespace demian::rollout
