// The recipe's options (docs/learn.md "The recipe"): relative action targets, the previous
// request's state, random-shift augmentation, the merged image grid. What each one promises
// a user: the training targets are what the header says, augmentation is a pure function of
// (seed, step), the options are in config.json, older checkpoints keep their model, and the
// policy server hands the previous request's state to a model with history.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "learn/demos.h"
#include "learn/nn.h"
#include "learn/policy.h"
#include "learn/policy_server.h"
#include "learn/train.h"
#include "serve/openpi_client.h"
#include "serve/openpi_codec.h"
#include "testing/testing.h"

namespace demian::learn {
namespace {
namespace recipe_test {

namespace fs = std::filesystem;
using demian::testing::MixedSampleDataset;
using demian::testing::TempDir;

TEST(RecipeTest, RelativeDimsComeFromTheFeatureNames) {
  // The sample world: eef.x/y/z against target.x/y/z, then the gripper.
  EXPECT_EQ(RelativeActionDims({"eef.x", "eef.y", "eef.z", "gripper.opening"},
                               {"target.x", "target.y", "target.z", "gripper.command"}),
            3);
  // LeRobot arms name state and action joints alike; the gripper stays absolute.
  EXPECT_EQ(RelativeActionDims({"shoulder_pan", "elbow_flex", "gripper"}, {"shoulder_pan", "elbow_flex", "gripper"}), 2);
  EXPECT_EQ(RelativeActionDims({"a", "b"}, {"c", "d"}), 0);
  EXPECT_EQ(RelativeActionDims({}, {}), 0);
}

TEST(RecipeTest, OlderConfigsKeepTheirModel) {
  ModelConfig c;
  c.vocab_size = 10;
  nlohmann::json j = c.ToJson();
  for (const char* f : {"encoder", "keypoints", "history", "history_stride", "relative_dims", "head"}) j.erase(f);
  auto back = ModelConfig::FromJson(j);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->encoder, ModelConfig::kGrid);
  EXPECT_EQ(back->history, 0);
  EXPECT_EQ(back->relative_dims, 0);
  EXPECT_EQ(back->head, ModelConfig::kFlow);
  EXPECT_EQ(back->image_tokens(), c.image_grid * c.image_grid);
  j["history"] = "yes";
  EXPECT_EQ(ModelConfig::FromJson(j).status().code(), StatusCode::kCorrupt);
}

// Identity normalisation, so the batch holds the raw targets.
CheckpointMeta RawMeta(const Demos& d, int relative_dims, int history, int action_history = 0) {
  CheckpointMeta m;
  m.model.image_size = d.image_size;
  m.model.cameras = static_cast<int>(d.cameras.size());
  m.model.state_dim = d.state_dim;
  m.model.action_dim = d.action_dim;
  m.model.relative_dims = relative_dims;
  m.model.history = history;
  m.model.history_stride = 8;
  m.model.action_history = action_history;
  m.vocab = Vocab::Build(d.prompts);
  m.model.vocab_size = m.vocab.size();
  m.tasks = d.tasks;
  m.norm.state_mean.assign(static_cast<size_t>(d.state_dim), 0.f);
  m.norm.state_std.assign(static_cast<size_t>(d.state_dim), 1.f);
  m.norm.action_mean.assign(static_cast<size_t>(d.action_dim), 0.f);
  m.norm.action_std.assign(static_cast<size_t>(d.action_dim), 1.f);
  return m;
}

TEST(RecipeTest, TargetsAreRelativeAndTheStateCarriesItsHistory) {
  auto d = LoadDemos(MixedSampleDataset(), DemoOptions{16, 0, 1});
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  CheckpointMeta meta = RawMeta(*d, 3, 1, 1);
  BatchBuilder builder(*d, meta);
  // Frame 2 of episode 0 (history clamps to the episode's first frame) and frame 20 (frame 12).
  const int64_t f0 = d->episode_start[0] + 2, f1 = d->episode_start[0] + 20;
  ASSERT_GT(d->episode_length[0], 30);
  Batch b = builder.Frames({f0, f1});
  ASSERT_EQ(b.state.size(1), 8 + 8 * 4 + 1);
  const int sd = d->state_dim, ad = d->action_dim;
  auto st = b.state.accessor<float, 2>();
  auto act = b.actions.accessor<float, 3>();
  for (int k = 0; k < sd; ++k) {
    EXPECT_FLOAT_EQ(st[0][k], d->state[static_cast<size_t>(f0 * sd + k)]);
    EXPECT_FLOAT_EQ(st[0][sd + k], d->state[static_cast<size_t>(d->episode_start[0] * sd + k)]);
    EXPECT_FLOAT_EQ(st[1][sd + k], d->state[static_cast<size_t>((f1 - 8) * sd + k)]);
  }
  for (int j = 0; j < 8; ++j)
    for (int k = 0; k < ad; ++k) {
      const float a = d->action[static_cast<size_t>((f1 + j) * ad + k)];
      const float want = k < 3 ? a - d->state[static_cast<size_t>(f1 * sd + k)] : a;
      EXPECT_FLOAT_EQ(act[1][j][k], want) << "row " << j << " dim " << k;
      // The previous request's chunk: the actions of frames f - 8 .. f - 1, relative to frame f.
      const float p = d->action[static_cast<size_t>((f1 - 8 + j) * ad + k)];
      EXPECT_FLOAT_EQ(st[1][8 + j * ad + k], k < 3 ? p - d->state[static_cast<size_t>(f1 * sd + k)] : p);
      EXPECT_EQ(st[0][8 + j * ad + k], 0.f) << "frame 2 has no previous request";
    }
  EXPECT_EQ(st[1][8 + 8 * ad], 1.f);
  EXPECT_EQ(st[0][8 + 8 * ad], 0.f);
}

TEST(RecipeTest, ShiftAugmentationIsDeterministicUnderTheSeed) {
  auto d = LoadDemos(MixedSampleDataset(), DemoOptions{16, 0, 1});
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  CheckpointMeta meta = RawMeta(*d, 0, 0);
  BatchBuilder plain(*d, meta, 0), shifted(*d, meta, 3);
  Batch a = shifted.Sample(5, 17, 16), b = shifted.Sample(5, 17, 16), c = shifted.Sample(6, 17, 16);
  EXPECT_TRUE(torch::equal(a.images, b.images));
  EXPECT_TRUE(torch::equal(a.actions, b.actions));
  EXPECT_FALSE(torch::equal(a.images, c.images));
  // The same frames as without augmentation, moved: the targets are unchanged, the pixels not all.
  Batch p = plain.Sample(5, 17, 16);
  EXPECT_TRUE(torch::equal(a.actions, p.actions));
  EXPECT_FALSE(torch::equal(a.images, p.images));
  // A shift of (dx, dy) = (1, 0) reads the neighbouring column (the last one repeats).
  std::vector<int> offsets(2 * 2, 0);
  offsets[0] = 1;
  Batch one = plain.Frames({0}, &offsets), raw = plain.Frames({0});
  auto o = one.images[0][0], r = raw.images[0][0];  // [S, S, 3]
  EXPECT_TRUE(torch::equal(o.slice(1, 0, 15), r.slice(1, 1, 16)));
  EXPECT_TRUE(torch::equal(o.select(1, 15), r.select(1, 15)));
  EXPECT_TRUE(torch::equal(one.images[0][1], raw.images[0][1]));  // the other camera is not moved
}

TrainOptions Tiny(const std::string& out) {
  TrainOptions o;  // the recipe's defaults: merged grid, history, relative targets, no shift
  o.shift = 4;     // on here, so that config.json is seen to carry it
  o.dataset = MixedSampleDataset();
  o.out = out;
  o.steps = 6;
  o.batch = 4;
  o.warmup = 1;
  o.threads = 1;
  o.log_every = 3;
  o.model.image_size = 16;
  o.model.image_grid = 2;
  o.model.keypoints = 4;
  o.model.width = 32;
  o.model.heads = 2;
  o.model.layers = 1;
  o.model.task_tokens = 8;
  o.model.caption_tokens = 24;
  o.model.euler_steps = 2;
  return o;
}

TEST(RecipeTest, TheOptionsAreInTheCheckpointAndTheServerHandsOverTheHistory) {
  TempDir out("recipe");
  TrainOptions o = Tiny(out / "ckpt");
  o.model.action_history = 1;  // off by default (docs/learn.md); on here to test its handover
  ASSERT_TRUE(Train(o).ok());
  std::ifstream in(out / "ckpt/config.json");
  auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["model"]["encoder"], ModelConfig::kMergedGrid);
  EXPECT_EQ(j["model"]["history"], 1);
  EXPECT_EQ(j["model"]["relative_dims"], 3);
  EXPECT_EQ(j["model"]["action_history"], 1);
  EXPECT_EQ(j["train"]["shift"], 4);
  // The mixed sample was recorded without noise injection (demian sample --noise).
  ASSERT_TRUE(j["train"]["demonstrations"].is_object()) << j["train"].dump();
  EXPECT_EQ(j["train"]["demonstrations"]["noise_episodes"], 0) << j["train"].dump();

