#include "eval/report.h"

#include <gtest/gtest.h>

#include <map>
#include <set>
#include <tuple>

#include "testing/testing.h"

namespace demian::eval {
namespace {
namespace report_test {

std::string Data(const std::string& f) { return testing::SourceDir() + "/tests/data/eval/" + f; }

Suite BuiltIn(const std::string& name) {
  auto s = LoadSuite(testing::SourceDir() + "/suites/" + name + ".json");
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? *s : Suite();
}

Report Build(const std::string& results_file, const std::string& suite) {
  auto results = LoadResults(Data(results_file));
  EXPECT_TRUE(results.ok()) << results.status().ToString();
  auto report = BuildReport(*results, BuiltIn(suite));
  EXPECT_TRUE(report.ok()) << report.status().ToString();
  return report.ok() ? *report : Report();
}

struct Printed {
  std::string value;
  bool underline = false;
  bool bold = false;
};

// (architecture, column, row) -> the paper's cell, from table1_printed.csv.
std::map<std::tuple<std::string, std::string, std::string>, Printed> PrintedTable1(const std::string& suite) {
  std::map<std::tuple<std::string, std::string, std::string>, Printed> out;
  auto t = ParseCsv(testing::ReadFile(Data("table1_printed.csv")), "table1_printed.csv");
  EXPECT_TRUE(t.ok());
  for (size_t i = 1; i < t->rows.size(); ++i) {
    const auto& r = t->rows[i];
    if (r[0] == suite) out[{r[1], r[2], r[3]}] = {r[4], r[5] == "1", r[6] == "1"};
  }
  return out;
}

// Compares every printed cell with the report; returns the cells that differ, as text.
std::vector<std::string> Differences(const Report& report, const std::map<std::tuple<std::string, std::string, std::string>, Printed>& printed,
                                     bool compare_markers) {
  std::vector<std::string> diffs;
  size_t compared = 0;
  for (const auto& b : report.blocks) {
    std::vector<const ReportRow*> rows;
    for (const auto& r : b.rows) rows.push_back(&r);
    rows.push_back(&b.oracle);
    for (const ReportRow* r : rows)
      for (size_t c = 0; c < report.columns.size(); ++c) {
        auto it = printed.find({b.architecture, report.columns[c].name, r->condition});
        if (it == printed.end()) continue;
        ++compared;
        const ReportCell& cell = r->cells[c];
        std::string got = cell.value ? FormatFixed(*cell.value, 2, true) : "none";
        std::string where = b.architecture + " " + report.columns[c].name + " " + r->condition;
        if (got != it->second.value) diffs.push_back(where + ": value " + got + " vs paper " + it->second.value);
        if (compare_markers && r->condition != "oracle") {
          if (cell.underline != it->second.underline) diffs.push_back(where + ": underline");
          if (cell.bold != it->second.bold) diffs.push_back(where + ": bold");
        }
      }
  }
  EXPECT_EQ(compared, printed.size()) << "every printed cell must be compared";
  return diffs;
}

TEST(Report, Table1RoboCasaAveragesOracleAndMarkersMatchThePaper) {
  Report report = Build("table1_robocasa.csv", "robocasa");
  ASSERT_EQ(report.blocks.size(), 2u);
  EXPECT_EQ(report.blocks[0].architecture, "VLA");
  EXPECT_EQ(report.columns.size(), 18u);
  EXPECT_EQ(report.columns.back().name, "Avg.");
  auto diffs = Differences(report, PrintedTable1("robocasa"), /*compare_markers=*/true);
  // The one cell where the paper breaks its own rule: baseline and instructor both print .76 on
  // PnPSinkToCounter, and only the instructor is bold.
  EXPECT_EQ(diffs, (std::vector<std::string>{"VLA PnPSinkToCounter baseline: bold"}));
  EXPECT_TRUE(report.warnings.empty()) << report.warnings.front();
}

TEST(Report, TiesAsPrintedAreAllMarked) {
  // WAM Avg.: baseline .1782, Physical Motion .1847 and Scene Composition .1771 all print .18,
  // and the paper underlines all three.
  Report report = Build("table1_robocasa.csv", "robocasa");
  const ReportBlock& wam = report.blocks[1];
  size_t avg = report.columns.size() - 1;
  std::vector<std::string> underlined;
  for (const auto& r : wam.rows)
    if (r.cells[avg].underline) underlined.push_back(r.condition);
  EXPECT_EQ(underlined, (std::vector<std::string>{"baseline", "physical_motion", "scene_composition"}));
}

TEST(Report, MolmoSpacesDetailRowsThroughMainTableRulesGiveTheSummaryColumns) {
  Report report = Build("molmospaces_detail.csv", "molmospaces");
  ASSERT_EQ(report.columns.size(), 5u);
  auto diffs = Differences(report, PrintedTable1("molmospaces"), /*compare_markers=*/true);
  EXPECT_TRUE(diffs.empty()) << ::testing::PrintToString(diffs);
  // Pick = (.61 + .34) / 2 = .475 must print .48 (round half up on the exact value).
  EXPECT_EQ(FormatFixed(*report.blocks[0].rows[0].cells[0].value), ".48");
}

TEST(Report, MolmoSpacesDetailTableRules) {
  Report report = Build("molmospaces_detail.csv", "molmospaces-detail");
  std::map<std::tuple<std::string, std::string, std::string>, Printed> printed;
  auto t = ParseCsv(testing::ReadFile(Data("molmospaces_detail_printed.csv")), "detail");
  ASSERT_TRUE(t.ok());
  for (size_t i = 1; i < t->rows.size(); ++i) {
    const auto& r = t->rows[i];
    std::string column = r[2].empty() ? r[1] : r[1] + "/" + r[2];
    printed[{r[0], column, r[3]}] = {r[4], false, r[5] == "1"};
  }
  auto diffs = Differences(report, printed, /*compare_markers=*/false);
  // The condition rows and their Avg. columns all match. The paper's detail-table oracle row
  // for VLA takes the instructor into its max (e.g. Pick Std .80 where the best training-time
  // row is .79); by SPEC §8 the oracle never includes the instructor, so these differ.
  std::set<std::string> expected = {
      "VLA Pick/Std oracle: value 0.79 vs paper 0.80",  "VLA Pick/OOD oracle: value 0.26 vs paper 0.28",
      "VLA Pick/Avg. oracle: value 0.50 vs paper 0.51", "VLA Pick+Place/OOD oracle: value 0.26 vs paper 0.27",
      "VLA Color oracle: value 0.46 vs paper 0.48",
  };
  EXPECT_EQ(std::set<std::string>(diffs.begin(), diffs.end()), expected);
}

TEST(Report, ReportedOracleRowsAreChecked) {
  auto results = ParseResultsCsv(
      "task,condition,sr\nA,baseline,0.5\nA,reasoning,0.6\nA,instructor,0.7\nA,oracle,0.7\n"
      "B,baseline,0.2\nB,reasoning,0.3\nB,oracle,0.25\n",
      "r.csv");
  ASSERT_TRUE(results.ok());
  auto report = BuildReport(*results, DefaultSuite());
  ASSERT_TRUE(report.ok());
  std::string all;
  for (const auto& w : report->warnings) all += w + "\n";
  EXPECT_NE(all.find("task A: the reported oracle .70 exceeds every training-time row"), std::string::npos) << all;
  EXPECT_NE(all.find("task B: reasoning .30 exceeds the reported oracle .25"), std::string::npos) << all;
  // The oracle row of the report is computed, never read.
  EXPECT_EQ(*report->blocks[0].oracle.cells[0].value, Ratio(6, 10));
}

TEST(Report, MissingConditionsAndPercentLookalikesWarn) {
  auto results = ParseResultsCsv("task,condition,sr\nA,baseline,0.5\nA,reasoning,0.6\nB,baseline,0.2\n", "r.csv");
  ASSERT_TRUE(results.ok());
  auto report = BuildReport(*results, DefaultSuite());
  ASSERT_TRUE(report.ok());
  ASSERT_EQ(report->warnings.size(), 1u);
  EXPECT_EQ(report->warnings[0], "task B has no 'reasoning' row");
  // B's reasoning cell is empty and so is the Avg. for reasoning, rather than a mean of fewer tasks.
  EXPECT_FALSE(report->blocks[0].rows[1].cells[1].value.has_value());
  EXPECT_FALSE(report->blocks[0].rows[1].cells[2].value.has_value());

  LoadOptions pct;
  pct.units = Units::kPercent;
  auto fractions = ParseResultsCsv("task,condition,sr\nA,baseline,0.5\nA,reasoning,0.6\n", "r.csv", pct);
  ASSERT_TRUE(fractions.ok());
  ReportOptions ro;
  ro.units = Units::kPercent;
  auto r2 = BuildReport(*fractions, DefaultSuite(), ro);
  ASSERT_TRUE(r2.ok());
  ASSERT_EQ(r2->warnings.size(), 1u);
  EXPECT_NE(r2->warnings[0].find("probably holds fractions"), std::string::npos);
}

TEST(Report, DeltasInstructorVsRandomAndOracleGap) {
  auto results = LoadResults(Data("async_instructor_dev.csv"), LoadOptions{Units::kPercent});
  ASSERT_TRUE(results.ok()) << results.status().ToString();
  auto report = BuildReport(*results, DefaultSuite());
  ASSERT_TRUE(report.ok());
  const ReportBlock& b = report->blocks[0];
  std::vector<std::string> order;
  for (const auto& r : b.rows) order.push_back(r.condition);
  EXPECT_EQ(order, (std::vector<std::string>{"baseline", "physical_motion", "scene_composition", "arm_pose", "reasoning",
                                             "instructor", "random"}));
  // Table 'async-instructor': SFT instructor 50.4% vs random 46.6% = +3.8 points; +6.1 vs baseline.
  ASSERT_EQ(b.comparisons[0].name, "instructor - random");
  EXPECT_EQ(*b.comparisons[0].values[0], Ratio(38, 1000));
  EXPECT_EQ(*b.rows[5].cells[0].delta, Ratio(61, 1000));
  EXPECT_FALSE(b.rows[0].cells[0].delta.has_value());
  // Instructor beats every fixed row: bold on it, underline on reasoning.
  EXPECT_TRUE(b.rows[5].cells[0].bold);
  EXPECT_TRUE(b.rows[4].cells[0].underline);
  EXPECT_FALSE(b.rows[6].cells[0].bold);
  ASSERT_EQ(b.comparisons[1].name, "oracle - instructor");
  EXPECT_EQ(*b.comparisons[1].values[0], Ratio(-3, 1000));  // oracle .501 (reasoning) - .504
}

TEST(Report, FormatsCarryTheMarkers) {
  Report report = Build("table1_robocasa.csv", "robocasa");
  std::string md = ReportToMarkdown(report);
  EXPECT_NE(md.find("| Physical Motion | **_.03_** | .63 | **_.74_** |"), std::string::npos) << md.substr(0, 2000);
  EXPECT_NE(md.find("| **VLA** |"), std::string::npos);
  EXPECT_NE(md.find("Per-task Best (oracle)"), std::string::npos);
  std::string latex = ReportToLatex(report);
  EXPECT_NE(latex.find("Baseline & .02 & .65 & .60 & .29 & .35 & .10 & \\textbf{\\underline{.84}}"), std::string::npos)
      << latex.substr(0, 1500);
  EXPECT_NE(latex.find("\\textbf{WAM}"), std::string::npos);
  std::string csv = ReportToCsv(report);
  EXPECT_NE(csv.find("VLA,physical_motion,CloseToasterOvenDoor,0.740000,.74,1,1,0.140000"), std::string::npos);
  EXPECT_NE(csv.find("VLA,oracle,Avg.,"), std::string::npos);
  nlohmann::json j = ReportToJson(report);
  EXPECT_EQ(j["blocks"][0]["oracle"]["cells"][17]["display"], ".52");
  EXPECT_EQ(j["blocks"][0]["rows"][1]["cells"][0]["underline"], true);
  EXPECT_EQ(j["blocks"][0]["headline"]["best_fixed"], nlohmann::json::array({"physical_motion"}));
  EXPECT_NEAR(j["blocks"][0]["headline"]["oracle_gap"].get<double>(), 0.0553, 1e-4);
}

TEST(Report, CompositeConfigurations) {
  auto results = LoadResults(Data("composite_aggregate.csv"), LoadOptions{Units::kPercent});
  ASSERT_TRUE(results.ok()) << results.status().ToString();
  auto report = BuildCompositeReport(*results, BuiltIn("composite"));
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  const CompositeBlock& b = report->blocks[0];
  EXPECT_EQ(b.configurations, (std::vector<std::string>{"baseline-fix", "ours-fix", "baseline-dynamic", "ours-dynamic",
                                                        "ours-dynamic-instructor"}));
  EXPECT_EQ(b.metrics, (std::vector<std::string>{"phase-1", "phase-2", "full-task"}));
  EXPECT_EQ(FormatFixed(*b.values[0][3]), ".65");
  EXPECT_EQ(FormatFixed(*b.values[2][4]), ".18");
  // Bold as in the paper: phase-1 ours-dynamic, phase-2 ours-fix, full-task ours-dynamic.
  EXPECT_EQ(b.bold[0], (std::vector<bool>{false, false, false, true, false}));
  EXPECT_EQ(b.bold[1], (std::vector<bool>{false, true, false, false, false}));
  EXPECT_EQ(b.bold[2], (std::vector<bool>{false, false, false, true, false}));
  EXPECT_TRUE(report->warnings.empty());
  EXPECT_NE(CompositeToMarkdown(*report).find("| Mean phase-1 SR | .50 | .52 | .57 | **.65** | .61 |"), std::string::npos);
}

TEST(Report, CompositeFromEpisodes) {
  std::string csv = "task,condition,episode,success,phases_reached\n";
  // Task T1: baseline-fix reaches phases 0,1,2,3 once each (4 episodes); ours-fix always 3.
  for (int e = 0; e < 4; ++e) csv += "T1,baseline-fix," + std::to_string(e) + "," + (e == 3 ? "1" : "0") + "," + std::to_string(e) + "\n";
  for (int e = 0; e < 4; ++e) csv += "T1,ours-fix," + std::to_string(e) + ",1,3\n";
  auto results = ParseResultsCsv(csv, "c.csv");
  ASSERT_TRUE(results.ok()) << results.status().ToString();
  auto report = BuildCompositeReport(*results, BuiltIn("composite"));
  ASSERT_TRUE(report.ok());
  const CompositeBlock& b = report->blocks[0];
  ASSERT_EQ(b.metrics.size(), 4u);
  EXPECT_EQ(*b.values[0][0], Ratio(3, 4));
  EXPECT_EQ(*b.values[1][0], Ratio(2, 4));
  EXPECT_EQ(*b.values[2][0], Ratio(1, 4));
  EXPECT_EQ(*b.values[3][0], Ratio(1, 4));
  EXPECT_EQ(*b.values[3][1], Ratio(1, 1));
}

TEST(Report, CompositeWithNoPhaseReachedHasAZeroPhaseOne) {
  auto results = ParseResultsCsv("task,condition,episode,success,phases_reached\nT1,ours-fix,0,0,0\nT1,ours-fix,1,0,0\n", "c.csv");
  ASSERT_TRUE(results.ok()) << results.status().ToString();
  auto report = BuildCompositeReport(*results, BuiltIn("composite"));
  ASSERT_TRUE(report.ok());
  EXPECT_TRUE(report->warnings.empty());
  ASSERT_EQ(report->blocks[0].metrics, (std::vector<std::string>{"phase-1", "full-task"}));
  EXPECT_EQ(*report->blocks[0].values[0][0], Ratio(0, 1));
}

TEST(Report, WilsonIntervalsOfEpisodeCounts) {
  // Known values: 0/10 -> [0, .278], 5/10 -> [.237, .763], 10/10 -> [.722, 1].
  auto [lo0, hi0] = WilsonInterval(0, 10);
  EXPECT_NEAR(lo0, 0.0, 1e-9);
  EXPECT_NEAR(hi0, 0.2775, 1e-3);
  auto [lo5, hi5] = WilsonInterval(5, 10);
  EXPECT_NEAR(lo5, 0.2366, 1e-3);
  EXPECT_NEAR(hi5, 0.7634, 1e-3);
  auto [lo10, hi10] = WilsonInterval(10, 10);
  EXPECT_NEAR(lo10, 0.7225, 1e-3);
  EXPECT_NEAR(hi10, 1.0, 1e-9);

  // Cells carry counts; the Avg. column pools the tasks' episodes.
  std::string csv = "task,condition,seed,episode,success\n";
  for (int e = 0; e < 4; ++e) csv += "A,baseline,0," + std::to_string(e) + "," + (e < 1 ? "1" : "0") + "\n";
  for (int e = 0; e < 4; ++e) csv += "B,baseline,0," + std::to_string(e) + "," + (e < 3 ? "1" : "0") + "\n";
  auto results = ParseResultsCsv(csv, "r.csv");
  ASSERT_TRUE(results.ok()) << results.status().ToString();
  auto report = BuildReport(*results, DefaultSuite());
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  const auto& cells = report->blocks[0].rows[0].cells;
  ASSERT_EQ(cells.size(), 3u);  // A, B, Avg.
  EXPECT_EQ(*cells[0].successes, 1);
  EXPECT_EQ(*cells[0].trials, 4);
  EXPECT_EQ(*cells[2].successes, 4);
  EXPECT_EQ(*cells[2].trials, 8);
  const std::string md = ReportToMarkdown(*report);
  EXPECT_NE(md.find("Wilson"), std::string::npos);
  EXPECT_NE(md.find("| (all) | Baseline | 1/4 [0.05, 0.70] | 3/4 [0.30, 0.95] | 4/8 [0.22, 0.78] |"), std::string::npos) << md;
  EXPECT_EQ(ReportToJson(*report)["blocks"][0]["rows"][0]["cells"][2]["trials"], 8);
}

TEST(Suite, BadSuitesAreRejected) {
  EXPECT_FALSE(ParseSuite(nlohmann::json::parse(R"({"columns": [{"name": "X"}]})"), "s.json").ok());
  EXPECT_FALSE(ParseSuite(nlohmann::json::parse(R"({"kind": "pie"})"), "s.json").ok());
  auto s = ParseSuite(nlohmann::json::parse(R"({"columns": [{"name": "A", "summary_of": ["B"]}]})"), "s.json");
  ASSERT_TRUE(s.ok());
  auto cols = ResolveColumns(*s, {"t"});
  ASSERT_FALSE(cols.ok());
  EXPECT_NE(cols.status().message().find("not an earlier column"), std::string::npos);
  auto unknown = LoadSuite("no-such-suite");
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.status().code(), StatusCode::kNotFound);
}

}  // namespace report_test
}  // namespace
}  // namespace demian::eval
