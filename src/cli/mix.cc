// `demian mix`: a LeRobot v3.0 policy-training dataset whose per-segment prompt is one of the five
// conditions (task only, task + each aspect). See instruct/mix.h.
#include <CLI/CLI.hpp>

#include <cstdio>

#include <nlohmann/json.hpp>

#include "cli/command.h"
#include "instruct/mix.h"

namespace demian::cli {
namespace {

int RunMix(int argc, char** argv) {
  CLI::App app{"Policy-training dataset: each segment's prompt is the task alone or the task + one aspect's caption,\n"
               "uniform over the five conditions (or one fixed --condition)"};
  instruct::MixOptions o;
  app.add_option("--store", o.store, "annotation store")->required();
  app.add_option("--dataset", o.dataset, "LeRobot v3.0 source dataset (default: the one recorded in the store)");
  app.add_option("--out", o.out, "output directory (absent or empty)")->required();
  app.add_option("--seed", o.seed, "seed of the per-segment condition draw")->capture_default_str();
  app.add_option("--condition", o.condition, "baseline | physical_motion | scene_composition | arm_pose | reasoning");
  DEMIAN_PARSE(app, argc, argv);
  auto s = instruct::BuildMix(o);
  if (!s.ok()) return Fail("mix", s.status());
  nlohmann::json j = {{"out", o.out}, {"segments", s->segments}, {"tasks", s->tasks},
                      {"fallbacks", s->fallbacks}, {"conditions", s->conditions}, {"data_files", s->data_files}};
  std::puts(j.dump().c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("mix", "policy-training LeRobot dataset with the five prompt conditions", RunMix);

}  // namespace demian::cli