  auto policy = Policy::Load(out / "ckpt", PolicyOptions{1, 0});
  ASSERT_TRUE(policy.ok()) << policy.status().ToString();
  EXPECT_EQ((*policy)->meta().model.relative_dims, 3);
  PolicyServerOptions so;
  so.port = 0;
  auto server = PolicyServer::Start(**policy, so);
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto client = serve::OpenpiClient::Connect("ws://127.0.0.1:" + std::to_string((*server)->port()));
  ASSERT_TRUE(client.ok()) << client.status().ToString();
  // Two requests of one episode (MakeObservation's state is seeded by its last argument).
  const std::string first = serve::MakeObservation("open the drawer", 2, 16, 4, 1);
  const std::string second = serve::MakeObservation("open the drawer", 2, 16, 4, 2);
  auto first_reply = (*client)->Infer(first);
  ASSERT_TRUE(first_reply.ok()) << first_reply.status().ToString();
  auto reply = (*client)->Infer(second);
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  auto entries = serve::ScanMap(*reply);
  ASSERT_TRUE(entries.ok());
  auto actions = serve::DecodeNdArray((*entries)[static_cast<size_t>(serve::FindKey(*reply, *entries, "actions"))].value.In(*reply));
  ASSERT_TRUE(actions.ok());

  auto decode = [](const std::string& frame) {
    Observation o;
    auto e = *serve::ScanMap(frame);
    for (const char* key : {"observation/image", "observation/wrist_image"})
      o.images.push_back(*serve::ImageFromNdArray(*serve::DecodeNdArray(e[static_cast<size_t>(serve::FindKey(frame, e, key))].value.In(frame))));
    auto st = *serve::DecodeNdArray(e[static_cast<size_t>(serve::FindKey(frame, e, "observation/state"))].value.In(frame));
    for (int64_t k = 0; k < st.elements(); ++k) o.state.push_back(static_cast<float>(serve::NdArrayElement(st, k)));
    o.prompt = "open the drawer";
    return o;
  };
  auto first_entries = serve::ScanMap(*first_reply);
  ASSERT_TRUE(first_entries.ok());
  auto first_actions = serve::DecodeNdArray(
      (*first_entries)[static_cast<size_t>(serve::FindKey(*first_reply, *first_entries, "actions"))].value.In(*first_reply));
  ASSERT_TRUE(first_actions.ok());
  Observation with_history = decode(second);
  with_history.previous_state = decode(first).state;
  for (int64_t i = 0; i < first_actions->elements(); ++i)
    with_history.previous_actions.push_back(static_cast<float>(serve::NdArrayElement(*first_actions, i)));
  ASSERT_NE(with_history.previous_state, with_history.state);
  auto direct = (*policy)->Infer(with_history);
  Observation without = decode(second);
  auto fresh = (*policy)->Infer(without);
  ASSERT_TRUE(direct.ok() && fresh.ok());
  for (int64_t i = 0; i < actions->elements(); ++i)
    EXPECT_FLOAT_EQ(static_cast<float>(serve::NdArrayElement(*actions, i)), direct->actions[static_cast<size_t>(i)]);
  EXPECT_NE(direct->actions, fresh->actions) << "the previous state must reach the model";
  Observation only_state = with_history;
  only_state.previous_actions.clear();
  auto no_chunk = (*policy)->Infer(only_state);
  ASSERT_TRUE(no_chunk.ok());
  EXPECT_NE(direct->actions, no_chunk->actions) << "the previous chunk must reach the model";
  without.previous_state = {1.f, 2.f};
  EXPECT_EQ((*policy)->Infer(without).status().code(), StatusCode::kInvalidArgument);
  only_state.previous_actions = {1.f};
  EXPECT_EQ((*policy)->Infer(only_state).status().code(), StatusCode::kInvalidArgument);
}

// The regression head (--head 1) answers with its chunk: the same whatever the policy's noise
// seed, where the flow head's answer depends on the noise it integrates from.
TEST(RecipeTest, TheRegressionHeadIsDeterministicAndTheFlowHeadIsNot) {
  TempDir out("head");
  auto observation = [] {
    Observation o;
    for (int k = 0; k < 2; ++k) {
      Image im;
      im.width = im.height = 16;
      im.rgb.assign(16 * 16 * 3, static_cast<uint8_t>(40 + 90 * k));
      o.images.push_back(im);
    }
    o.state = {0.3f, 0.0f, 0.2f, 1.0f};
    o.prompt = "open the drawer";
    return o;
  };
  for (int head : {ModelConfig::kFlow, ModelConfig::kRegression}) {
    const fs::path dir = fs::path(out / std::to_string(head));
    TrainOptions o = Tiny(dir.string());
    o.model.head = head;
    auto summary = Train(o);
    ASSERT_TRUE(summary.ok()) << summary.status().ToString();
    EXPECT_TRUE(std::isfinite(summary->last_loss));
    std::ifstream in(dir / "config.json");
    EXPECT_EQ(nlohmann::json::parse(in)["model"]["head"], head);
    auto a = Policy::Load(dir.string(), PolicyOptions{1, 0});
    auto b = Policy::Load(dir.string(), PolicyOptions{1, 7});
    ASSERT_TRUE(a.ok() && b.ok());
    auto ra = (*a)->Infer(observation()), rb = (*b)->Infer(observation());
    ASSERT_TRUE(ra.ok() && rb.ok()) << ra.status().ToString();
    if (head == ModelConfig::kRegression) {
      EXPECT_EQ(ra->actions, rb->actions);
    } else {
      EXPECT_NE(ra->actions, rb->actions);
    }
  }
}

// Warm start (--init): the run starts from the base's weights and keeps its model, vocabulary and
// normalisation, whatever model flags it is given; config.json names the base.
TEST(RecipeTest, WarmStartContinuesFromTheBase) {
  TempDir out("warm");
  ASSERT_TRUE(Train(Tiny(out / "base")).ok());
  TrainOptions warm = Tiny(out / "warm");
  warm.init = out / "base";
  warm.model.width = 16;  // ignored: the base's model is kept
  warm.lr = 1e-9;         // so that the weights stay the base's
  warm.steps = 2;
  auto ws = Train(warm);
  ASSERT_TRUE(ws.ok()) << ws.status().ToString();
  TrainOptions fresh = Tiny(out / "fresh");
  fresh.lr = 1e-9;
  fresh.steps = 2;
  ASSERT_TRUE(Train(fresh).ok());

  std::ifstream in(out / "warm/config.json");
  auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["model"]["width"], 32);
  EXPECT_EQ(j["train"]["init"]["step"], 6) << j["train"].dump();
  EXPECT_NE(j["train"]["init"]["checkpoint"].get<std::string>().find("step-00000006"), std::string::npos);
  std::ifstream base_in(out / "base/config.json");
  auto base_json = nlohmann::json::parse(base_in);
  EXPECT_EQ(j["vocab"], base_json["vocab"]);
  EXPECT_EQ(j["normalisation"], base_json["normalisation"]);
  EXPECT_TRUE(nlohmann::json::parse(std::ifstream(out / "fresh/config.json"))["train"]["init"].is_null());

