#include "results/results.h"

#include <gtest/gtest.h>

#include "testing/testing.h"

namespace demian::results {
namespace {
namespace results_test {

Results MustParse(const std::string& text, const LoadOptions& o = {}) {
  auto r = ParseResultsCsv(text, "r.csv", o);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  return r.ok() ? *r : Results();
}

std::string ErrorOf(const std::string& text, const LoadOptions& o = {}) {
  auto r = ParseResultsCsv(text, "r.csv", o);
  EXPECT_FALSE(r.ok()) << "expected an error for:\n" << text;
  return r.ok() ? "" : r.status().message();
}

TEST(Csv, Rfc4180Quoting) {
  auto t = ParseCsv("a,b\n\"x, y\",\"say \"\"hi\"\"\"\r\n\"multi\nline\",2\n\n", "f.csv");
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  ASSERT_EQ(t->rows.size(), 3u);
  EXPECT_EQ(t->rows[1][0], "x, y");
  EXPECT_EQ(t->rows[1][1], "say \"hi\"");
  EXPECT_EQ(t->rows[2][0], "multi\nline");
  EXPECT_EQ(t->line_of_row[2], 3u);
  EXPECT_FALSE(ParseCsv("a\n\"open", "f.csv").ok());
  EXPECT_FALSE(ParseCsv("a\nx\"y\n", "f.csv").ok());
}

TEST(Results, CanonicalConditionsAcceptPaperNames) {
  EXPECT_EQ(CanonicalCondition("Baseline (task-only)"), "baseline");
  EXPECT_EQ(CanonicalCondition("Physical Motion"), "physical_motion");
  EXPECT_EQ(CanonicalCondition("scene_composition"), "scene_composition");
  EXPECT_EQ(CanonicalCondition("GT arm_pose"), "arm_pose");
  EXPECT_EQ(CanonicalCondition("w/ instructor"), "instructor");
  EXPECT_EQ(CanonicalCondition("Random per-episode aspect"), "random");
  EXPECT_EQ(CanonicalCondition("Per-task Best (oracle)"), "oracle");
  EXPECT_EQ(CanonicalCondition(" Ours-Dynamic-Instructor "), "ours-dynamic-instructor");
}

TEST(Results, AggregatesPerEpisodeRows) {
  std::string csv = "task,condition,seed,episode,success\n";
  // 5 seeds x 4 episodes; successes: seed s has s successes (0..4) -> 10/20.
  for (int s = 0; s < 5; ++s)
    for (int e = 0; e < 4; ++e) csv += "Open,baseline," + std::to_string(s) + "," + std::to_string(e) + "," + (e < s ? "1" : "0") + "\n";
  csv += "Open,Physical Motion,0,0,true\nOpen,physical_motion,0,1,false\nOpen,physical_motion,0,2,yes\n";
  Results r = MustParse(csv);
  const Record* b = r.Find("", "Open", "baseline");
  ASSERT_NE(b, nullptr);
  EXPECT_EQ(*b->successes, 10);
  EXPECT_EQ(*b->trials, 20);
  EXPECT_EQ(b->sr, Ratio(1, 2));
  const Record* pm = r.Find("", "Open", "physical_motion");
  ASSERT_NE(pm, nullptr);
  EXPECT_EQ(pm->sr, Ratio(2, 3));
  EXPECT_EQ(r.Conditions(""), (std::vector<std::string>{"baseline", "physical_motion"}));
}

TEST(Results, CountsRatesAndOptionalColumns) {
  Results r = MustParse(
      "Architecture,Task,Split,Condition,Successes,Trials,SR,notes\n"
      "VLA,Pick,Std,baseline,61,100,,ok\n"
      "VLA,Pick,Hard,baseline,,,0.34,\n"
      "WAM,Pick,Std,baseline,,,.40,\n");
  EXPECT_EQ(r.Architectures(), (std::vector<std::string>{"VLA", "WAM"}));
  EXPECT_EQ(r.TaskKeys("VLA"), (std::vector<std::string>{"Pick/Std", "Pick/Hard"}));
  EXPECT_EQ(r.Find("VLA", "Pick/Std", "baseline")->sr, Ratio(61, 100));
  EXPECT_EQ(r.Find("VLA", "Pick/Hard", "baseline")->sr, Ratio(34, 100));
  EXPECT_EQ(r.Find("WAM", "Pick/Std", "baseline")->sr, Ratio(2, 5));
  EXPECT_EQ(r.Find("WAM", "Pick/Hard", "baseline"), nullptr);
}

TEST(Results, PercentNeedsTheFlag) {
  std::string csv = "task,condition,sr\nA,baseline,0.5\nA,reasoning,47.5\n";
  std::string err = ErrorOf(csv);
  EXPECT_NE(err.find("r.csv:3"), std::string::npos) << err;
  EXPECT_NE(err.find("--units percent"), std::string::npos) << err;
  LoadOptions pct;
  pct.units = Units::kPercent;
  Results r = MustParse("task,condition,sr\nA,baseline,50\nA,reasoning,47.5\n", pct);
  EXPECT_EQ(r.Find("", "A", "reasoning")->sr, Ratio(19, 40));
  EXPECT_NE(ErrorOf("task,condition,sr\nA,baseline,150\n", pct).find("above 100%"), std::string::npos);
}

TEST(Results, ErrorsNameTheLine) {
  EXPECT_NE(ErrorOf("task,sr\nA,0.5\n").find("no 'condition' column"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,sr\nA,baseline,0.5\nA,baseline,0.6\n").find("r.csv:3: a second row"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,sr\nA,baseline,-0.1\n").find("negative"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,sr\nA,baseline,abc\n").find("r.csv:2"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,sr\n,baseline,0.1\n").find("r.csv:2: empty or missing 'task'"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,sr\nA,baseline\n").find("r.csv:2: 2 fields"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,success\nA,baseline,maybe\n").find("0/1"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,successes,trials\nA,baseline,5,4\n").find("exceed"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,successes,trials\nA,baseline,5,\n").find("both"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,seed,episode,success\nA,baseline,1,3,1\nA,baseline,1,3,0\n").find("appears twice"),
            std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,success,sr\nA,baseline,1,\nA,baseline,,0.5\n").find("only per-episode"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,sr\nA,baseline,\n").find("no outcome"), std::string::npos);
  EXPECT_NE(ErrorOf("task,condition,sr\n").find("no data rows"), std::string::npos);
}

TEST(Results, CompositePhasesFromEpisodes) {
  Results r = MustParse(
      "task,condition,episode,success,phases_reached\n"
      "PrepareCoffee,ours-dynamic,0,1,3\n"
      "PrepareCoffee,ours-dynamic,1,0,1\n"
      "PrepareCoffee,ours-dynamic,2,0,0\n"
      "PrepareCoffee,ours-dynamic,3,0,2\n");
  const Record* rec = r.Find("", "PrepareCoffee", "ours-dynamic");
  ASSERT_NE(rec, nullptr);
  ASSERT_EQ(rec->phase_sr.size(), 3u);
  EXPECT_EQ(rec->phase_sr[0], Ratio(3, 4));
  EXPECT_EQ(rec->phase_sr[1], Ratio(2, 4));
  EXPECT_EQ(rec->phase_sr[2], Ratio(1, 4));
  EXPECT_EQ(rec->sr, Ratio(1, 4));
  EXPECT_NE(ErrorOf("task,condition,success,phases_reached\nA,x,1,2\nA,x,0,\n").find("some episodes"), std::string::npos);
}

TEST(Results, Jsonl) {
  auto r = ParseResultsJsonl(
      "{\"task\": \"A\", \"condition\": \"baseline\", \"sr\": 0.475}\n\n"
      "{\"task\": \"A\", \"condition\": \"w/ instructor\", \"success\": true, \"episode\": 1}\n"
      "{\"task\": \"A\", \"condition\": \"instructor\", \"success\": false, \"episode\": 2}\n",
      "r.jsonl");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->Find("", "A", "baseline")->sr, Ratio(19, 40));  // exact, not 0.47499999...
  EXPECT_EQ(r->Find("", "A", "instructor")->sr, Ratio(1, 2));
  auto bad = ParseResultsJsonl("{\"task\": \"A\", \"condition\": \"baseline\", \"sr\": 0.5}\n[1]\n", "r.jsonl");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("r.jsonl:2"), std::string::npos);
  auto broken = ParseResultsJsonl("{\"task\": \n", "r.jsonl");
  ASSERT_FALSE(broken.ok());
  EXPECT_NE(broken.status().message().find("r.jsonl:1: not valid JSON"), std::string::npos);
}

TEST(Results, LoadsFilesAndReportsMissing) {
  auto missing = LoadResults("/nonexistent/results.csv");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  auto paper = LoadResults(testing::SourceDir() + "/tests/data/results/table1_robocasa.csv");
  ASSERT_TRUE(paper.ok()) << paper.status().ToString();
  EXPECT_EQ(paper->records().size(), 2u * 6u * 17u);
  EXPECT_EQ(paper->TaskKeys("VLA").size(), 17u);
  testing::TempDir dir;
  testing::WriteFile(dir / "big.csv", std::string(2000, 'x'));
  LoadOptions small;
  small.max_bytes = 1000;
  EXPECT_FALSE(LoadResults(dir / "big.csv", small).ok());
}

}  // namespace results_test
}  // namespace
}  // namespace demian::results
