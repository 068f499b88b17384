// policy.h — a trained DeMiAn VLA loaded for inference (plain C++ interface; LibTorch stays in
// policy.cc). `demian policy` serves it over the openpi protocol (learn/policy_server.h).
//
// Load reads DIR/config.json (learn/checkpoint.h) and the weights of DIR/latest. Infer takes one
// observation — one image per checkpoint camera (any size; shrunk with DownscaleImage, as the
// training frames were), the raw proprioceptive state, the prompt (task, optionally followed by an
// annotation) — and returns an action chunk [horizon, action_dim] in the dataset's units, by
// integrating the flow from Gaussian noise with config().euler_steps Euler steps; the first
// relative_dims dimensions, predicted relative to the observation's state, are returned absolute
// (the state added back). The noise comes
// from a generator seeded with PolicyOptions::seed for every call, so the same observation
// always gives the same actions (and two loads of one checkpoint agree).
//
// Attention (the seed's Figure 3): on request, the action expert's attention probabilities over
// the prefix tokens, averaged over the action tokens and the Euler steps and normalised over the
// prefix tokens (each layer's and head's row sums to 1; the action tokens' attention to each other
// is left out), per layer and head, and their mean over layers and heads; one entry per
// non-padding prefix token, labelled.
//
// Thread-safety: Infer may be called from several threads; calls are serialised internally.
// Errors: Load — those of ReadCheckpointMeta/LatestStepDir, Corrupt when the weights do not fit
// the config; Infer — InvalidArgument naming the camera or the state size that is wrong,
// Internal for a LibTorch failure.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "learn/checkpoint.h"

namespace demian::learn {

struct PolicyOptions {
  int threads = 0;     // LibTorch intra-op threads; 0 = the machine's cores
  uint64_t seed = 0;   // the flow's initial noise
};

struct Observation {
  std::vector<Image> images;  // checkpoint camera order (meta().observation_keys)
  std::vector<float> state;
  // For a model with history (config history = 1): the state of the previous request of this
  // episode, which the model was trained to see as the state history_stride frames earlier;
  // empty at an episode's first request (the current state stands in, as in training).
  std::vector<float> previous_state;
  // For a model with action history (config action_history = 1): the previous reply's actions
  // (horizon x action_dim, absolute, as returned); empty at an episode's first request.
  std::vector<float> previous_actions;
  std::string prompt;
};

struct AttentionMap {
  std::vector<std::string> tokens;  // label per prefix token: "front#3", "state", "<bos>", words
  std::vector<std::string> kinds;   // "image", "state", "task", "annotation"
  int layers = 0, heads = 0;
  std::vector<float> per_head;      // [layers, heads, tokens]
  std::vector<float> mean;          // [tokens]
};

struct PolicyOutput {
  int horizon = 0, action_dim = 0;
  std::vector<float> actions;       // horizon x action_dim
  bool has_attention = false;
  AttentionMap attention;
  double infer_ms = 0;
};

class Policy {
 public:
  static Result<std::unique_ptr<Policy>> Load(const std::string& dir, const PolicyOptions& options = {});
  ~Policy();
  Policy(const Policy&) = delete;
  Policy& operator=(const Policy&) = delete;

  const CheckpointMeta& meta() const;
  int64_t step() const;             // the training step of the loaded weights
  const std::string& step_dir() const;

  Result<PolicyOutput> Infer(const Observation& observation, bool attention = false);

  struct Impl;

 private:
  explicit Policy(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace demian::learn
