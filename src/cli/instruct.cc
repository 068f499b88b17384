// `demian instruct`: one instructor answer (embedded retrieval instructor or a served model), or
// the embedded instructor's leave-one-episode-out evaluation. See instruct/instructor.h.
#include <CLI/CLI.hpp>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <future>
#include <sstream>

#include <nlohmann/json.hpp>

#include "cli/command.h"
#include "common/paths.h"
#include "instruct/instructor.h"
#include "results/rewards.h"
#include "serve/instructor_factory.h"
#include "video/frames.h"

namespace demian::cli {
namespace {

Result<Image> ReadImage(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound("image not found: " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  std::string bytes = ss.str();
  if (bytes.size() > (64u << 20)) return Status::InvalidArgument(path + ": image larger than 64 MiB");
  Result<Image> img = bytes.size() >= 8 && bytes.compare(1, 3, "PNG") == 0 ? video::DecodePng(bytes.data(), bytes.size())
                                                                            : video::DecodeJpeg(bytes.data(), bytes.size());
  if (!img.ok()) return img.status().WithContext(path);
  return img;
}

int RunInstruct(int argc, char** argv) {
  CLI::App app{"One instructor answer for a task and up to three initial frames (nothing printed on abstain),\n"
               "or --evaluate: leave-one-episode-out agreement with the per-task oracle"};
  std::string store, rewards_path, dataset, task, backend = "embedded", endpoint, model, key_env = "OPENAI_API_KEY", units = "percent";
  std::string task_map, checkpoint, sft;
  std::vector<std::string> image_paths;
  bool explain = false, evaluate = false, sample = false, eval_all = false;
  uint64_t seed = 0;
  double timeout = 30;
  app.add_option("--store", store, "annotation store (embedded)");
  app.add_option("--rewards", rewards_path, "rewards.json or a RESULTS file (embedded)");
  app.add_option("--dataset", dataset, "dataset of the store's segments (default: the one recorded in the store)");
  app.add_option("--task-map", task_map, "JSON {results_task: dataset_task_text}");
  app.add_option("--task", task, "task description");
  app.add_option("--image", image_paths, "initial-observation frame (JPEG or PNG); up to three")->expected(1, 3);
  app.add_flag("--explain", explain, "also say why (stderr)");
  app.add_flag("--evaluate", evaluate, "leave-one-episode-out evaluation over the store (JSON on stdout)");
  app.add_flag("--sample", sample, "embedded: draw the aspect from the SFT softmax (seeded per task) instead of argmax");
  app.add_option("--seed", seed, "seed for --sample");
  app.add_option("--reward-units", units, "fraction | percent: scale of w in the softmax (--sample)")
      ->capture_default_str()->check(CLI::IsMember({"fraction", "percent"}));
  app.add_option("--backend", backend, "embedded | learned | openai")
      ->capture_default_str()
      ->check(CLI::IsMember({"embedded", "learned", "openai"}));
  app.add_option("--checkpoint", checkpoint, "learned: demian train-instructor checkpoint");
  app.add_flag("--all", eval_all, "learned --evaluate: every example, not only the held-out episodes");
  app.add_option("--sft", sft, "learned --evaluate: SFT directory (default: the checkpoint's, its held-out episodes)");
  app.add_option("--endpoint", endpoint, "openai: base URL, e.g. http://127.0.0.1:8002/v1");
  app.add_option("--model", model, "openai: model name");
  app.add_option("--api-key-env", key_env, "openai: environment variable holding the API key")->capture_default_str();
  app.add_option("--timeout", timeout, "openai: seconds")->capture_default_str();
  DEMIAN_PARSE(app, argc, argv);
  if (!evaluate && task.empty()) return Fail("instruct", Status::InvalidArgument("--task is required (or --evaluate)"));

  if (image_paths.size() > 3)
    return Fail("instruct", Status::InvalidArgument("at most three --image frames (got " + std::to_string(image_paths.size()) + ")"));
  std::vector<Image> images;
  for (const auto& p : image_paths) {
    auto img = ReadImage(p);
    if (!img.ok()) return Fail("instruct", img.status());
    images.push_back(std::move(*img));
  }

  if (backend == "learned" && evaluate) {
    // The evaluation runs inference in-process: demian-learn evaluate-instructor (LibTorch).
    std::vector<std::string> args = {"demian", "evaluate-instructor", "--checkpoint", checkpoint};
    if (checkpoint.empty()) return Fail("instruct", Status::InvalidArgument("--backend learned needs --checkpoint"));
    if (!sft.empty()) args.insert(args.end(), {"--sft", sft});
    if (eval_all) args.push_back("--all");
    std::vector<char*> argv_learn;
    for (auto& a : args) argv_learn.push_back(a.data());
    argv_learn.push_back(nullptr);
    const std::string bin = LearnBinary();
    setenv("OMP_WAIT_POLICY", "PASSIVE", 0);
    execv(bin.c_str(), argv_learn.data());
    return Fail("instruct", Status::Unavailable("cannot run " + bin + ": " + std::strerror(errno)));
  }
  if (backend == "openai" || backend == "learned") {
    if (evaluate) return Fail("instruct", Status::InvalidArgument("--evaluate works with the embedded and learned instructors"));
    serve::InstructionSourceOptions so;
    so.checkpoint = checkpoint;
    so.endpoint = endpoint;
    so.model = model;
    if (const char* k = std::getenv(key_env.c_str())) so.api_key = k;
    so.timeout = std::chrono::milliseconds(static_cast<int64_t>(timeout * 1000));
    auto source = serve::MakeInstructionSource(backend, so);
    if (!source.ok()) return Fail("instruct", source.status());
    std::promise<serve::InstructorAnswer> promise;
    auto future = promise.get_future();
    (*source)->Ask({task, images}, [&promise](serve::InstructorAnswer a) { promise.set_value(std::move(a)); });
    auto answer = future.get();
    if (!answer.ok()) return Fail("instruct", answer.status());
    if (*answer) std::puts(answer->value().c_str());
    if (explain) std::fprintf(stderr, "%s: %s\n", (*source)->Describe().c_str(), *answer ? "answered" : "abstained");
    return 0;
  }

  if (store.empty() || rewards_path.empty())
    return Fail("instruct", Status::InvalidArgument("the embedded instructor needs --store and --rewards"));
  results::LoadOptions lo;
  lo.units = units == "percent" ? results::Units::kPercent : results::Units::kFraction;
  auto table = results::LoadRewards(rewards_path, lo);
  if (!table.ok()) return Fail("instruct", table.status());
  instruct::InstructorOptions io;
  io.task_map = task_map;
  io.sample = sample;
  io.seed = seed;
  io.target.units = units == "percent" ? instruct::RewardUnits::kPercent : instruct::RewardUnits::kFraction;
  auto ins = instruct::EmbeddedInstructor::Build(store, dataset, std::move(*table), io);
  if (!ins.ok()) return Fail("instruct", ins.status());
  if (evaluate) {
    auto report = instruct::Evaluate(*ins);
    if (!report.ok()) return Fail("instruct", report.status());
    std::puts(report->ToJson().dump(2).c_str());
    return 0;
  }
  auto answer = ins->Ask(task, images);
  if (!answer.ok()) return Fail("instruct", answer.status());
  if (answer->text) std::puts(answer->text->c_str());
  if (explain) std::fprintf(stderr, "%s\n", answer->reason.c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("instruct", "one instructor answer (embedded or served), or its offline evaluation", RunInstruct);

}  // namespace demian::cli
