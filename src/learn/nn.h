// nn.h — the LibTorch modules of the DeMiAn VLA in miniature, and its two losses.
//
// INTERNAL to src/learn/: this header includes <torch/torch.h>, which costs tens of seconds per
// translation unit. Other modules include the plain interfaces (learn/train.h, learn/policy.h,
// learn/config.h) instead. The shape of the model is described in learn/config.h.
//
// ImageEncoder is meant to be shared: the policy encodes every camera with one instance; the
// learned instructor (issue 15) builds the same module (ImageEncoderOptions) for its image input,
// so a checkpoint's "encoder." parameters can be loaded into either.
//
// Thread-safety: modules are not thread-safe; one thread runs a module at a time (the policy
// server serialises requests on a mutex). Ownership: torch's (modules hold shared_ptrs).
#pragma once

#include <vector>

#include <torch/torch.h>

#include "learn/checkpoint.h"
#include "learn/config.h"
#include "learn/demos.h"
#include "learn/runtime.h"

namespace demian::learn {

struct ImageEncoderOptions {
  int image_size = 64;
  int grid = 4;       // output tokens per image = grid^2 (keypoints = 0)
  int width = 128;    // token width
  int keypoints = 0;  // > 0: spatial-softmax keypoints instead of the pooled grid
  bool merge = false; // grid: pool to 2*grid, then merge each 2x2 block of cells into one token
};

// uint8 images [N, S, S, 3] -> tokens [N, T, width].
// Grid (keypoints = 0; T = grid^2): three stride-2 convolutions (ReLU), adaptive average pooling
// to grid x grid, a learned per-position embedding.
// Merged grid (merge; T = grid^2): the same convolutions pooled to 2grid x 2grid (at 64 px and grid
// 4 the S/8 map itself, no averaging), each 2x2 block of cells concatenated and projected to one
// token (Swin's patch merging): the tokens of a 4x4 grid, the detail of the 8x8 one — which cell
// of the block a thing is in survives in the token's channels. The transformer's cost
// grows with its token count; this keeps the count.
// Keypoints (T = keypoints; robomimic's spatial softmax): a stride-2 5x5 and a stride-1 3x3
// convolution (ReLU) at S/2, a 1x1 convolution to one map per keypoint, a softmax over each map's
// positions (learned temperature), the expected (x, y) in [-1, 1]; each token is an MLP of those
// coordinates plus a learned per-keypoint embedding. Coordinates survive where pooling averages
// them away: at 64x64 a cube is a few pixels wide.
class ImageEncoderImpl : public torch::nn::Module {
 public:
  explicit ImageEncoderImpl(const ImageEncoderOptions& o);
  torch::Tensor forward(const torch::Tensor& images_u8);

 private:
  ImageEncoderOptions o_;
  torch::nn::Conv2d c1_{nullptr}, c2_{nullptr}, c3_{nullptr};
  torch::nn::AdaptiveAvgPool2d pool_{nullptr};
  torch::nn::Linear k1_{nullptr}, k2_{nullptr}, merge_{nullptr};
  torch::Tensor position_, log_temperature_;
};
TORCH_MODULE(ImageEncoder);

// One pre-norm transformer layer's weights (attention projections + MLP). Used by both the
// prefix stack and the action expert (each with its own instance).
class LayerImpl : public torch::nn::Module {
 public:
  LayerImpl(int width, int heads);
  torch::nn::LayerNorm ln1{nullptr}, ln2{nullptr};
  torch::nn::Linear qkv{nullptr}, out{nullptr}, fc1{nullptr}, fc2{nullptr};
  int heads = 1;
};
TORCH_MODULE(Layer);

// One pre-norm layer over x [B, T, W]: x + attention(ln1 x), then + MLP(ln2 x). `mask` is additive
// and broadcasts to [B, heads, T, T] (0 = may attend, -1e9 = may not). The learned instructor's
// decoder (learned_instructor/instructor.cc) stacks these.
torch::Tensor LayerForward(LayerImpl& layer, const torch::Tensor& x, const torch::Tensor& mask);

// One batch of model inputs (token ids already padded with Vocab::kPad).
struct Batch {
  torch::Tensor images;    // uint8 [B, cameras, S, S, 3]
  torch::Tensor state;     // float [B, config.state_input()], normalised: now, then (history)
                           // history_stride frames earlier, then (action_history) the previous
                           // chunk (horizon x action_dim, normalised as targets) and its flag
  torch::Tensor task;      // int64 [B, 1 + task_tokens]: <bos> + task words
  torch::Tensor caption;   // int64 [B, caption_tokens]: annotation words
  torch::Tensor actions;   // float [B, horizon, action_dim], normalised (training only)
};

// The prefix's outputs the action expert and the LM head read.
struct Prefix {
  torch::Tensor valid;                 // bool [B, P]: not padding
  std::vector<torch::Tensor> keys;     // per layer [B, heads, P, head_dim]
  std::vector<torch::Tensor> values;
  torch::Tensor hidden;                // [B, P, width], after the final LayerNorm
  int caption_offset = 0;              // first annotation position in P
  int caption_length = 0;              // annotation positions kept (trailing padding dropped)
};

class VlaImpl : public torch::nn::Module {
 public:
  explicit VlaImpl(const ModelConfig& config);
  const ModelConfig& config() const { return config_; }

