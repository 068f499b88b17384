// merge_test.cc — MergeStores: per-shard counts, and the refusal of stores of different
// datasets, backends/models or prompt versions unless allow_mixed.
#include "store/merge.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "store/store.h"
#include "testing/testing.h"

namespace demian::store {
namespace {
namespace merge_test {

struct Shard {
  std::string dataset = "ds";
  std::string backend = "openai";
  std::string model = "m";
  std::string motion_hash = "h-motion";
  std::vector<std::string> segment_ids;
  std::string failed_id;  // one segment whose physical_motion failed
};

std::string WriteShard(const testing::TempDir& dir, const std::string& name, const Shard& s) {
  std::string path = dir / name;
  auto st = Store::Open(path);
  EXPECT_TRUE(st.ok()) << st.status().ToString();
  std::vector<SegmentRow> segs;
  std::vector<AnnotationRow> anns;
  for (const auto& id : s.segment_ids) {
    SegmentRow r;
    r.segment.id = id;
    r.segment.episode = 0;
    r.dataset_id = s.dataset;
    r.dataset_root = "/data/" + s.dataset;
    segs.push_back(r);
    for (const char* aspect : {"physical_motion", "arm_pose"}) {
      AnnotationRow a;
      a.segment_id = id;
      a.aspect = aspect;
      a.status = (id == s.failed_id && a.aspect == "physical_motion") ? "failed" : "ok";
      a.text = a.status == "ok" ? "The gripper closes." : "";
      a.backend = s.backend;
      a.model = s.model;
      a.prompt_hash = a.aspect == "physical_motion" ? s.motion_hash : "h-pose";
      anns.push_back(a);
    }
  }
  EXPECT_TRUE(st->PutSegments(segs).ok());
  EXPECT_TRUE(st->PutAnnotations(anns).ok());
  return path;
}

TEST(Merge, ReportsPerShardCountsAndTotals) {
  testing::TempDir dir("merge");
  auto a = WriteShard(dir, "a.duckdb", {.segment_ids = {"s1", "s2"}, .failed_id = "s2"});
  auto b = WriteShard(dir, "b.duckdb", {.segment_ids = {"s3"}});
  auto empty = dir / "empty.duckdb";
  ASSERT_TRUE(Store::Open(empty).ok());  // an empty shard agrees with anything
  auto r = MergeStores(dir / "out.duckdb", {a, b, empty});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->inputs.size(), 3u);
  EXPECT_EQ(r->inputs[0].segments, 2);
  EXPECT_EQ(r->inputs[0].annotations, 4);
  EXPECT_EQ(r->inputs[0].by_status.at("ok"), 3);
  EXPECT_EQ(r->inputs[0].by_status.at("failed"), 1);
  EXPECT_EQ(r->inputs[1].segments, 1);
  EXPECT_EQ(r->inputs[2].segments, 0);
  EXPECT_EQ(r->segments, 3);
  EXPECT_EQ(r->annotations, 6);
  EXPECT_EQ(r->overlapping_segments, 0);
  auto j = nlohmann::json::parse(MergeReportJson(*r));
  EXPECT_EQ(j["inputs"][1]["annotations"].get<int64_t>(), 2);
  EXPECT_EQ(j["annotations"].get<int64_t>(), 6);

  // Merging a shard again (a resubmitted task's store) adds nothing and says so.
  auto again = MergeStores(dir / "out.duckdb", {b});
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->segments, 3);
  EXPECT_EQ(again->overlapping_segments, 1);
  EXPECT_EQ(again->overlapping_annotations, 2);
}

TEST(Merge, RefusesDifferentDatasetsBackendsOrPromptsUnlessAllowed) {
  testing::TempDir dir("merge");
  auto base = WriteShard(dir, "base.duckdb", {.segment_ids = {"s1"}});
  struct Case {
    std::string name;
    Shard shard;
    std::string expect;  // in the message
  } cases[] = {
      {"dataset", {.dataset = "other", .segment_ids = {"s2"}}, "different datasets"},
      {"backend", {.backend = "kinematic", .segment_ids = {"s2"}}, "different backends"},
      {"model", {.model = "m2", .segment_ids = {"s2"}}, "different backends/models"},
      {"prompt", {.motion_hash = "h-motion-v2", .segment_ids = {"s2"}}, "physical_motion"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    auto other = WriteShard(dir, c.name + ".duckdb", c.shard);
    const std::string out = dir / (c.name + "-out.duckdb");
    auto r = MergeStores(out, {base, other});
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find(c.expect), std::string::npos) << r.status().message();
    EXPECT_NE(r.status().message().find("--allow-mixed"), std::string::npos);
    EXPECT_FALSE(std::filesystem::exists(out)) << "nothing is written when refused";
    // An output store already holding the base run refuses the other one too.
    const std::string out2 = dir / (c.name + "-out2.duckdb");
    ASSERT_TRUE(MergeStores(out2, {base}).ok());
    EXPECT_FALSE(MergeStores(out2, {other}).ok());
    auto mixed = MergeStores(out, {base, other}, {.allow_mixed = true});
    ASSERT_TRUE(mixed.ok()) << mixed.status().ToString();
    EXPECT_EQ(mixed->segments, 2);
    EXPECT_EQ(mixed->annotations, 4);
  }
}

TEST(Merge, BadInputsAreErrorsNotCrashes) {
  testing::TempDir dir("merge");
  auto a = WriteShard(dir, "a.duckdb", {.segment_ids = {"s1"}});
  auto missing = MergeStores(dir / "out.duckdb", {a, dir / "nope.duckdb"});
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  testing::WriteFile(dir / "junk.duckdb", "not a database at all");
  auto junk = MergeStores(dir / "out.duckdb", {a, dir / "junk.duckdb"});
  ASSERT_FALSE(junk.ok());
  EXPECT_FALSE(MergeStores(a, {a}).ok()) << "the output cannot be an input";
  EXPECT_FALSE(MergeStores(dir / "out.duckdb", {}).ok());
}

}  // namespace merge_test
}  // namespace
}  // namespace demian::store