  auto infer = [](const fs::path& dir) {
    auto p = Policy::Load(dir, PolicyOptions{1, 3});
    EXPECT_TRUE(p.ok()) << p.status().ToString();
    Observation obs;
    obs.images.assign(2, Image{16, 16, std::vector<uint8_t>(16 * 16 * 3, 90)});
    obs.state = {0.4f, 0.1f, 0.2f, 0.5f};
    obs.prompt = "open the drawer";
    auto r = (*p)->Infer(obs);
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    return r->actions;
  };
  auto b = infer(out / "base"), w = infer(out / "warm"), f = infer(out / "fresh");
  ASSERT_EQ(b.size(), w.size());
  double warm_gap = 0, fresh_gap = 0;
  for (size_t i = 0; i < b.size(); ++i) {
    warm_gap = std::max(warm_gap, std::abs(static_cast<double>(b[i] - w[i])));
    fresh_gap = std::max(fresh_gap, std::abs(static_cast<double>(b[i] - f[i])));
  }
  EXPECT_LT(warm_gap, 1e-3);
  EXPECT_GT(fresh_gap, 1e-2);

  TrainOptions nowhere = Tiny(out / "nowhere");
  nowhere.init = out / "no-such-checkpoint";
  EXPECT_EQ(Train(nowhere).status().code(), StatusCode::kNotFound);
}

}  // namespace recipe_test
}  // namespace
}  // namespace demian::learn