  // The batch's trailing padding columns (of the task and of the annotation, over all rows) are
  // left out of P: the outputs are those of the padded prefix, at less cost.
  Prefix EncodePrefix(const Batch& batch);
  // Velocity [B, H, A] of the flow at noisy chunk x_t [B, H, A] and time t [B] (1 = noise).
  // When `attention` is given, the expert's attention probabilities per layer are appended
  // ([B, heads, H, P + H]).
  torch::Tensor Velocity(const Prefix& prefix, const torch::Tensor& x_t, const torch::Tensor& t,
                         std::vector<torch::Tensor>* attention = nullptr);
  // Integrates the flow from noise (fixed Euler steps, config().euler_steps) to an action chunk;
  // with head kRegression, one pass of the expert over zeros at time 0 (`noise` gives the shape).
  torch::Tensor Sample(const Prefix& prefix, const torch::Tensor& noise,
                       std::vector<torch::Tensor>* attention = nullptr);

  torch::Tensor embedding_weight() const { return token_embedding_->weight; }  // the tied LM head W

  ImageEncoder encoder{nullptr};

 private:
  ModelConfig config_;
  torch::nn::Embedding token_embedding_{nullptr};
  torch::Tensor camera_embedding_, text_position_, segment_embedding_;
  torch::nn::Linear state_in_{nullptr};
  torch::nn::ModuleList prefix_layers_{nullptr}, expert_layers_{nullptr};
  torch::nn::LayerNorm prefix_norm_{nullptr}, expert_norm_{nullptr};
  torch::nn::Linear action_in_{nullptr}, time_mix1_{nullptr}, time_mix2_{nullptr}, action_out_{nullptr};
  torch::Tensor action_position_;
};
TORCH_MODULE(Vla);

// The seed's L_cap: -(1 / sum_i m_i) sum_{i=1}^{N-1} m_i log softmax(W h_i)[c_{i+1}], with
// hidden [B, N, E] the annotation positions' outputs, W [V, E] the tied head, caption [B, N]
// the annotation token ids and m_i = 1 where both c_i and c_{i+1} are annotation tokens (not
// padding). Summed over the batch, normalised by the batch's total mask count; 0 (with a
// gradient of 0) when no annotation has two tokens.
torch::Tensor CaptionLmLoss(const torch::Tensor& hidden, const torch::Tensor& W, const torch::Tensor& caption);

struct Losses {
  torch::Tensor total, flow, caption;
};
// L = L_FM + lambda_lm * L_cap for one batch; noise and time drawn from torch's global generator
// (pi0: t = 0.999 * Beta(1.5, 1) + 0.001, x_t = t * noise + (1 - t) * actions, target
// noise - actions, mean squared error). With head kRegression, `flow` holds the L1 error of the
// predicted chunk instead (no noise drawn).
Losses ComputeLosses(Vla& model, const Batch& batch, double lambda_lm);

// Training batches from the in-memory demonstrations: `batch` frames drawn uniformly with a
// generator seeded by (seed, step) alone, so a resumed run sees the same batches. With
// `shift` > 0 every image of the batch is translated by a random whole-pixel offset in
// [-shift, shift] per axis (edge pixels repeated; DrQ's random shift), drawn from the same
// generator: deterministic under (seed, step).
// Targets: the chunk of `horizon` actions from the frame on (the last frame's action repeats
// past the episode's end), the first relative_dims dimensions minus the frame's state.
class BatchBuilder {
 public:
  // Both must outlive the builder.
  BatchBuilder(const Demos& demos, const CheckpointMeta& meta, int shift = 0);
  Batch Sample(uint64_t seed, int64_t step, int batch) const;
  // `offsets`, when given, holds a (dx, dy) pair per frame and camera.
  Batch Frames(const std::vector<int64_t>& frames, const std::vector<int>* offsets = nullptr) const;

 private:
  const Demos& demos_;
  const CheckpointMeta& meta_;
  int shift_ = 0;
  std::vector<PromptTokens> tokens_;  // by prompt id
};

// The unnormalised training target of frame `f`, row j of its chunk: action f + j (clamped to the
// episode's last frame; j may be negative down to the episode's first frame), its first
// `relative_dims` values minus frame f's state. `out` has action_dim values.
void TargetRow(const Demos& demos, int relative_dims, int64_t f, int64_t j, float* out);

// The history frame of `f`: f - stride, clamped to the episode's first frame.
int64_t HistoryFrame(const Demos& demos, int64_t f, int stride);

// The previous request's chunk as the model sees it at frame f: the demonstration's actions
// f - stride .. f - stride + horizon - 1 (clamped to the episode), relative to frame f's state
// and normalised like the targets, then a flag of 1; all zeros (flag 0) when f - stride is
// before the episode's first frame (a client's first request has no previous chunk).
// `out` has horizon * action_dim + 1 values.
void PreviousChunk(const Demos& demos, const CheckpointMeta& meta, int64_t f, float* out);

// A batch of one observation as a client sends it: images already shrunk to the model's size
// (one per camera, in checkpoint order), the raw state (normalised here) and, for a model with
// history, the previous request's raw state (empty: the current one, as at an episode's first
// frame), for a model with action history the previous reply's chunk in absolute units
// (horizon x action_dim; empty: none), the prompt split by the checkpoint's tasks. `tokens`, when
// given, receives the prompt's tokens.
Batch ObservationBatch(const CheckpointMeta& meta, const std::vector<Image>& images, const std::vector<float>& state,
                       const std::vector<float>& previous_state, const std::vector<float>& previous_actions,
                       const std::string& prompt, PromptTokens* tokens = nullptr);

// LibTorch's intra-op threads = ResolveThreads(threads), OpenBLAS's pool one thread, and
// KeepFreedMemory (learn/runtime.h). Process-wide.
void ConfigureThreads(int threads);

}  // namespace demian::learn
