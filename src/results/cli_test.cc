// Black-box tests: `demian rewards`, `demian report` and `demian frontier` as a user runs them.
#include <gtest/gtest.h>

#include <filesystem>

#include <nlohmann/json.hpp>

#include "testing/testing.h"

namespace demian::results {
namespace {
namespace cli_test {

using testing::RunDemian;

std::string Data(const std::string& f) { return testing::SourceDir() + "/tests/data/results/" + f; }

TEST(Cli, RewardsJsonForTheSftBuilder) {
  testing::TempDir dir;
  auto r = RunDemian({"rewards", Data("table1_robocasa.csv"), "--architecture", "VLA", "--json", "--out", dir / "rewards.json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["abstain"].size(), 6u);
  EXPECT_EQ(j["best_fixed"]["aspects"][0], "physical_motion");
  EXPECT_DOUBLE_EQ(j["tasks"]["SlideDishwasherRack"]["aspects"]["physical_motion"].get<double>(), 0.75);
  EXPECT_EQ(nlohmann::json::parse(testing::ReadFile(dir / "rewards.json")), j);
  auto md = RunDemian({"rewards", Data("table1_robocasa.csv"), "--architecture", "WAM"});
  ASSERT_EQ(md.exit_code, 0) << md.err;
  EXPECT_NE(md.out.find("Abstain ("), std::string::npos);
}

TEST(Cli, RewardsErrors) {
  auto several = RunDemian({"rewards", Data("table1_robocasa.csv")});
  EXPECT_EQ(several.exit_code, 2);
  EXPECT_NE(several.err.find("--architecture"), std::string::npos) << several.err;
  auto missing = RunDemian({"rewards", "/nonexistent.csv"});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("/nonexistent.csv"), std::string::npos);
  testing::TempDir dir;
  testing::WriteFile(dir / "pct.csv", "task,condition,sr\nA,baseline,44.3\nA,reasoning,50.1\n");
  auto pct = RunDemian({"rewards", dir / "pct.csv"});
  EXPECT_EQ(pct.exit_code, 2);
  EXPECT_NE(pct.err.find("pct.csv:2"), std::string::npos) << pct.err;
  EXPECT_EQ(RunDemian({"rewards", dir / "pct.csv", "--units", "percent"}).exit_code, 0);
  EXPECT_EQ(RunDemian({"rewards"}).exit_code, 2);
}

TEST(Cli, ReportFormatsAndSvg) {
  testing::TempDir dir;
  auto md = RunDemian({"report", Data("table1_robocasa.csv"), "--suite", "robocasa", "--svg", dir / "plots"});
  ASSERT_EQ(md.exit_code, 0) << md.err;
  EXPECT_NE(md.out.find("| Per-task Best (oracle) |"), std::string::npos);
  for (const char* f : {"heatmap_VLA.svg", "heatmap_WAM.svg", "averages.svg"})
    EXPECT_TRUE(std::filesystem::exists(dir / (std::string("plots/") + f))) << f;
  auto latex = RunDemian({"report", Data("molmospaces_detail.csv"), "--suite", "molmospaces", "--format", "latex"});
  ASSERT_EQ(latex.exit_code, 0) << latex.err;
  EXPECT_NE(latex.out.find("Reasoning & .59 & .60 & \\textbf{\\underline{.33}} & .39 & \\underline{.48}"), std::string::npos)
      << latex.out;
  auto json = RunDemian({"report", Data("molmospaces_detail.csv"), "--suite", "molmospaces-detail", "--format", "json"});
  ASSERT_EQ(json.exit_code, 0) << json.err;
  EXPECT_EQ(nlohmann::json::parse(json.out)["columns"].size(), 12u);
  auto csv = RunDemian({"report", Data("composite_aggregate.csv"), "--suite", "composite", "--units", "percent", "--format", "csv"});
  ASSERT_EQ(csv.exit_code, 0) << csv.err;
  EXPECT_NE(csv.out.find(",(mean),ours-dynamic,phase-1,0.650000,.65,1"), std::string::npos) << csv.out;
}

TEST(Cli, ReportWarnsOnStderr) {
  testing::TempDir dir;
  testing::WriteFile(dir / "r.csv", "task,condition,sr\nA,baseline,0.5\nA,reasoning,0.6\nB,baseline,0.2\n");
  auto r = RunDemian({"report", dir / "r.csv", "--format", "json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("warning: task B has no 'reasoning' row"), std::string::npos) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["warnings"].size(), 1u);
  EXPECT_EQ(RunDemian({"report", dir / "r.csv", "--suite", "nope"}).exit_code, 1);
  EXPECT_EQ(RunDemian({"report", dir / "r.csv", "--format", "pdf"}).exit_code, 2);
}

// The learned instructor's offline figures as they go into the experiment's report.md.
TEST(Cli, ReportInstructorOfflineFigures) {
  testing::TempDir dir;
  testing::WriteFile(dir / "offline.json", R"({"examples": 12, "aspect_agreement": 0.75, "should_abstain": 4,
    "abstained": 3, "abstain_precision": 1.0, "abstain_recall": 0.75, "exact_match": 0.5, "rouge_l": 0.625,
    "latency_ms": {"p50": 9.51, "p99": 34.66}, "answer_aspects": {"arm_pose": 5, "reasoning": 4},
    "recipe": "sampled", "step": 600,
    "paraphrased": {"examples": 12, "aspect_agreement": 0.5, "exact_match": 0.25, "rouge_l": 0.5}})");
  auto r = RunDemian({"report", "--instructor-offline", dir / "offline.json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("| aspect agreement with the reward table's per-task argmax | 0.75 | 0.50 |"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("| abstain precision / recall | 1.00 / 0.75 | — / — |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("| caption ROUGE-L | 0.62 | 0.50 |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("| answer latency p50 / p99 (ms) | 9.5 / 34.7 | — / — |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("| answers per aspect | arm_pose 5, reasoning 4 | — |"), std::string::npos) << r.out;
  testing::WriteFile(dir / "bad.json", "{\"not\": \"figures\"}");
  auto bad = RunDemian({"report", "--instructor-offline", dir / "bad.json"});
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.err.find("bad.json"), std::string::npos) << bad.err;
  EXPECT_NE(RunDemian({"report", "--instructor-offline", dir / "offline.json", dir / "bad.json"}).exit_code, 0);
}

TEST(Cli, Frontier) {
  testing::TempDir dir;
  auto r = RunDemian({"frontier", Data("frontier_molmobot_like.csv"), "--charge-annotation", "5e19", "--svg", dir / "f.svg"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("62% less compute, saving 1.3e+20 FLOPs"), std::string::npos) << r.out;
  EXPECT_TRUE(std::filesystem::exists(dir / "f.svg"));
  auto j = RunDemian({"frontier", Data("frontier_molmobot_like.csv"), "--charge-annotation", "5e19", "--json"});
  ASSERT_EQ(j.exit_code, 0) << j.err;
  EXPECT_NEAR(nlohmann::json::parse(j.out)["saving_percent"].get<double>(), 61.9, 0.05);
  EXPECT_EQ(RunDemian({"frontier", Data("frontier_molmobot_like.csv"), "--charge-annotation", "lots"}).exit_code, 2);
  EXPECT_EQ(RunDemian({"frontier", Data("frontier_molmobot_like.csv"), "--charge-annotation", "1", "--store", "x"}).exit_code, 2);
}

}  // namespace cli_test
}  // namespace
}  // namespace demian::results
