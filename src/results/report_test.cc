#include "results/report.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>
#include <tuple>

#include "results/composite.h"
#include "testing/testing.h"

namespace demian::results {
namespace {
namespace report_test {

std::string Data(const std::string& f) { return testing::SourceDir() + "/tests/data/results/" + f; }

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
  // Episode counts and their Wilson intervals, as in Table 1.
  ASSERT_TRUE(b.counts[0][0].has_value());
  EXPECT_EQ(*b.counts[0][0], std::make_pair(int64_t{3}, int64_t{4}));
  EXPECT_EQ(*b.counts[3][1], std::make_pair(int64_t{4}, int64_t{4}));
  EXPECT_EQ(*b.full_counts_by_task[0][0], std::make_pair(int64_t{1}, int64_t{4}));
  const std::string md = CompositeToMarkdown(*report);
  EXPECT_NE(md.find("Episodes and 95% Wilson intervals"), std::string::npos) << md;
  EXPECT_NE(md.find("| Mean phase-1 SR | 3/4 [0.30, 0.95] | 4/4 [0.51, 1.00] |"), std::string::npos) << md;
  EXPECT_NE(md.find("| T1 (full task) | 1/4 [0.05, 0.70] | 4/4 [0.51, 1.00] |"), std::string::npos) << md;
  auto j = CompositeToJson(*report);
  EXPECT_EQ(j["blocks"][0]["values"]["full-task"]["baseline-fix"]["trials"], 4);
}

TEST(Report, CompositeAggregatesHaveNoIntervals) {
  // Rows that give rates, not episodes: no counts, no interval table.
  auto results = ParseResultsCsv("task,condition,sr,phase1\nT1,ours-fix,0.5,0.75\n", "c.csv");
  ASSERT_TRUE(results.ok()) << results.status().ToString();
  auto report = BuildCompositeReport(*results, BuiltIn("composite"));
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_FALSE(report->blocks[0].counts[0][0].has_value());
  EXPECT_EQ(CompositeToMarkdown(*report).find("Wilson"), std::string::npos);
}

TEST(Report, SampleCompositeSuiteNamesTheSampleWorld) {
  auto suite = LoadSuite("sample-composite");
  ASSERT_TRUE(suite.ok()) << suite.status().ToString();
  EXPECT_EQ(suite->kind, "composite");
  EXPECT_EQ(suite->title.find("RoboCasa"), std::string::npos) << suite->title;
  EXPECT_EQ(suite->configurations, LoadSuite("composite")->configurations);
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

// Per-episode results on the sample suite's layouts (seeds 0-1 x episodes 0-9 = 20 per task and
// condition): on pick_red_green the baseline succeeds on 2 layouts and Physical Motion on 18
// (the same 2 among them), on open_drawer 10 vs 11 (the same 10 among them); the learned
// instructor does what the baseline does.
std::string PairedCsv() {
  const std::string pick = "pick up the red cube and place it on the green pad", drawer = "open the drawer";
  std::string csv = "task,condition,seed,episode,success\n";
  auto rows = [&](const std::string& task, const std::string& condition, int successes) {
    for (int i = 0; i < 20; ++i)
      csv += "\"" + task + "\"," + condition + "," + std::to_string(i / 10) + "," + std::to_string(i % 10) + "," +
             (i < successes ? "1" : "0") + "\n";
  };
  rows(pick, "baseline", 2);
  rows(pick, "physical_motion", 18);
  rows(pick, "learned_instructor", 2);
  rows(drawer, "baseline", 10);
  rows(drawer, "physical_motion", 11);
  rows(drawer, "learned_instructor", 10);
  return csv;
}

TEST(Report, PairedDifferencesFromBaselineOnTheSameLayouts) {
  auto results = ParseResultsCsv(PairedCsv(), "paired.csv");
  ASSERT_TRUE(results.ok()) << results.status().ToString();
  auto report = BuildReport(*results, BuiltIn("sample"));
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  const ReportBlock& b = report->blocks[0];
  ASSERT_EQ(report->columns.size(), 3u);  // pick_red_green, open_drawer, Avg.
  ASSERT_EQ(b.rows.size(), 3u);
  const ReportRow& pm = b.rows[1];
  ASSERT_EQ(pm.condition, "physical_motion");
  EXPECT_FALSE(b.rows[0].cells[0].paired.has_value());  // the baseline is not compared with itself

  // 18/20 vs 2/20 on the same layouts: 16 discordant pairs, all in favour: detectable. The exact
  // interval: q_lo = 0.025^(1/16), difference in (16/20) (2 q - 1) = [.47, .80].
  ASSERT_TRUE(pm.cells[0].paired.has_value());
  const PairedComparison& clear = *pm.cells[0].paired;
  EXPECT_EQ(clear.pairs, 20);
  EXPECT_EQ(clear.better, 16);
  EXPECT_EQ(clear.worse, 0);
  EXPECT_EQ(clear.difference, Ratio(16, 20));
  EXPECT_NEAR(clear.low, 0.8 * (2 * std::pow(0.025, 1.0 / 16) - 1), 1e-6);
  EXPECT_NEAR(clear.high, 0.8, 1e-6);
  EXPECT_NEAR(clear.p_value, 2 * std::pow(0.5, 16), 1e-9);
  EXPECT_TRUE(clear.Detectable());

  // 11/20 vs 10/20: one discordant pair: the interval [-.0475, .05] covers 0.
  const PairedComparison& none = *pm.cells[1].paired;
  EXPECT_EQ(none.better, 1);
  EXPECT_EQ(none.worse, 0);
  EXPECT_EQ(none.difference, Ratio(1, 20));
  EXPECT_NEAR(none.low, (2 * 0.025 - 1) / 20, 1e-6);
  EXPECT_NEAR(none.high, 0.05, 1e-6);
  EXPECT_NEAR(none.p_value, 1.0, 1e-12);
  EXPECT_FALSE(none.Detectable());

  // Avg. pools the 40 pairs (17 better, 0 worse).
  EXPECT_EQ(pm.cells[2].paired->pairs, 40);
  EXPECT_EQ(pm.cells[2].paired->better, 17);
  EXPECT_TRUE(pm.cells[2].paired->Detectable());
  // The learned instructor does what the baseline does: no discordant pair, no difference.
  const ReportRow& learned = b.rows[2];
  ASSERT_EQ(learned.condition, "learned_instructor");
  EXPECT_EQ(learned.cells[2].paired->better + learned.cells[2].paired->worse, 0);
  EXPECT_FALSE(learned.cells[2].paired->Detectable());
  // The oracle is compared through the rows it took (Physical Motion on both tasks).
  EXPECT_EQ(b.oracle_sources[0], "physical_motion");
  EXPECT_EQ(b.oracle.cells[2].paired->better, 17);

  const std::string md = ReportToMarkdown(*report);
  EXPECT_NE(md.find("exact McNemar"), std::string::npos) << md;
  // Beside every row of Table 1: its Avg. difference, interval and verdict.
  EXPECT_NE(md.find("| Physical Motion | **_.90_** | **_.55_** | **_.73_** | +.43 [+.25, +.43], higher than Baseline |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| w/ learned instructor | .10 | .50 | .30 | +.00 [+.00, +.00], no detectable difference |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| (all) | Physical Motion | +.80 [+.47, +.80] | +.05 [-.05, +.05] n.d. | +.43 [+.25, +.43] |"), std::string::npos) << md;
  EXPECT_NE(md.find("- (all), Physical Motion vs Baseline (Avg.): +.43 [+.25, +.43] over 40 paired episodes (17 better, "
                    "0 worse; p < 0.001): higher than Baseline"),
            std::string::npos)
      << md;
  // A difference whose interval covers 0 is never called an effect.
  EXPECT_EQ(md.find("effect"), std::string::npos) << md;

  const auto j = ReportToJson(*report);
  EXPECT_NE(j["paired_method"].get<std::string>().find("McNemar"), std::string::npos);
  const auto& cell = j["blocks"][0]["rows"][1]["cells"][1]["paired"];
  EXPECT_EQ(cell["verdict"], "no detectable difference");
  EXPECT_EQ(cell["detectable"], false);
  EXPECT_EQ(cell["pairs"], 20);
  EXPECT_EQ(j["blocks"][0]["rows"][1]["cells"][0]["paired"]["verdict"], "higher than Baseline");
  EXPECT_TRUE(j["blocks"][0]["oracle"]["cells"][0].contains("paired"));
}

TEST(Report, PairedMcNemarEdgeCases) {
  PairedComparison none = PairedMcNemar(10, 0, 0);
  EXPECT_EQ(none.difference, Ratio(0, 1));
  EXPECT_FALSE(none.Detectable());
  EXPECT_EQ(none.p_value, 1.0);
  // Symmetric: swapping better and worse mirrors the interval.
  PairedComparison up = PairedMcNemar(30, 9, 2), down = PairedMcNemar(30, 2, 9);
  EXPECT_NEAR(up.low, -down.high, 1e-9);
  EXPECT_NEAR(up.high, -down.low, 1e-9);
  EXPECT_NEAR(up.p_value, down.p_value, 1e-12);
  // 9 vs 2 of 11 discordant: two-sided exact p = 2 P(X <= 2 | 11, 1/2) = 2 * 67/2048.
  EXPECT_NEAR(up.p_value, 2 * 67.0 / 2048, 1e-9);
  EXPECT_EQ(up.Detectable(), up.p_value < 0.05);
  // Rows without seed/episode columns cannot be paired.
  auto results = ParseResultsCsv("task,condition,successes,trials\nT,baseline,2,20\nT,arm_pose,18,20\n", "c.csv");
  ASSERT_TRUE(results.ok());
  auto report = BuildReport(*results, DefaultSuite());
  ASSERT_TRUE(report.ok());
  EXPECT_FALSE(report->blocks[0].rows[1].cells[0].paired.has_value());
  EXPECT_EQ(ReportToMarkdown(*report).find("Paired differences"), std::string::npos);
}

TEST(Report, AColumnWhereEveryContenderTiesIsNotMarked) {
  // T: every row 0/4 (all tie: no marker); U: arm_pose alone best.
  std::string csv = "task,condition,seed,episode,success\n";
  for (const char* c : {"baseline", "physical_motion", "arm_pose", "instructor"})
    for (int e = 0; e < 4; ++e) {
      csv += std::string("T,") + c + ",0," + std::to_string(e) + ",0\n";
      csv += std::string("U,") + c + ",0," + std::to_string(e) + "," + (std::string(c) == "arm_pose" && e < 2 ? "1" : "0") + "\n";
    }
  auto results = ParseResultsCsv(csv, "t.csv");
  ASSERT_TRUE(results.ok()) << results.status().ToString();
  auto report = BuildReport(*results, DefaultSuite());
  ASSERT_TRUE(report.ok());
  for (const auto& r : report->blocks[0].rows) {
    EXPECT_FALSE(r.cells[0].underline || r.cells[0].bold) << r.condition;
    EXPECT_EQ(r.cells[1].underline, r.condition == "arm_pose") << r.condition;
    EXPECT_EQ(r.cells[1].bold, r.condition == "arm_pose") << r.condition;
  }
  // Composite: a metric where every configuration ties is not bold either.
  auto comp = ParseResultsCsv("task,condition,sr,phase1\nT1,ours-fix,0.5,0.75\nT1,baseline-fix,0.5,0.25\n", "c.csv");
  ASSERT_TRUE(comp.ok());
  auto creport = BuildCompositeReport(*comp, BuiltIn("composite"));
  ASSERT_TRUE(creport.ok());
  const CompositeBlock& cb = creport->blocks[0];
  EXPECT_EQ(cb.metrics.back(), "full-task");
  for (bool bold : cb.bold.back()) EXPECT_FALSE(bold);
  EXPECT_TRUE(cb.bold[0][0] != cb.bold[0][1]);
}

TEST(Report, SampleSuiteNamesTasksShortAndKeepsTheLegend) {
  auto results = ParseResultsCsv(PairedCsv(), "paired.csv");
  ASSERT_TRUE(results.ok());
  auto report = BuildReport(*results, BuiltIn("sample"));
  ASSERT_TRUE(report.ok());
  EXPECT_EQ(report->columns[0].header, "pick_red_green");
  EXPECT_EQ(report->columns[0].name, "pick up the red cube and place it on the green pad");
  EXPECT_EQ(report->columns[1].header, "open_drawer");
  const std::string md = ReportToMarkdown(*report);
  EXPECT_NE(md.find("| Condition | pick\\_red\\_green | open\\_drawer | Avg. |"), std::string::npos) << md;
  // The full texts appear once, in the legend, not in the tables' headers.
  EXPECT_NE(md.find("Tasks: `pick_red_green` = pick up the red cube and place it on the green pad; `open_drawer` = "
                    "open the drawer."),
            std::string::npos)
      << md;
  size_t first = md.find("pick up the red cube");
  EXPECT_EQ(md.find("pick up the red cube", first + 1), std::string::npos) << md;
  const auto j = ReportToJson(*report);
  EXPECT_EQ(j["columns"][0]["header"], "pick_red_green");
  EXPECT_EQ(j["legend"][0]["name"], "pick_red_green");
  // Composite suites borrow the sample suite's names (tasks_from).
  auto comp = LoadSuite("sample-composite");
  ASSERT_TRUE(comp.ok()) << comp.status().ToString();
  EXPECT_EQ(TaskLabel(*comp, "open the drawer, then press the button"), "drawer_then_button");
  EXPECT_EQ(TaskLabel(*comp, "open the drawer/Std"), "open_drawer/Std");
  EXPECT_EQ(TaskLabel(*comp, "unknown task"), "unknown task");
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
}  // namespace demian::results
