#include "results/frontier.h"

#include <gtest/gtest.h>

#include <cmath>

#include "store/store.h"
#include "testing/testing.h"

namespace demian::results {
namespace {
namespace frontier_test {

Curves MustParse(const std::string& csv) {
  auto c = ParseCurvesCsv(csv, "curves.csv");
  EXPECT_TRUE(c.ok()) << c.status().ToString();
  return c.ok() ? *c : Curves();
}

TEST(Frontier, ReproducesTheSeedsSavingStatement) {
  // Shaped after RQ4: the baseline first reaches its best (.40) at 2.1e20 FLOPs; the annotated
  // run reaches .40 after 3e19 training FLOPs plus 5e19 annotation FLOPs (one aspect over 1M
  // clips, the paper's cost model) = 8e19: "~62% less compute, saving ~1.3e20 FLOPs".
  auto curves = LoadCurves(testing::SourceDir() + "/tests/data/results/frontier_molmobot_like.csv");
  ASSERT_TRUE(curves.ok()) << curves.status().ToString();
  FrontierOptions o;
  o.annotation_flops = 5e19;
  auto r = ComputeFrontier(*curves, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_DOUBLE_EQ(r->baseline_best, 0.40);
  EXPECT_DOUBLE_EQ(r->baseline_best_flops, 2.1e20);  // first point at the best, not the later 3e20
  ASSERT_TRUE(r->matched);
  EXPECT_NEAR(r->match_flops, 8e19, 1e6);
  EXPECT_NEAR(r->saving_flops, 1.3e20, 1e6);
  EXPECT_NEAR(r->saving_percent, 61.9, 0.05);
  EXPECT_EQ(FrontierSummary(*r),
            "demian vs baseline: baseline best 0.40 at 2.1e+20 FLOPs; the annotated run matches it at 8.0e+19 FLOPs "
            "incl. 5.0e+19 annotation FLOPs: 62% less compute, saving 1.3e+20 FLOPs");
  EXPECT_NEAR(r->annotated.points[0].flops, 6e19, 1e6);  // charged
}

TEST(Frontier, InterpolatesInLogFlops) {
  Curves c = MustParse("condition,training_flops,success\nbaseline,1e20,0.4\nours,1e19,0.3\nours,1e20,0.5\n");
  auto r = ComputeFrontier(c, {});
  ASSERT_TRUE(r.ok());
  ASSERT_TRUE(r->matched);
  // Halfway in success between 1e19 and 1e20 is halfway in log10: 10^19.5.
  EXPECT_NEAR(r->match_flops / std::pow(10.0, 19.5), 1.0, 1e-12);
  EXPECT_NEAR(r->saving_percent, 100.0 * (1 - std::pow(10.0, -0.5)), 1e-9);
}

TEST(Frontier, ChargingCanRemoveTheSavingOrTheMatch) {
  Curves c = MustParse("condition,training_flops,success\nbaseline,1e20,0.4\nours,5e19,0.45\n");
  FrontierOptions o;
  o.annotation_flops = 1e20;
  auto r = ComputeFrontier(c, o);
  ASSERT_TRUE(r.ok());
  ASSERT_TRUE(r->matched);
  EXPECT_NEAR(r->match_flops, 1.5e20, 1e6);  // first point already above: no extrapolation
  EXPECT_LT(r->saving_flops, 0);
  EXPECT_NE(FrontierSummary(*r).find("more compute"), std::string::npos);

  Curves never = MustParse("condition,training_flops,success\nbaseline,1e20,0.4\nours,1e19,0.1\nours,1e21,0.3\n");
  auto n = ComputeFrontier(never, {});
  ASSERT_TRUE(n.ok());
  EXPECT_FALSE(n->matched);
  EXPECT_NE(FrontierSummary(*n).find("never reaches"), std::string::npos);
}

TEST(Frontier, Errors) {
  EXPECT_FALSE(ParseCurvesCsv("condition,training_flops,success\nbaseline,-1,0.4\n", "c.csv").ok());
  EXPECT_FALSE(ParseCurvesCsv("condition,training_flops,success\nbaseline,1e20,1.4\n", "c.csv").ok());
  EXPECT_FALSE(ParseCurvesCsv("condition,training_flops,success\nbaseline,1e20,0.4\nbaseline,1e20,0.5\n", "c.csv").ok());
  auto missing = ParseCurvesCsv("condition,flops\nbaseline,1e20\n", "c.csv");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("c.csv:2"), std::string::npos);
  Curves three = MustParse("condition,training_flops,success\nbaseline,1e20,0.4\na,1e20,0.4\nb,1e20,0.4\n");
  auto r = ComputeFrontier(three, {});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("--annotated"), std::string::npos);
  FrontierOptions pick;
  pick.annotated = "b";
  EXPECT_TRUE(ComputeFrontier(three, pick).ok());
  Curves nobase = MustParse("condition,training_flops,success\na,1e20,0.4\n");
  EXPECT_FALSE(ComputeFrontier(nobase, {}).ok());
}

TEST(Frontier, CostModel) {
  // The paper's preset: 2 * 3e9 * (8200 + 150) = 5.01e13 FLOPs per call.
  EXPECT_DOUBLE_EQ(CallFlops(3e9, 8200, 150), 5.01e13);
}

TEST(Frontier, MeasuresAnnotationFlopsFromAStore) {
  testing::TempDir dir;
  std::string store = dir / "store.duckdb";
  {
    auto st = store::Store::Open(store);
    ASSERT_TRUE(st.ok()) << st.status().ToString();
    std::vector<store::AnnotationRow> rows;
    for (int i = 0; i < 1000; ++i) {
      store::AnnotationRow a;
      a.segment_id = "s" + std::to_string(i);
      a.aspect = "reasoning";
      a.status = "ok";
      a.model = "Qwen/Qwen3-VL-30B-A3B-Instruct";
      a.tokens_in = 8200;
      a.tokens_out = 150;
      rows.push_back(a);
    }
    store::AnnotationRow k;
    k.segment_id = "k";
    k.aspect = "arm_pose";
    k.status = "ok";
    k.model = "kinematic-v1";
    rows.push_back(k);
    ASSERT_TRUE(st->PutAnnotations(rows).ok());
  }
  testing::WriteFile(dir / "models.json",
                     R"({"models": {"qwen3-vl-30b-a3b": {"aliases": ["Qwen/Qwen3-VL-30B-A3B-Instruct"], "active_params": 3e9}}})");
  auto f = AnnotationFlopsFromStore(store, dir / "models.json");
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_DOUBLE_EQ(f->flops, 1000 * 5.01e13);
  ASSERT_EQ(f->models.size(), 1u);
  EXPECT_EQ(f->models[0].calls, 1000);

  testing::WriteFile(dir / "other.json", R"({"models": {"x": {"active_params": 1e9}}})");
  auto unknown = AnnotationFlopsFromStore(store, dir / "other.json");
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.status().message().find("Qwen/Qwen3-VL-30B-A3B-Instruct"), std::string::npos);
  EXPECT_EQ(AnnotationFlopsFromStore(dir / "none.duckdb", dir / "models.json").status().code(), StatusCode::kNotFound);
}

}  // namespace frontier_test
}  // namespace
}  // namespace demian::results
