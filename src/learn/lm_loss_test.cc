// The seed's annotation LM loss on toy inputs, against values computed by hand, and the model's
// blockwise attention: the prefix never depends on the action tokens.
#include <gtest/gtest.h>

#include <cmath>

#include "learn/nn.h"
#include "learn/vocab.h"

namespace demian::learn {
namespace {
namespace lm_loss_test {

// log softmax(W h)[target] for E = 2, by hand.
double LogProb(const double W[][2], int vocab, const double h[2], int target) {
  double logits[8], mx = -1e30;
  for (int v = 0; v < vocab; ++v) {
    logits[v] = W[v][0] * h[0] + W[v][1] * h[1];
    mx = std::max(mx, logits[v]);
  }
  double z = 0;
  for (int v = 0; v < vocab; ++v) z += std::exp(logits[v] - mx);
  return logits[target] - mx - std::log(z);
}

TEST(CaptionLmLossTest, EqualsTheHandComputedValue) {
  // V = 6 (ids 0..3 reserved, words 4 and 5), E = 2.
  const double W[6][2] = {{0.0, 0.0}, {0.1, -0.2}, {0.3, 0.1}, {-0.1, 0.4}, {1.0, 0.5}, {-0.5, 2.0}};
  // Row 0: caption (4, 5, 4, <pad>) -> targets at i = 1, 2 (c2 = 5, c3 = 4); i = 3 is masked.
  // Row 1: caption (5, 4, <pad>, <pad>) -> target at i = 1 only (c2 = 4).
  const double h[2][4][2] = {{{0.2, 0.7}, {1.5, -0.3}, {9.0, 9.0}, {0.0, 0.0}},
                             {{-1.0, 0.4}, {5.0, 5.0}, {0.0, 0.0}, {0.0, 0.0}}};
  const double expected =
      -(LogProb(W, 6, h[0][0], 5) + LogProb(W, 6, h[0][1], 4) + LogProb(W, 6, h[1][0], 4)) / 3.0;

  auto Wt = torch::empty({6, 2}, torch::kFloat64);
  auto ht = torch::empty({2, 4, 2}, torch::kFloat64);
  for (int v = 0; v < 6; ++v)
    for (int e = 0; e < 2; ++e) Wt[v][e] = W[v][e];
  for (int b = 0; b < 2; ++b)
    for (int i = 0; i < 4; ++i)
      for (int e = 0; e < 2; ++e) ht[b][i][e] = h[b][i][e];
  auto caption = torch::tensor({4, 5, 4, 0, 5, 4, 0, 0}, torch::kInt64).view({2, 4});
  double got = CaptionLmLoss(ht, Wt, caption).item<double>();
  EXPECT_NEAR(got, expected, 1e-12);

  // No annotation with two tokens: the loss is 0.
  auto lone = torch::tensor({4, 0, 0, 0, 0, 0, 0, 0}, torch::kInt64).view({2, 4});
  EXPECT_EQ(CaptionLmLoss(ht, Wt, lone).item<double>(), 0.0);
}

// A merged grid keeps where inside its block a thing is; the pooled grid of the same token count
// averages it away. One token per image (grid 1): a bright square moved by 32 px (4 cells of the
// S/8 map, exactly) leaves the global average pool unchanged but not the merged token.
TEST(ImageEncoderTest, MergedGridKeepsThePositionInsideTheBlock) {
  torch::manual_seed(0);
  auto images = torch::full({2, 64, 64, 3}, 60, torch::kUInt8);
  images.index_put_({0, torch::indexing::Slice(10, 14), torch::indexing::Slice(10, 14)}, 250);
  images.index_put_({1, torch::indexing::Slice(42, 46), torch::indexing::Slice(42, 46)}, 250);
  torch::NoGradGuard no_grad;
  ImageEncoder pooled(ImageEncoderOptions{64, 1, 16, 0, false});
  ImageEncoder merged(ImageEncoderOptions{64, 1, 16, 0, true});
  auto p = pooled->forward(images), m = merged->forward(images);
  ASSERT_EQ(p.sizes(), (std::vector<int64_t>{2, 1, 16}));
  ASSERT_EQ(m.sizes(), (std::vector<int64_t>{2, 1, 16}));
  EXPECT_LT((p[0] - p[1]).abs().max().item<double>(), 1e-5);
  EXPECT_GT((m[0] - m[1]).abs().max().item<double>(), 1e-3);
  // The merged model's config asks for it, and a grid too fine to merge is refused.
  ModelConfig c;
  c.vocab_size = 8;
  c.encoder = ModelConfig::kMergedGrid;
  c.image_grid = 4;
  EXPECT_TRUE(c.Validate().ok());
  EXPECT_EQ(c.image_tokens(), 16);
  c.image_grid = 9;  // the pooled map (2 x 9) would be finer than a quarter of the image
  EXPECT_FALSE(c.Validate().ok());
}

TEST(VlaTest, PrefixIgnoresActionsAndTheHeadIsTied) {
  torch::manual_seed(0);
  ModelConfig c;
  c.image_size = 16;
  c.image_grid = 2;
  c.cameras = 2;
  c.state_dim = 3;
  c.action_dim = 2;
  c.vocab_size = 10;
  c.task_tokens = 4;
  c.caption_tokens = 6;
  c.width = 16;
  c.heads = 2;
  c.layers = 2;
  c.horizon = 4;
  c.euler_steps = 3;
  c.expert_width = 16;
  Vla model(c);
  model->eval();
  torch::NoGradGuard no_grad;
  Batch b;
  b.images = torch::randint(0, 255, {2, 2, 16, 16, 3}).to(torch::kUInt8);
  b.state = torch::randn({2, 3});
  b.task = torch::tensor({2, 4, 5, 0, 0, 2, 6, 0, 0, 0}, torch::kInt64).view({2, 5});
  b.caption = torch::tensor({7, 8, 9, 0, 0, 0, 0, 0, 0, 0, 0, 0}, torch::kInt64).view({2, 6});
  Prefix p = model->EncodePrefix(b);
  // Trailing padding is dropped: 3 of the 5 task columns and 3 of the 6 annotation columns hold a
  // word in some row.
  EXPECT_EQ(p.hidden.size(1), 2 * 4 + 1 + 3 + 3);
  EXPECT_EQ(p.caption_offset, 2 * 4 + 1 + 3);
  EXPECT_EQ(p.caption_length, 3);
  std::vector<torch::Tensor> attention;
  auto x = torch::randn({2, 4, 2});
  auto v1 = model->Velocity(p, x, torch::full({2}, 0.5), &attention);
  ASSERT_EQ(attention.size(), 2u);
  // Padding keys get no attention; each query's probabilities sum to 1.
  auto probs = attention[0];
  EXPECT_NEAR(probs[1].slice(2, p.caption_offset, p.caption_offset + 3).sum().item<double>(), 0.0, 1e-6);
  EXPECT_NEAR(probs.sum(-1).mean().item<double>(), 1.0, 1e-5);
  // Another noisy chunk changes the velocity but not the prefix.
  Prefix p2 = model->EncodePrefix(b);
  EXPECT_TRUE(torch::allclose(p.hidden, p2.hidden));
  auto v2 = model->Velocity(p2, x + 1.0, torch::full({2}, 0.5));
  EXPECT_FALSE(torch::allclose(v1, v2));
  // Rows are independent: another caption in row 1 leaves row 0 alone.
  Batch b2 = b;
  b2.caption = b.caption.clone();
  b2.caption[1][0] = 9;
  EXPECT_TRUE(torch::allclose(p.hidden[0], model->EncodePrefix(b2).hidden[0]));
  EXPECT_EQ(model->embedding_weight().size(0), 10);
  // Dropping the padding changes no output. Row 1 alone (a shorter prefix still) gives the same
  // velocity as beside row 0; and so does a batch whose row 0 fills the last task and annotation
  // columns, where nothing is dropped.
  Batch one;
  one.images = b.images.slice(0, 1, 2);
  one.state = b.state.slice(0, 1, 2);
  one.task = b.task.slice(0, 1, 2);
  one.caption = b.caption.slice(0, 1, 2);
  Prefix alone = model->EncodePrefix(one);
  EXPECT_EQ(alone.hidden.size(1), 2 * 4 + 1 + 2 + 1);
  EXPECT_TRUE(torch::allclose(model->Velocity(alone, x.slice(0, 1, 2), torch::full({1}, 0.5)), v1.slice(0, 1, 2), 1e-5, 1e-6));
  Batch full = b;
  full.task = b.task.clone();
  full.task[0][4] = 3;
  full.caption = b.caption.clone();
  full.caption[0][5] = 3;
  Prefix untrimmed = model->EncodePrefix(full);
  EXPECT_EQ(untrimmed.hidden.size(1), c.prefix_length());
  EXPECT_TRUE(torch::allclose(model->Velocity(untrimmed, x, torch::full({2}, 0.5)).slice(0, 1, 2), v1.slice(0, 1, 2), 1e-5, 1e-6));
}

}  // namespace lm_loss_test
}  // namespace
}  // namespace demian::learn
