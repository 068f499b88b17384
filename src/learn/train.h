// train.h — `demian train`: trains the DeMiAn VLA in miniature on a LeRobot dataset (plain C++
// interface; LibTorch stays inside src/learn/*.cc).
//
// Data: learn/demos.h (every frame in memory, images shrunk to model.image_size). Each step draws
// `batch` frames uniformly with a generator seeded by (seed, step); the target is the action
// chunk of `horizon` frames starting there (the last frame's action repeats past the episode's
// end). State and actions are normalised by the dataset's per-dimension mean and std (stored).
// Objective (seed, Training Details): L = L_FM + lambda_lm * L_cap (learn/nn.h); lambda_lm = 0
// trains on L_FM only (L_cap is still reported). AdamW (beta 0.9/0.95, weight decay), linear
// warmup then cosine decay to 10% of `lr`, gradient norm clipped at 1.
//
// Checkpoints, in `out` (a directory):
//   config.json        what the policy needs: model config, vocabulary, tasks, cameras and their
//                      observation keys, normalisation, training options (written once)
//   step-NNNNNNNN/     model.pt (parameters), optimizer.pt (AdamW state), state.json (step, loss)
//   latest             the name of the newest complete step directory (replaced atomically)
//   train_log.jsonl    one line per progress report
// A step directory is written under a temporary name and renamed, then `latest` is replaced, so
// a kill at any moment leaves the previous checkpoint intact; the two newest are kept. Rerunning
// the same command resumes from `latest` (same losses as an uninterrupted run on one thread:
// the batch and the noise of step s depend only on (seed, s)).
//
// Warm start (`init`): the run starts from another checkpoint's newest weights and keeps its
// model config and normalisation, and its vocabulary extended by the dataset's new words (their
// embedding rows start random; the base's keep their ids and weights), so one base trained once
// — on task prompts only, say — can be fine-tuned per annotation condition (the seed's VLA starts
// from a pretrained backbone). The base must have this dataset's cameras, state and action sizes. The
// optimizer and the learning-rate schedule start fresh; config.json's train.init names the base's
// step directory. A run that has its own checkpoint resumes from it instead.
//
// Threads: torch's intra-op pool is set to `threads` (0 = the machine's cores); one thread is
// bit-for-bit deterministic.
//
// Errors: those of LoadDemos; InvalidArgument for options out of range, an `out` that holds
// a checkpoint trained with a different dataset or model configuration, or an `init` base whose
// cameras, state or action sizes differ from the dataset's (NotFound/Corrupt: an unreadable base); Io when a checkpoint
// cannot be written; Internal for a LibTorch failure (its message included).
// Thread-safety: one Train per `out` at a time; torch's thread count is process-wide.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "common/status.h"
#include "learn/config.h"

namespace demian::learn {

// The model `demian train` builds unless told otherwise: the one the one-task benchmark
// (bench/run-recipe) was measured with — the merged 4x4 image grid, the previous request's state
// beside the current one, width 64 and 2 layers (trained for TrainOptions::steps; docs/learn.md).
ModelConfig RecipeModel();

// How many leading action dimensions are end-effector/joint targets that can be predicted
// relative to the same state dimensions: the leading run of dimensions whose action and state
// names are equal or end in the same axis (".x", "_y", ...), stopping at a gripper ("grip" in
// either name). 0 when the names are missing.
int RelativeActionDims(const std::vector<std::string>& state_names, const std::vector<std::string>& action_names);

struct TrainProgress {
  int64_t step = 0;        // steps done
  int64_t steps = 0;       // total
  double loss = 0, flow = 0, caption = 0;  // means since the previous report
  double lr = 0;
  double steps_per_s = 0, samples_per_s = 0;
  double elapsed_s = 0;
};

struct TrainOptions {
  std::string dataset;
  std::string out;
  int64_t steps = 6000;
  int batch = 32;
  double lr = 1e-3;
  double weight_decay = 1e-2;
  int64_t warmup = 100;
  double lambda_lm = 0.1;
  uint64_t seed = 0;
  int threads = 0;               // 0 = hardware concurrency
  int64_t checkpoint_every = 250;
  int64_t log_every = 25;
  int max_episodes = 0;          // 0 = all
  bool fixed_batch = false;      // every step trains on step 0's batch (tests: the loss must fall)
  int64_t stop_at = 0;           // > 0: stop (checkpointed) once this many steps are done, as a kill
                                 // would, keeping the schedule of `steps`; rerun to continue
  int shift = 0;                 // random-shift augmentation: images move by up to this many pixels
                                 // per axis (0 = none, the recipe's: at 64 px a shift of 4 hides
                                 // which row a pad is in; learn/nn.h BatchBuilder)
  int relative_actions = -1;     // leading action dims predicted relative to the state; -1 = auto
                                 // (RelativeActionDims)
  ModelConfig model = RecipeModel();  // cameras/state/action/vocab sizes are taken from the data
  std::string init;              // warm start: a checkpoint directory whose newest weights, model
                                 // config, normalisation and vocabulary (extended) this run starts
                                 // from (`model` is then ignored; the optimizer and schedule are new)
  std::function<void(const TrainProgress&)> on_progress;  // called every log_every steps
};

struct TrainSummary {
  int64_t steps = 0;             // steps done (the checkpoint's step)
  int64_t resumed_from = 0;      // 0 = fresh
  int64_t frames = 0, episodes = 0, prompts = 0, vocab = 0;
  int64_t parameters = 0;
  double first_loss = 0, last_loss = 0;  // first and last progress reports of this run
  double samples_per_s = 0;
  double seconds = 0;
  std::string checkpoint;        // the step directory written last
};

Result<TrainSummary> Train(const TrainOptions& options);

}  // namespace demian::learn
