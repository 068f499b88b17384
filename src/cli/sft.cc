// `demian sft`: instructor training data (reward-weighted SFT targets, or DPO pairs) from an
// annotation store, its dataset and a reward table. See instruct/sft.h.
#include <CLI/CLI.hpp>

#include <cstdio>

#include "cli/command.h"
#include "instruct/sft.h"

namespace demian::cli {
namespace {

bool ParseSize(const std::string& s, int* w, int* h) {
  auto x = s.find('x');
  if (x == std::string::npos) return false;
  try {
    *w = std::stoi(s.substr(0, x));
    *h = std::stoi(s.substr(x + 1));
  } catch (...) {
    return false;
  }
  return *w > 0 && *h > 0 && *w <= 4096 && *h <= 4096;
}

int RunSft(int argc, char** argv) {
  CLI::App app{"Instructor SFT data: per episode, three initial frames + the task -> the caption of an aspect drawn\n"
               "from softmax(w(task,.)/T) over the top-k aspects (empty for abstain tasks); or DPO pairs"};
  instruct::SftOptions o;
  std::string recipe = "softmax", policy = "first", units, size;
  app.add_option("--store", o.store, "annotation store")->required();
  app.add_option("--dataset", o.dataset, "dataset (default: the one recorded in the store)");
  app.add_option("--rewards", o.rewards, "rewards.json (demian rewards --out) or a RESULTS file")->required();
  app.add_option("--out", o.out, "output directory (absent or empty)")->required();
  app.add_option("--task-map", o.task_map, "JSON {results_task: dataset_task_text} when the names differ");
  app.add_option("--temperature", o.target.temperature, "softmax temperature T")->capture_default_str();
  app.add_option("--top-k", o.target.top_k, "keep the k highest-reward aspects")->capture_default_str()->check(CLI::Range(1, 4));
  app.add_option("--recipe", recipe, "softmax | top1 | dpo")->capture_default_str()->check(CLI::IsMember({"softmax", "top1", "dpo"}));
  app.add_option("--seed", o.seed, "sampling seed")->capture_default_str();
  app.add_option("--segment-policy", policy, "first | all: which segments of an episode give examples")
      ->capture_default_str()->check(CLI::IsMember({"first", "all"}));
  app.add_option("--reward-units", units,
                 "fraction | percent: the scale of w inside the softmax (and of rates in a RESULTS file); "
                 "with T=2 fractions give a near-uniform distribution, percent a peaked one")
      ->required()->check(CLI::IsMember({"fraction", "percent"}));
  app.add_option("--length-balance", o.length_balance, "dpo: keep pairs whose lengths differ by at most this ratio (0 = off)");
  app.add_option("--frames-size", size, "resize the input frames to WxH (default: native)");
  DEMIAN_PARSE(app, argc, argv);
  if (!size.empty() && !ParseSize(size, &o.frame_width, &o.frame_height))
    return Fail("sft", Status::InvalidArgument("--frames-size must be WxH, e.g. 224x224 (got '" + size + "')"));
  if (!(o.target.temperature > 0)) return Fail("sft", Status::InvalidArgument("--temperature must be positive"));
  if (o.length_balance != 0 && recipe != "dpo")
    return Fail("sft", Status::InvalidArgument("--length-balance applies to --recipe dpo only"));
  o.target.units = units == "percent" ? instruct::RewardUnits::kPercent : instruct::RewardUnits::kFraction;
  o.recipe = recipe == "dpo" ? instruct::Recipe::kDpo : recipe == "top1" ? instruct::Recipe::kTop1 : instruct::Recipe::kSoftmax;
  o.segment_policy = policy == "all" ? instruct::SegmentPolicy::kAll : instruct::SegmentPolicy::kFirst;
  auto s = instruct::BuildSft(o);
  if (!s.ok()) return Fail("sft", s.status());
  std::fputs(s->distribution_table.c_str(), stdout);
  std::fprintf(stdout, "%lld %s (%lld abstain) written to %s; inputs: %s\n", static_cast<long long>(s->examples),
               o.recipe == instruct::Recipe::kDpo ? "pairs" : "examples", static_cast<long long>(s->abstains),
               o.out.c_str(), s->stats.value("frames", std::string()).c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("sft", "instructor SFT/DPO data from a store, its dataset and a reward table", RunSft);

}  // namespace demian::cli
