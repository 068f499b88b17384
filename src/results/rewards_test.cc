#include "results/rewards.h"

#include <gtest/gtest.h>

#include <fstream>

#include "testing/testing.h"

namespace demian::results {
namespace {
namespace rewards_test {

std::string Data(const std::string& f) { return testing::SourceDir() + "/tests/data/results/" + f; }

RewardTable PaperVla() {
  auto results = LoadResults(Data("table1_robocasa.csv"));
  EXPECT_TRUE(results.ok()) << results.status().ToString();
  auto t = ComputeRewards(*results, "VLA");
  EXPECT_TRUE(t.ok()) << t.status().ToString();
  return t.ok() ? *t : RewardTable();
}

// The paper's printed "Per-task Best (oracle)" row for one architecture, by task.
std::map<std::string, std::string> PrintedOracle(const std::string& arch) {
  std::map<std::string, std::string> out;
  auto table = ParseCsv(testing::ReadFile(Data("table1_printed.csv")), "table1_printed.csv");
  EXPECT_TRUE(table.ok());
  for (const auto& row : table->rows)
    if (row[0] == "robocasa" && row[1] == arch && row[3] == "oracle" && row[2] != "Avg.") out[row[2]] = row[4];
  return out;
}

TEST(Rewards, ReproducesTheOracleRowOfTable1) {
  RewardTable t = PaperVla();
  auto printed = PrintedOracle("VLA");
  ASSERT_EQ(printed.size(), 17u);
  ASSERT_EQ(t.tasks.size(), 17u);
  for (const auto& task : t.tasks) {
    ASSERT_TRUE(printed.count(task.task)) << task.task;
    EXPECT_EQ(FormatFixed(task.oracle_value, 2, true), printed[task.task]) << task.task;
  }
  EXPECT_EQ(FormatFixed(t.oracle_mean), ".52");
}

TEST(Rewards, OracleTiesAreListed) {
  RewardTable t = PaperVla();
  EXPECT_EQ(t.Find("CloseBlenderLid")->oracle, (std::vector<std::string>{"physical_motion", "arm_pose", "reasoning"}));
  EXPECT_EQ(t.Find("SlideDishwasherRack")->oracle, (std::vector<std::string>{"physical_motion"}));
  EXPECT_EQ(t.Find("OpenStandMixerHead")->oracle, (std::vector<std::string>{"baseline"}));
}

TEST(Rewards, AbstainSetIsWhereEveryAspectIsBelowBaseline) {
  // By hand from Table 1 (VLA, RoboCasa): the baseline beats all four aspects on exactly these.
  RewardTable t = PaperVla();
  EXPECT_EQ(t.abstain, (std::vector<std::string>{"OpenStandMixerHead", "PnPDrawerToCounter", "PnPSinkToCounter",
                                                 "TurnOnElectricKettle", "TurnOnMicrowave", "TurnOnSinkFaucet"}));
}

TEST(Rewards, BestFixedAspectAndGap) {
  // The paper: oracle 52%, best fixed aspect Physical Motion 46%, 6 points apart.
  RewardTable t = PaperVla();
  EXPECT_EQ(t.best_fixed, (std::vector<std::string>{"physical_motion"}));
  EXPECT_EQ(FormatFixed(t.best_fixed_mean), ".46");
  EXPECT_EQ(FormatFixed(t.gap), ".06");
  EXPECT_TRUE(t.warnings.empty());
}

TEST(Rewards, SeveralArchitecturesNeedAChoice) {
  auto results = LoadResults(Data("table1_robocasa.csv"));
  ASSERT_TRUE(results.ok());
  auto t = ComputeRewards(*results);
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("--architecture"), std::string::npos);
  auto wam = ComputeRewards(*results, "WAM");
  ASSERT_TRUE(wam.ok());
  EXPECT_EQ(FormatFixed(wam->oracle_mean), ".20");  // the paper's WAM oracle Avg.
  EXPECT_FALSE(ComputeRewards(*results, "XYZ").ok());
}

TEST(Rewards, JsonRoundTripsThroughLoadRewards) {
  RewardTable t = PaperVla();
  testing::TempDir dir;
  testing::WriteFile(dir / "rewards.json", RewardsToJson(t).dump(2));
  auto back = LoadRewards(dir / "rewards.json");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->abstain, t.abstain);
  EXPECT_EQ(back->best_fixed, t.best_fixed);
  EXPECT_EQ(back->Find("CoffeeSetupMug")->aspects.at("physical_motion"), Ratio(60, 100));
  EXPECT_EQ(*back->Find("CoffeeSetupMug")->baseline, Ratio(29, 100));
  // And from RESULTS directly.
  auto direct = LoadRewards(Data("table1_robocasa.csv"), {}, "VLA");
  ASSERT_TRUE(direct.ok()) << direct.status().ToString();
  EXPECT_EQ(direct->abstain, t.abstain);
}

TEST(Rewards, RejectsBadRewardFiles) {
  testing::TempDir dir;
  testing::WriteFile(dir / "r.json", R"({"tasks": {"A": {"baseline": 0.5, "aspects": {"colour": 0.4}}}})");
  auto r = LoadRewards(dir / "r.json");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("unknown aspect"), std::string::npos);
  testing::WriteFile(dir / "r2.json", R"({"tasks": {"A": {"baseline": 0.5, "aspects": {"reasoning": 1.4}}}})");
  EXPECT_FALSE(LoadRewards(dir / "r2.json").ok());
}

TEST(Rewards, MissingConditionsAreWarnedNotGuessed) {
  auto results = ParseResultsCsv("task,condition,sr\nA,baseline,0.5\nA,reasoning,0.4\nB,reasoning,0.3\n", "r.csv");
  ASSERT_TRUE(results.ok());
  auto t = ComputeRewards(*results);
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(t->abstain, (std::vector<std::string>{"A"}));  // B has no baseline: never abstains
  EXPECT_FALSE(t->warnings.empty());
  auto none = ParseResultsCsv("task,condition,sr\nA,baseline,0.5\n", "r.csv");
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(ComputeRewards(*none).ok());
}

}  // namespace rewards_test
}  // namespace
}  // namespace demian::results
