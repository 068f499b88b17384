// `demian train-instructor`, `demian instructor-server` and `demian evaluate-instructor`: the learned
// instructor (learned_instructor/instructor.h, learned_instructor/instructor_server.h).
#include "learned_instructor/instructor.h"

#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "cli/command.h"
#include "learn/runtime.h"
#include "learned_instructor/instructor_server.h"
#include "serve/setup.h"

namespace demian::cli {
namespace {

int RunTrainInstructor(int argc, char** argv) {
  CLI::App app{
      "Train the learned instructor (frames + task -> annotation or abstain) on demian sft's data;\n"
      "rerun the same command to resume"};
  learned_instructor::InstructorTrainOptions o;
  auto& m = o.model;
  app.add_option("--sft", o.sft, "demian sft --out directory (messages.jsonl, or dpo_trl.jsonl for --recipe dpo)")
      ->required();
  app.add_option("--out", o.out, "checkpoint directory (created; resumed when it holds one)")->required();
  app.add_option("--recipe", o.recipe, "sampled | top1 (the SFT targets as drawn) | dpo (needs --reference)")
      ->capture_default_str();
  app.add_option("--reference", o.reference, "dpo: the SFT checkpoint to start from and regularise towards");
  app.add_option("--dpo-beta", o.dpo_beta, "dpo: beta of the DPO loss")->capture_default_str();
  app.add_option("--steps", o.steps, "optimizer steps")->capture_default_str();
  app.add_option("--batch", o.batch, "examples per step")->capture_default_str();
  app.add_option("--lr", o.lr, "peak learning rate (AdamW; warmup, cosine decay to 10%)")->capture_default_str();
  app.add_option("--warmup", o.warmup, "warmup steps")->capture_default_str();
  app.add_option("--weight-decay", o.weight_decay, "AdamW weight decay")->capture_default_str();
  app.add_option("--seed", o.seed, "seed of initialisation and batches")->capture_default_str();
  app.add_option("--threads", o.threads, "LibTorch threads (0 = all cores; 1 is bit-for-bit deterministic)")
      ->capture_default_str();
  app.add_option("--checkpoint-every", o.checkpoint_every, "steps between checkpoints")->capture_default_str();
  app.add_option("--log-every", o.log_every, "steps between progress lines")->capture_default_str();
  app.add_option("--stop-at", o.stop_at, "stop (with a checkpoint) once this many steps are done")
      ->capture_default_str();
  app.add_option("--holdout-every", o.holdout_every, "hold out every N-th episode for evaluate-instructor (0 = none)")
      ->capture_default_str();
  app.add_option("--image-size", m.image_size, "frames are shrunk to this many pixels a side")->capture_default_str();
  app.add_option("--image-grid", m.image_grid, "tokens per frame = grid^2")->capture_default_str();
  app.add_option("--width", m.width, "transformer width")->capture_default_str();
  app.add_option("--layers", m.layers, "transformer layers")->capture_default_str();
  app.add_option("--heads", m.heads, "attention heads")->capture_default_str();
  app.add_option("--task-tokens", m.task_tokens, "task words kept")->capture_default_str();
  app.add_option("--caption-tokens", m.caption_tokens, "caption pieces kept")->capture_default_str();
  DEMIAN_PARSE(app, argc, argv);
  learn::RelaunchWithPassiveOpenMp(argc, argv, "demian");  // see learn/runtime.h
  o.on_progress = [](const learned_instructor::InstructorProgress& p) {
    std::fprintf(stderr, "step %lld/%lld  loss %.4f  lr %.2e  %.2f steps/s\n", static_cast<long long>(p.step),
                 static_cast<long long>(p.steps), p.loss, p.lr, p.steps_per_s);
  };
  auto s = learned_instructor::TrainInstructor(o);
  if (!s.ok()) return Fail("train-instructor", s.status());
  nlohmann::json j = {{"out", o.out},
                      {"checkpoint", s->checkpoint},
                      {"steps", s->steps},
                      {"resumed_from", s->resumed_from},
                      {"examples", s->examples},
                      {"held_out_episodes", s->held_out},
                      {"vocab", s->vocab},
                      {"parameters", s->parameters},
                      {"first_loss", s->first_loss},
                      {"last_loss", s->last_loss},
                      {"seconds", s->seconds}};
  std::puts(j.dump().c_str());
  return 0;
}

int RunInstructorServer(int argc, char** argv) {
  CLI::App app{
      "Serve a learned-instructor checkpoint over OpenAI chat-completions (POST /v1/chat/completions,\n"
      "GET /healthz, GET /v1/models); prints one JSON line with the port when listening"};
  std::string checkpoint, listen = "127.0.0.1:8002";
  learned_instructor::InstructorOptions io;
  learned_instructor::InstructorServerOptions so;
  app.add_option("--checkpoint", checkpoint, "checkpoint directory (demian train-instructor --out)")->required();
  app.add_option("--listen", listen, "address to listen on, HOST:PORT (port 0 = any free port)")->capture_default_str();
  app.add_option("--threads", io.threads, "LibTorch threads (0 = all cores)")->capture_default_str();
  app.add_option("--temperature", io.temperature, "default decoding temperature (0 = greedy)")->capture_default_str();
  app.add_option("--seed", io.seed, "seed of sampled decoding")->capture_default_str();
  app.add_option("--model", so.model, "model id listed and echoed")->capture_default_str();
  DEMIAN_PARSE(app, argc, argv);
  learn::RelaunchWithPassiveOpenMp(argc, argv, "demian");
  auto addr = serve::ParseListenAddress(listen);
  if (!addr.ok()) return Fail("instructor-server", addr.status());
  so.host = addr->first;
  so.port = addr->second;
  auto ins = learned_instructor::LearnedInstructor::Load(checkpoint, io);
  if (!ins.ok()) return Fail("instructor-server", ins.status());
  BlockTerminationSignals();
  auto server = learned_instructor::InstructorServer::Start(**ins, so);
  if (!server.ok()) return Fail("instructor-server", server.status());
  nlohmann::json ready = {{"event", "listening"},     {"host", so.host},        {"port", (*server)->port()},
                          {"checkpoint", checkpoint}, {"step", (*ins)->step()}, {"model", so.model}};
  std::printf("%s\n", ready.dump().c_str());
  std::fflush(stdout);
  spdlog::info("learned instructor {} (step {}) listening on {}:{}", checkpoint, (*ins)->step(), so.host,
               (*server)->port());
  const int sig = WaitForTerminationSignal();
  spdlog::info("signal {}: shutting down after {} requests", sig, (*server)->requests());
  (*server)->Stop();
  return 0;
}

int RunEvaluateInstructor(int argc, char** argv) {
  CLI::App app{
      "Offline figures of a learned instructor on the held-out episodes of a softmax/top1 SFT directory\n"
      "(aspect agreement with the per-task argmax, abstain precision/recall, exact match, ROUGE-L, latency;\n"
      "the same on paraphrased task texts); JSON on stdout"};
  learned_instructor::InstructorEvalOptions o;
  app.add_option("--checkpoint", o.checkpoint, "checkpoint directory (demian train-instructor --out)")->required();
  app.add_option("--sft", o.sft, "SFT directory with examples.jsonl (default: the one the checkpoint was trained on)");
  app.add_flag("--all", o.all_examples, "evaluate every example, not only the held-out episodes");
  app.add_option("--threads", o.threads, "LibTorch threads")->capture_default_str();
  DEMIAN_PARSE(app, argc, argv);
  learn::RelaunchWithPassiveOpenMp(argc, argv, "demian");
  auto r = learned_instructor::EvaluateInstructor(o);
  if (!r.ok()) return Fail("evaluate-instructor", r.status());
  std::puts(r->dump(2).c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("train-instructor", "train the learned instructor (LibTorch) on demian sft's data", RunTrainInstructor);
DEMIAN_COMMAND("instructor-server", "serve a learned-instructor checkpoint over OpenAI chat-completions",
               RunInstructorServer);
DEMIAN_COMMAND("evaluate-instructor", "offline figures of a learned instructor on held-out SFT episodes",
               RunEvaluateInstructor);

}  // namespace demian::cli
