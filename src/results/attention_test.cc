#include "results/attention.h"

#include <gtest/gtest.h>

#include "testing/testing.h"

namespace demian::results {
namespace {
namespace attention_test {

// Two prefix image tokens, the state, <bos> + two task words, two annotation words; one layer,
// two heads. The second episode has no attention (the policy sent none).
const char* kFile = R"({"attention_at": 8, "policy": "ws://127.0.0.1:1", "episodes": [
 {"task": "open the drawer", "task_name": "open_drawer", "condition": "physical_motion", "seed": 0, "episode": 0,
  "success": true, "step": 8, "prompt": "open the drawer pull outward",
  "attention": {"tokens": ["front#0", "front#1", "state", "<bos>", "open", "drawer", "pull", "outward"],
                "kinds": ["image", "image", "state", "task", "task", "task", "annotation", "annotation"],
                "layers": 1, "heads": 2,
                "mean": [0.1, 0.1, 0.1, 0.3, 0.05, 0.05, 0.2, 0.1],
                "per_head": [[[0.1, 0.1, 0.1, 0.4, 0.0, 0.0, 0.2, 0.1], [0.1, 0.1, 0.1, 0.2, 0.1, 0.1, 0.2, 0.1]]]}},
 {"task": "open the drawer", "task_name": "open_drawer", "condition": "physical_motion", "seed": 0, "episode": 1,
  "success": false, "step": null, "prompt": null, "attention": null}]})";

TEST(Attention, LoadsPanelsAndDrawsTheirPromptTokens) {
  testing::TempDir dir("attn");
  testing::WriteFile(dir / "attention-pc-physical_motion.attention.json", kFile);
  auto panels = LoadAttention(dir / "attention-pc-physical_motion.attention.json");
  ASSERT_TRUE(panels.ok()) << panels.status().ToString();
  ASSERT_EQ(panels->size(), 1u) << "the episode without attention is skipped";
  const AttentionPanel& p = (*panels)[0];
  EXPECT_EQ(p.label, "attention-pc-physical_motion");
  EXPECT_EQ(p.step, 8);
  EXPECT_EQ(p.per_head.size(), 16u);
  EXPECT_NEAR(p.Share("image"), 0.2, 1e-9);
  EXPECT_NEAR(p.Share("task"), 0.4, 1e-9);
  EXPECT_NEAR(p.Share("annotation"), 0.3, 1e-9);

  const std::string svg = AttentionSvg(*panels);
  EXPECT_EQ(svg.rfind("<?xml", 0), 0u);
  EXPECT_NE(svg.find("&lt;bos&gt;"), std::string::npos);
  EXPECT_NE(svg.find(">outward</text>"), std::string::npos);
  EXPECT_EQ(svg.find(">front#0</text>"), std::string::npos) << "image tokens are a share, not bars";
  size_t bars = 0;
  for (size_t at = svg.find("class=\"bar "); at != std::string::npos; at = svg.find("class=\"bar ", at + 1)) ++bars;
  EXPECT_EQ(bars, 5u);  // <bos>, open, drawer, pull, outward
  EXPECT_NE(svg.find("image tokens: 20.0%"), std::string::npos);

  const std::string md = AttentionMarkdown(*panels);
  EXPECT_NE(md.find("`<bos>` 0.300, `pull` 0.200"), std::string::npos) << md;
}

TEST(Attention, FilesWithoutAttentionOrWithBadSizesAreRefused) {
  testing::TempDir dir("attn-bad");
  testing::WriteFile(dir / "none.attention.json",
                     R"({"episodes": [{"task": "t", "condition": "baseline", "seed": 0, "episode": 0, "attention": null}]})");
  auto none = LoadAttention(dir / "none.attention.json");
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("no episode carries attention"), std::string::npos);

  testing::WriteFile(dir / "bad.attention.json", R"({"episodes": [{"task": "t", "condition": "baseline", "seed": 0,
    "episode": 0, "attention": {"tokens": ["a", "b"], "kinds": ["task"], "layers": 1, "heads": 1, "mean": [0.5, 0.5],
    "per_head": [[[0.5, 0.5]]]}}]})");
  auto bad = LoadAttention(dir / "bad.attention.json");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("sizes disagree"), std::string::npos);

  testing::WriteFile(dir / "results.csv", "task,condition,success\n");
  EXPECT_FALSE(LoadAttention(dir / "results.csv").ok());
  EXPECT_FALSE(LoadAttention(dir / "missing.json").ok());
}

}  // namespace attention_test
}  // namespace
}  // namespace demian::results
