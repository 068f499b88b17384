// `demian rewards RESULTS [--json] [--out FILE]`: the reward table w(task, aspect), per-task
// oracle, best fixed aspect, oracle gap and abstain set (see results/rewards.h).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>
#include <string>

#include "cli/command.h"
#include "common/file.h"
#include "results/rewards.h"

namespace demian::cli {
namespace {

int RunRewards(int argc, char** argv) {
  CLI::App app{"Reward table w(task, aspect) from rollout results: per-task oracle, best fixed aspect, abstain set"};
  std::string results_path, out_path, units = "fraction", architecture;
  bool json = false;
  app.add_option("RESULTS", results_path, "rollout results (CSV or JSONL; per episode, counts or rates)")->required();
  app.add_flag("--json", json, "print rewards.json (the SFT builder's input) instead of a table");
  app.add_option("--out", out_path, "also write rewards.json to this file");
  app.add_option("--units", units, "unit of rate values in RESULTS")->check(CLI::IsMember({"fraction", "percent"}));
  app.add_option("--architecture", architecture, "which architecture's rows (when RESULTS holds several)");
  DEMIAN_PARSE(app, argc, argv);

  results::LoadOptions options;
  options.units = units == "percent" ? results::Units::kPercent : results::Units::kFraction;
  auto results = results::LoadResults(results_path, options);
  if (!results.ok()) return Fail("rewards", results.status());
  auto table = results::ComputeRewards(*results, architecture);
  if (!table.ok()) return Fail("rewards", table.status().WithContext(results_path));
  for (const auto& w : table->warnings) std::fprintf(stderr, "demian rewards: warning: %s\n", w.c_str());
  std::string json_text = results::RewardsToJson(*table).dump(2) + "\n";
  if (!out_path.empty()) {
    if (Status s = WriteFileAtomically(out_path, json_text); !s.ok()) return Fail("rewards", s);
  }
  std::fputs(json ? json_text.c_str() : results::RewardsToMarkdown(*table).c_str(), stdout);
  return 0;
}

}  // namespace

DEMIAN_COMMAND("rewards", "reward table, per-task oracle, best fixed aspect, abstain set", RunRewards);

}  // namespace demian::cli
