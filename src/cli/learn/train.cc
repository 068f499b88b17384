// `demian train`: the DeMiAn VLA in miniature on a LeRobot dataset (demian mix's output). See
// learn/train.h.
#include <CLI/CLI.hpp>

#include <cstdio>

#include <nlohmann/json.hpp>

#include "cli/command.h"
#include "learn/runtime.h"
#include "learn/train.h"

namespace demian::cli {
namespace {

int RunTrain(int argc, char** argv) {
  CLI::App app{"Train the DeMiAn VLA in miniature (image + prompt + state prefix, flow-matching action expert,\n"
               "annotation LM auxiliary loss) on a LeRobot dataset; rerun the same command to resume"};
  learn::TrainOptions o;
  auto& m = o.model;
  app.add_option("--dataset", o.dataset, "LeRobot dataset (demian mix or demian sample output)")->required();
  app.add_option("--out", o.out, "checkpoint directory (created; resumed when it holds one)")->required();
  app.add_option("--steps", o.steps, "optimizer steps")->capture_default_str();
  app.add_option("--batch", o.batch, "frames per step")->capture_default_str();
  app.add_option("--lr", o.lr, "peak learning rate (AdamW; linear warmup, cosine decay to 10%)")->capture_default_str();
  app.add_option("--warmup", o.warmup, "warmup steps")->capture_default_str();
  app.add_option("--weight-decay", o.weight_decay, "AdamW weight decay")->capture_default_str();
  app.add_option("--lambda-lm", o.lambda_lm, "weight of the annotation LM auxiliary loss (0 disables)")->capture_default_str();
  app.add_option("--seed", o.seed, "seed of initialisation, batches and noise")->capture_default_str();
  app.add_option("--threads", o.threads, "LibTorch threads (0 = all cores; 1 is bit-for-bit deterministic)")
      ->capture_default_str();
  app.add_option("--checkpoint-every", o.checkpoint_every, "steps between checkpoints")->capture_default_str();
  app.add_option("--log-every", o.log_every, "steps between progress lines")->capture_default_str();
  app.add_option("--max-episodes", o.max_episodes, "train on the first N episodes (0 = all)")->capture_default_str();
  app.add_option("--stop-at", o.stop_at, "stop (with a checkpoint) once this many steps are done; rerun to continue")
      ->capture_default_str();
  app.add_option("--init", o.init, "start from this checkpoint's weights, model, vocabulary and normalisation "
                 "(warm start; model flags are then ignored)");
  app.add_flag("--fixed-batch", o.fixed_batch, "train every step on the first batch (overfitting check)");
  app.add_option("--image-size", m.image_size, "camera images are shrunk to this many pixels a side")->capture_default_str();
  app.add_option("--image-grid", m.image_grid, "image tokens per camera = grid^2")->capture_default_str();
  app.add_option("--width", m.width, "transformer width")->capture_default_str();
  app.add_option("--layers", m.layers, "layers of the prefix transformer and of the action expert")->capture_default_str();
  app.add_option("--heads", m.heads, "attention heads")->capture_default_str();
  app.add_option("--horizon", m.horizon, "action chunk length")->capture_default_str();
  app.add_option("--task-tokens", m.task_tokens, "task words kept")->capture_default_str();
  app.add_option("--caption-tokens", m.caption_tokens, "annotation words kept")->capture_default_str();
  app.add_option("--euler-steps", m.euler_steps, "flow integration steps at inference")->capture_default_str();
  app.add_option("--head", m.head, "action head: 0 = flow matching (pi0), 1 = regression of the chunk (L1)")
      ->check(CLI::Range(0, 1))
      ->capture_default_str();
  app.add_option("--encoder", m.encoder, "image encoder: 1 = spatial-softmax keypoints, 0 = pooled grid, 2 = merged grid (2x2 cells of a "
                 "2*grid map per token)")
      ->capture_default_str();
  app.add_option("--keypoints", m.keypoints, "keypoints per camera (--encoder 1)")->capture_default_str();
  app.add_option("--history", m.history, "1: the state token also reads the state --history-stride frames earlier")
      ->capture_default_str();
  app.add_option("--history-stride", m.history_stride, "frames between the two states (= the client's replan interval)")
      ->capture_default_str();
  app.add_option("--action-history", m.action_history, "1: the state token also reads the previous request's chunk")
      ->capture_default_str();
  app.add_option("--relative-actions", o.relative_actions,
                 "leading action dims predicted relative to the state (-1 = from the feature names)")
      ->capture_default_str();
  app.add_option("--shift", o.shift, "random-shift augmentation, pixels per axis (0 = none)")->capture_default_str();
  DEMIAN_PARSE(app, argc, argv);
  learn::RelaunchWithPassiveOpenMp(argc, argv, "demian");  // see learn/runtime.h
  o.on_progress = [](const learn::TrainProgress& p) {
    std::fprintf(stderr, "step %lld/%lld  loss %.4f  fm %.4f  lm %.4f  lr %.2e  %.2f steps/s  %.0f samples/s\n",
                 static_cast<long long>(p.step), static_cast<long long>(p.steps), p.loss, p.flow, p.caption, p.lr,
                 p.steps_per_s, p.samples_per_s);
  };
  auto s = learn::Train(o);
  if (!s.ok()) return Fail("train", s.status());
  nlohmann::json j = {{"out", o.out},          {"checkpoint", s->checkpoint}, {"steps", s->steps},
                      {"resumed_from", s->resumed_from}, {"frames", s->frames}, {"episodes", s->episodes},
                      {"prompts", s->prompts}, {"vocab", s->vocab},   {"parameters", s->parameters},
                      {"first_loss", s->first_loss}, {"last_loss", s->last_loss},
                      {"samples_per_s", s->samples_per_s}, {"seconds", s->seconds}};
  std::puts(j.dump().c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("train", "train the miniature DeMiAn VLA (LibTorch) on a LeRobot dataset", RunTrain);

}  // namespace demian::cli
