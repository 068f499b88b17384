// The seed's Figure 3 analysis end to end: Policy::Infer's attention dump (shape, labels, each
// layer's and head's row sums to 1 over the prefix tokens), and the same dump travelling over the
// openpi protocol from `demian policy` to `demian eval --attention-at` and into `demian report
// --attention`. Tiny model, a few steps, one short episode.
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <numeric>

#include <nlohmann/json.hpp>

#include "learn/policy.h"
#include "learn/train.h"
#include "testing/testing.h"

namespace demian::learn {
namespace {
namespace attention_test {

using demian::testing::RunDemian;
using demian::testing::TempDir;

// testing::MixedSampleDataset -> a 3-step tiny policy, once per test process.
const std::string& TinyCheckpoint() {
  static std::unique_ptr<TempDir> dir;
  static std::string path;
  if (!dir) {
    dir = std::make_unique<TempDir>("attention");
    TrainOptions o;
    o.dataset = demian::testing::MixedSampleDataset();
    o.out = *dir / "ckpt";
    o.steps = 3;
    o.batch = 4;
    o.warmup = 1;
    o.threads = 1;
    o.model.image_size = 16;
    o.model.image_grid = 2;
    o.model.keypoints = 4;  // the default merged grid gives 4 image tokens per camera (2x2)
    o.model.width = 32;
    o.model.heads = 2;
    o.model.layers = 2;
    o.model.task_tokens = 8;
    o.model.caption_tokens = 24;
    o.model.euler_steps = 2;
    auto s = Train(o);
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    path = o.out;
  }
  return path;
}

TEST(AttentionTest, InferDumpsLabelledRowsThatSumToOnePerHead) {
  auto policy = Policy::Load(TinyCheckpoint(), PolicyOptions{1, 0});
  ASSERT_TRUE(policy.ok()) << policy.status().ToString();
  Observation obs;
  for (int k = 0; k < 2; ++k) {
    Image im;
    im.width = im.height = 32;
    im.rgb.assign(32 * 32 * 3, static_cast<uint8_t>(60 + 40 * k));
    obs.images.push_back(im);
  }
  obs.state = {0.4f, 0.0f, 0.2f, 1.0f};
  obs.prompt = "open the drawer the gripper moves forward";
  auto out = (*policy)->Infer(obs, true);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  ASSERT_TRUE(out->has_attention);
  const AttentionMap& a = out->attention;
  EXPECT_EQ(a.layers, 2);
  EXPECT_EQ(a.heads, 2);
  const size_t n = a.tokens.size();
  ASSERT_EQ(a.kinds.size(), n);
  ASSERT_EQ(a.mean.size(), n);
  ASSERT_EQ(a.per_head.size(), 2u * 2u * n);
  // 2 cameras x 4 image tokens (the merged 2x2 grid), the state, <bos> + "open the drawer", then annotation words.
  ASSERT_GE(n, 9u + 3u);
  EXPECT_EQ(a.tokens[0], "front#0");
  EXPECT_EQ(a.tokens[7], "wrist#3");
  for (size_t i = 0; i < 8; ++i) EXPECT_EQ(a.kinds[i], "image") << i;
  EXPECT_EQ(a.tokens[8], "state");
  EXPECT_EQ(a.kinds[8], "state");
  EXPECT_EQ(a.tokens[9], "<bos>");
  EXPECT_EQ(a.kinds[9], "task");
  EXPECT_EQ(a.tokens[10], "open");
  EXPECT_EQ(a.tokens[12], "drawer");
  EXPECT_EQ(a.kinds[12], "task");
  size_t annotation = 0;
  for (const auto& k : a.kinds) annotation += k == "annotation";
  EXPECT_GT(annotation, 0u) << "the words after the task are annotation tokens";
  for (int row = 0; row < a.layers * a.heads; ++row) {
    const double sum = std::accumulate(a.per_head.begin() + row * n, a.per_head.begin() + (row + 1) * n, 0.0);
    EXPECT_NEAR(sum, 1.0, 1e-4) << "layer " << row / a.heads << " head " << row % a.heads;
  }
  EXPECT_NEAR(std::accumulate(a.mean.begin(), a.mean.end(), 0.0), 1.0, 1e-4);
  // Asking for attention does not change the actions.
  auto plain = (*policy)->Infer(obs, false);
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain->has_attention);
  EXPECT_EQ(plain->actions, out->actions);
}

TEST(AttentionTest, TravelsFromDemianPolicyToEvalAndReport) {
  TempDir dir("attention-cli");
  demian::testing::Background server({demian::testing::DemianBin(), "policy", "--checkpoint", TinyCheckpoint(),
                                      "--listen", "127.0.0.1:0", "--threads", "1"});
  auto ready = nlohmann::json::parse(server.ReadLine(60000), nullptr, false);
  ASSERT_TRUE(ready.is_object());
  const std::string url = "ws://127.0.0.1:" + std::to_string(ready.value("port", 0));
  auto r = RunDemian({"eval", "--policy", url, "--condition", "fixed:physical_motion", "--tasks", "open_drawer",
                      "--seeds", "1", "--episodes", "1", "--step-limit", "16", "--attention-at", "5", "--size",
                      "32x32", "--jobs", "1", "--out", dir / "a.csv"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto summary = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_TRUE(summary.is_object()) << r.out;
  EXPECT_EQ(summary.value("attention", ""), dir / "a.attention.json");
  auto j = nlohmann::json::parse(demian::testing::ReadFile(dir / "a.attention.json"), nullptr, false);
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["attention_at"], 5);
  ASSERT_EQ(j["episodes"].size(), 1u);
  const auto& e = j["episodes"][0];
  EXPECT_EQ(e["step"], 8) << "the first request at or after step 5 is the one at step 8";
  EXPECT_EQ(e["condition"], "physical_motion");
  const auto& a = e["attention"];
  ASSERT_TRUE(a.is_object()) << e.dump();
  const size_t n = a["tokens"].size();
  EXPECT_EQ(a["mean"].size(), n);
  ASSERT_EQ(a["per_head"].size(), 2u);
  ASSERT_EQ(a["per_head"][0].size(), 2u);
  for (const auto& layer : a["per_head"])
    for (const auto& head : layer) {
      ASSERT_EQ(head.size(), n);
      double sum = 0;
      for (double v : head) sum += v;
      EXPECT_NEAR(sum, 1.0, 1e-4);
    }
  bool has_annotation = false;
  for (const auto& k : a["kinds"]) has_annotation |= k == "annotation";
  EXPECT_TRUE(has_annotation) << "the fixed-aspect prompt carries annotation words";

  r = RunDemian({"report", "--attention", dir / "a.attention.json", "--svg", dir / "svg"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("| a | physical_motion | open the drawer s0 e0 | 8 |"), std::string::npos) << r.out;
  const std::string svg = demian::testing::ReadFile(dir / "svg/attention.svg");
  EXPECT_NE(svg.find("&lt;bos&gt;"), std::string::npos);
  EXPECT_EQ(server.Stop(15), 0);
}

}  // namespace attention_test
}  // namespace
}  // namespace demian::learn
