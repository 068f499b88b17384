// config.h — the shape of the DeMiAn VLA in miniature (plain C++; no LibTorch here, so any module
// may include it), saved as JSON with every checkpoint.
//
// The model (learn/nn.h builds it):
//   prefix  = per camera image_tokens() image tokens (learn/nn.h ImageEncoder, shared by all
//             cameras, plus a camera embedding): image_grid^2 average-pooled cells (encoder
//             kGrid), image_grid^2 tokens each merging a 2x2 block of a 2·image_grid map's cells
//             (kMergedGrid), or `keypoints` spatial-softmax keypoints (encoder kKeypoints, robomimic's
//             design: each token is a learned embedding of the keypoint's expected image
//             coordinates); one proprioceptive state token (with history = 1 it also reads
//             the state of history_stride frames earlier: the previous request's; with
//             action_history = 1 also the previous request's action chunk, relative to the
//             current state like the targets, and a flag that is 0 when there is none); 1 +
//             task_tokens task tokens (<bos> + the task's words) and caption_tokens annotation
//             tokens, under a bidirectional transformer (layers x heads, width `width`);
//   suffix  = `horizon` action tokens (the noisy chunk + a sinusoidal flow-matching time
//             embedding) through an action expert with its own weights whose layer-l attention
//             reads the prefix's layer-l keys and values (pi0's blockwise attention: the prefix
//             never sees the actions), then a linear map to the velocity. With head
//             kRegression the action tokens carry no noisy chunk (zeros, flow time 0) and the
//             map gives the chunk itself, trained with an L1 loss (ACT's; robomimic's BC): one
//             pass at inference instead of euler_steps, deterministic.
//   tied LM head over the annotation tokens' outputs for the auxiliary loss (seed, Training
//   Details).
// Actions: the first relative_dims action dimensions are predicted relative to the same state
// dimensions at the observation (target - current end effector, as openpi's delta actions); the
// rest (the gripper) stay absolute. Fields added after the first checkpoints (encoder,
// keypoints, history, history_stride, action_history, relative_dims, head) default, when a config.json lacks them, to
// what those checkpoints were: grid encoder, no history, absolute actions, flow head.
//
// Thread-safety: a value type.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "common/status.h"

namespace demian::learn {

struct ModelConfig {
  enum Encoder { kGrid = 0, kKeypoints = 1, kMergedGrid = 2 };
  enum Head { kFlow = 0, kRegression = 1 };
  int image_size = 64;     // pixels per side the cameras are shrunk to
  int image_grid = 4;      // image tokens per camera = grid^2
  int cameras = 2;
  int state_dim = 4;
  int action_dim = 4;
  int vocab_size = 0;
  int task_tokens = 16;    // words of the task kept (after <bos>)
  int caption_tokens = 48; // words of the annotation kept
  int width = 128;
  int layers = 3;
  int heads = 4;
  int expert_width = 128;  // = width (one attention space shared by prefix and expert)
  int horizon = 8;
  int euler_steps = 10;    // flow-matching integration steps at inference
  int encoder = kGrid;     // Encoder
  int keypoints = 16;      // per camera, encoder kKeypoints
  int history = 0;         // 1: the state token also reads the state history_stride frames earlier
  int history_stride = 8;  // = the client's replan interval (demian eval --replan-steps, default 8)
  int action_history = 0;  // 1: the state token also reads the previous request's action chunk
  int relative_dims = 0;   // leading action dims predicted relative to the same state dims
  int head = kFlow;        // Head: kFlow (pi0's flow matching) or kRegression (the chunk, L1)

  // Width of the state token's input: the state, its history, the previous chunk and its flag.
  int state_input() const { return state_dim * (1 + history) + action_history * (horizon * action_dim + 1); }
  int image_tokens() const { return encoder == kKeypoints ? keypoints : image_grid * image_grid; }
  int prefix_length() const { return cameras * image_tokens() + 1 + 1 + task_tokens + caption_tokens; }
  nlohmann::json ToJson() const;
  // Errors: Corrupt for a missing or out-of-range field.
  static Result<ModelConfig> FromJson(const nlohmann::json& j);
  // InvalidArgument naming the first field out of range.
  Status Validate() const;
};

}  // namespace demian::learn
