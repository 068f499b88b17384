#include "store/store.h"

#include <gtest/gtest.h>

#include <set>

#include "testing/testing.h"

namespace demian::store {
namespace {
namespace store_test {

SegmentRow Seg(const std::string& id, int64_t ep, int64_t from, int64_t to) {
  SegmentRow r;
  r.segment.id = id;
  r.segment.episode = ep;
  r.segment.from = from;
  r.segment.to = to;
  r.segment.task = "open the drawer";
  r.segment.label = "open the drawer";
  r.dataset_id = "ds";
  r.dataset_root = "/data/ds";
  return r;
}

AnnotationRow Ann(const std::string& seg, const std::string& aspect, const std::string& status,
                  const std::string& text = "") {
  AnnotationRow a;
  a.segment_id = seg;
  a.aspect = aspect;
  a.status = status;
  a.text = text;
  a.backend = "openai";
  a.model = "m";
  a.prompt_hash = "h-" + aspect;
  a.tokens_in = 700;
  a.tokens_out = 40;
  a.attempts = 1;
  if (status == "failed") a.error = "3 sentences > 2";
  return a;
}

TEST(Store, UpsertNeverDuplicates) {
  testing::TempDir dir("store");
  auto st = Store::Open(dir / "s.duckdb");
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  ASSERT_TRUE(st->PutSegments({Seg("a", 0, 0, 10), Seg("b", 0, 10, 20)}).ok());
  // A batch mixing a stored key (with a new label) and a new one: the insert fails on the first,
  // and the upsert replaces it and adds the second.
  SegmentRow renamed = Seg("a", 0, 0, 10);
  renamed.segment.label = "reach, renamed";
  ASSERT_TRUE(st->PutSegments({renamed, Seg("c", 0, 20, 30)}).ok());
  ASSERT_TRUE(st->PutAnnotations({Ann("a", "arm_pose", "failed")}).ok());
  ASSERT_TRUE(st->PutAnnotations({Ann("a", "arm_pose", "ok", "The gripper is open.")}).ok());
  auto segs = st->Segments();
  auto anns = st->Annotations();
  ASSERT_TRUE(segs.ok() && anns.ok());
  ASSERT_EQ(segs->size(), 3u);
  for (const auto& seg : *segs)
    if (seg.segment.id == "a") EXPECT_EQ(seg.segment.label, "reach, renamed");
  ASSERT_EQ(anns->size(), 1u);
  EXPECT_EQ((*anns)[0].status, "ok");
  EXPECT_EQ((*anns)[0].text, "The gripper is open.");
  EXPECT_EQ((*anns)[0].error, "");
  EXPECT_FALSE((*anns)[0].tokens_cached.has_value());  // unknown stays unknown
}

TEST(Store, OneBatchHoldingAKeyTwiceKeepsItsLastRow) {
  testing::TempDir dir("store");
  auto st = Store::Open(dir / "s.duckdb");
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  SegmentRow renamed = Seg("a", 0, 0, 10);
  renamed.segment.label = "close the drawer";
  ASSERT_TRUE(st->PutSegments({Seg("a", 0, 0, 10), Seg("b", 0, 10, 20), renamed}).ok());
  AnnotationRow cached = Ann("a", "arm_pose", "ok", "The gripper closes.");
  cached.tokens_cached = 512;
  cached.grounding = "consistent";
  ASSERT_TRUE(st->PutAnnotations({Ann("a", "arm_pose", "failed"), Ann("b", "arm_pose", "ok", "It opens."), cached}).ok());
  auto segs = st->Segments();
  auto anns = st->Annotations();
  ASSERT_TRUE(segs.ok() && anns.ok());
  ASSERT_EQ(segs->size(), 2u);
  EXPECT_EQ((*segs)[0].segment.label, "close the drawer");
  ASSERT_EQ(anns->size(), 2u);
  EXPECT_EQ((*anns)[0].segment_id, "a");
  EXPECT_EQ((*anns)[0].status, "ok");
  EXPECT_EQ((*anns)[0].text, "The gripper closes.");
  EXPECT_EQ((*anns)[0].tokens_cached, std::optional<int64_t>(512));
  EXPECT_EQ((*anns)[0].grounding, "consistent");
  EXPECT_EQ((*anns)[1].text, "It opens.");
}

TEST(Store, DoneKeysRespectsPromptHashAndFailures) {
  testing::TempDir dir("store");
  auto st = Store::Open(dir / "s.duckdb");
  ASSERT_TRUE(st.ok());
  ASSERT_TRUE(st->PutAnnotations({Ann("a", "arm_pose", "ok", "x."), Ann("a", "reasoning", "failed"),
                                  Ann("b", "arm_pose", "unavailable")})
                  .ok());
  std::vector<std::pair<std::string, std::string>> hashes = {{"arm_pose", "h-arm_pose"}, {"reasoning", "h-reasoning"}};
  const std::vector<std::string> ids = {"a", "b"};
  auto with_failed = st->DoneKeys("openai", "m", hashes, true, ids);
  ASSERT_TRUE(with_failed.ok()) << with_failed.status().ToString();
  EXPECT_EQ(with_failed->size(), 3u);
  auto without = st->DoneKeys("openai", "m", hashes, false, ids);
  ASSERT_TRUE(without.ok());
  EXPECT_EQ(without->size(), 2u);
  EXPECT_FALSE(without->count({"a", "reasoning"}));
  // A changed prompt (different hash) means nothing is done yet.
  auto changed = st->DoneKeys("openai", "m", {{"arm_pose", "other"}}, true, ids);
  ASSERT_TRUE(changed.ok());
  EXPECT_TRUE(changed->empty());
  auto other_model = st->DoneKeys("openai", "m2", hashes, true, ids);
  ASSERT_TRUE(other_model.ok());
  EXPECT_TRUE(other_model->empty());
}

// The job runner asks block by block: only the given segments' keys come back, asking twice
// (a later block) sees no leftovers of the earlier question, and rows committed between two
// questions (the writer thread, on another connection) are seen by the next one.
TEST(Store, DoneKeysAreRestrictedToTheGivenSegments) {
  testing::TempDir dir("store");
  auto st = Store::Open(dir / "s.duckdb");
  ASSERT_TRUE(st.ok());
  ASSERT_TRUE(st->PutAnnotations({Ann("a", "arm_pose", "ok", "x."), Ann("b", "arm_pose", "ok", "y."),
                                  Ann("c", "arm_pose", "abstained")})
                  .ok());
  auto planner = st->Connect();
  ASSERT_TRUE(planner.ok()) << planner.status().ToString();
  const std::vector<std::pair<std::string, std::string>> hashes = {{"arm_pose", "h-arm_pose"}};
  auto first = planner->DoneKeys("openai", "m", hashes, false, {"b", "z"});
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_EQ(*first, (std::set<std::pair<std::string, std::string>>{{"b", "arm_pose"}}));
  ASSERT_TRUE(st->PutAnnotations({Ann("z", "arm_pose", "ok", "z.")}).ok());
  auto second = planner->DoneKeys("openai", "m", hashes, false, {"c", "z"});
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(*second, (std::set<std::pair<std::string, std::string>>{{"c", "arm_pose"}, {"z", "arm_pose"}}));
  auto none = planner->DoneKeys("openai", "m", hashes, false, {});
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
  // The probe table is the connection's own: nothing of it reaches the store file.
  auto tables = st->connection().Query("SELECT count(*) FROM duckdb_tables() WHERE NOT temporary");
  ASSERT_TRUE(tables.ok());
  EXPECT_EQ(tables->Int(0, 0), 3);  // meta, segments, annotations
}

TEST(Store, MergeCombinesShards) {
  testing::TempDir dir("store");
  {
    auto a = Store::Open(dir / "a.duckdb");
    auto b = Store::Open(dir / "b.duckdb");
    ASSERT_TRUE(a.ok() && b.ok());
    ASSERT_TRUE(a->PutSegments({Seg("s1", 0, 0, 5)}).ok());
    ASSERT_TRUE(a->PutAnnotations({Ann("s1", "arm_pose", "ok", "A.")}).ok());
    ASSERT_TRUE(b->PutSegments({Seg("s2", 1, 0, 5)}).ok());
    ASSERT_TRUE(b->PutAnnotations({Ann("s2", "arm_pose", "ok", "B."), Ann("s2", "reasoning", "ok", "C.")}).ok());
  }
  auto m = Store::Open(dir / "m.duckdb");
  ASSERT_TRUE(m.ok());
  ASSERT_TRUE(m->MergeFrom(dir / "a.duckdb").ok());
  ASSERT_TRUE(m->MergeFrom(dir / "b.duckdb").ok());
  ASSERT_TRUE(m->MergeFrom(dir / "b.duckdb").ok());  // idempotent
  EXPECT_EQ(m->Segments()->size(), 2u);
  EXPECT_EQ(m->Annotations()->size(), 3u);
  auto missing = m->MergeFrom(dir / "nope.duckdb");
  EXPECT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find("nope.duckdb"), std::string::npos);
}

TEST(Store, RejectsNonStoreFiles) {
  testing::TempDir dir("store");
  testing::WriteFile(dir / "junk.duckdb", "this is not a database");
  auto st = Store::Open(dir / "junk.duckdb");
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.status().message().find("junk.duckdb"), std::string::npos);
  auto nodir = Store::Open(dir / "no/such/dir/s.duckdb");
  ASSERT_FALSE(nodir.ok());
  EXPECT_NE(nodir.status().message().find("no/such/dir"), std::string::npos);
}

}  // namespace store_test
}  // namespace
}  // namespace demian::store
