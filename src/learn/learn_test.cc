// Tests of src/learn/ through its plain interfaces: vocabulary, image shrinking, training (the
// loss falls, resume after a stop equals an uninterrupted run), checkpoints that round-trip and
// serve the same actions, and the openpi policy server. The data is a three-episode sample
// dataset (demian sample -> annotate -> mix) at 32x32 built once per test binary; the model is
// tiny so the whole file runs in seconds.
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>

#include "learn/demos.h"
#include "learn/policy.h"
#include "learn/policy_server.h"
#include "learn/train.h"
#include "learn/vocab.h"
#include "sample/render.h"
#include "sample/scene.h"
#include "sample/sim.h"
#include "sample/tasks.h"
#include "serve/openpi_client.h"
#include "serve/openpi_codec.h"
#include "testing/testing.h"

namespace demian::learn {
namespace {
namespace learn_test {

namespace fs = std::filesystem;
using demian::testing::RunDemian;
using demian::testing::TempDir;

TEST(VocabTest, BuildsEncodesAndRoundTrips) {
  Vocab v = Vocab::Build({"Open the drawer.", "open the drawer The gripper moves forward"});
  EXPECT_EQ(v.Id("<pad>"), Vocab::kPad);
  EXPECT_EQ(v.Id("<bos>"), Vocab::kBos);
  EXPECT_EQ(v.Encode("open THE drawer!"), (std::vector<int>{4, 5, 6}));
  EXPECT_EQ(v.Encode("close the lid"), (std::vector<int>{Vocab::kUnk, 5, Vocab::kUnk}));
  auto back = Vocab::FromJson(v.ToJson());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->size(), v.size());
  EXPECT_EQ(back->Word(7), v.Word(7));
  EXPECT_FALSE(Vocab::FromJson(nlohmann::json::array({"a", "b"})).ok());
  EXPECT_FALSE(Vocab::FromJson(nlohmann::json::array({"<pad>", "<unk>", "<bos>", "<eos>", "x", "x"})).ok());
  // A warm start's vocabulary: the base's ids stay, new words are appended.
  Vocab grown = v.Extended({"close the lid"});
  EXPECT_EQ(grown.size(), v.size() + 2);
  EXPECT_EQ(grown.Encode("open the drawer"), v.Encode("open the drawer"));
  EXPECT_EQ(grown.Encode("close the lid"), (std::vector<int>{v.size(), 5, v.size() + 1}));
}

TEST(VocabTest, SplitsPromptByTheLongestKnownTask) {
  std::vector<std::string> tasks = {"open the drawer", "open the drawer fully"};
  auto p = SplitPrompt("open the drawer fully The gripper pulls.", tasks);
  EXPECT_EQ(p.task, "open the drawer fully");
  EXPECT_EQ(p.annotation, "The gripper pulls.");
  EXPECT_EQ(SplitPrompt("open the drawer", tasks).annotation, "");
  EXPECT_EQ(SplitPrompt("open the drawers now", tasks).task, "open the drawers now");  // not at a word boundary
  EXPECT_EQ(SplitPrompt("press the button", tasks).annotation, "");
}

TEST(DemosTest, DownscaleAveragesBlocks) {
  Image im;
  im.width = im.height = 4;
  im.rgb.assign(48, 0);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 2; ++x) im.rgb[(y * 4 + x) * 3] = static_cast<uint8_t>(40 * (y * 2 + x + 1));  // 40 80 120 160
  Image s = DownscaleImage(im, 2);
  ASSERT_EQ(s.rgb.size(), 12u);
  EXPECT_EQ(s.rgb[0], 100);  // (40 + 80 + 120 + 160) / 4
  EXPECT_EQ(s.rgb[3], 0);
  EXPECT_EQ(CameraObservationKeys({"observation.images.front", "observation.images.wrist", "observation.images.side"}),
            (std::vector<std::string>{"observation/image", "observation/wrist_image", "observation/image_2"}));
}

using demian::testing::MixedSampleDataset;

TrainOptions TinyOptions(const std::string& out) {
  TrainOptions o;
  o.dataset = MixedSampleDataset();
  o.out = out;
  o.steps = 20;
  o.batch = 8;
  o.lr = 3e-3;
  o.warmup = 2;
  o.threads = 1;
  o.log_every = 5;
  o.checkpoint_every = 10;
  o.model.image_size = 16;
  o.model.image_grid = 2;
  o.model.width = 32;
  o.model.heads = 2;
  o.model.layers = 1;
  o.model.horizon = 8;
  o.model.task_tokens = 8;
  o.model.caption_tokens = 24;
  o.model.euler_steps = 4;
  return o;
}

TEST(DemosTest, LoadsTheMixedDatasetWithPromptsSplit) {
  auto d = LoadDemos(MixedSampleDataset(), DemoOptions{16, 0, 1});
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(d->cameras.size(), 2u);
  EXPECT_EQ(d->state_dim, 4);
  EXPECT_EQ(d->action_dim, 4);
  EXPECT_EQ(d->tasks.size(), 3u);
  EXPECT_EQ(d->images.size(), static_cast<size_t>(d->frames) * 2 * 16 * 16 * 3);
  bool annotated = false;
  for (const auto& p : d->prompt_parts) {
    EXPECT_NE(std::find(d->tasks.begin(), d->tasks.end(), p.task), d->tasks.end()) << p.task;
    annotated = annotated || !p.annotation.empty();
  }
  EXPECT_TRUE(annotated) << "the mix should give some segments an annotation";
}

// Training sees decoded video frames, the served policy sees the harness's renders: the two must
// be the same picture (orientation, colour order, camera order), up to the codec's error.
TEST(DemosTest, DecodedFramesMatchWhatTheHarnessRenders) {
  std::string error;
  const std::string ds = testing::SampleDataset({"--episodes", "3", "--size", "32x32"}, "ds", &error);
  ASSERT_FALSE(ds.empty()) << error;
  auto d = LoadDemos(ds, DemoOptions{32, 0, 1});
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  auto suite = sample::LoadTaskSuite("sample");
  ASSERT_TRUE(suite.ok());
  auto sim = sample::Simulator::Create(32, 32);
  ASSERT_TRUE(sim.ok());
  auto renderer = sample::Renderer::Create(sim->model(), 32, 32);
  if (!renderer.ok()) GTEST_SKIP() << "no OSMesa: " << renderer.status().ToString();
  const char* names[] = {"front", "wrist"};
  ASSERT_EQ(d->cameras.size(), 2u);
  for (int e = 0; e < 3; ++e) {
    // demian sample's episode e: task e of the suite, layout MakeLayout(seed 0, e).
    const auto& task = suite->atomic[static_cast<size_t>(e)];
    sim->Reset(sample::MakeLayout(0, e, sample::NeedsOf({&task})));
    const int64_t frame = d->episode_start[static_cast<size_t>(e)];
    for (int c = 0; c < 2; ++c) {
      ASSERT_NE(d->cameras[static_cast<size_t>(c)].find(names[c]), std::string::npos) << d->cameras[static_cast<size_t>(c)];
      auto im = renderer->Render(sim->data(), names[c]);
      ASSERT_TRUE(im.ok()) << im.status().ToString();
      const uint8_t* decoded = d->Pixels(frame, c);
      double same = 0, flipped = 0, swapped = 0;
      const int n = 32 * 32 * 3;
      for (int i = 0; i < n; ++i) {
        const int y = i / (32 * 3), x = (i / 3) % 32, ch = i % 3;
        same += std::abs(decoded[i] - im->rgb[static_cast<size_t>(i)]);
        flipped += std::abs(decoded[i] - im->rgb[static_cast<size_t>(((31 - y) * 32 + x) * 3 + ch)]);
        swapped += std::abs(decoded[i] - im->rgb[static_cast<size_t>((y * 32 + x) * 3 + (2 - ch))]);
      }
      same /= n, flipped /= n, swapped /= n;
      // Measured at 32x32 (H.264, yuv420p): 4-7 levels of 255; flipped or R<->B: about 40.
      const std::string what = "episode " + std::to_string(e) + " " + names[c] + ": mean |decoded - rendered| " +
                               std::to_string(same) + ", flipped " + std::to_string(flipped) + ", R<->B " +
                               std::to_string(swapped);
      EXPECT_LT(same, 10.0) << what;
      EXPECT_LT(3 * same, flipped) << what;
      EXPECT_LT(3 * same, swapped) << what;
    }
  }
}

TEST(TrainTest, LossFallsOnAFixedBatch) {
  TempDir out("train");
  TrainOptions o = TinyOptions(out / "ckpt");
  o.steps = 60;
  o.fixed_batch = true;
  o.log_every = 10;
  std::vector<double> losses;
  o.on_progress = [&](const TrainProgress& p) { losses.push_back(p.loss); };
  auto s = Train(o);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_EQ(losses.size(), 6u);
  EXPECT_LT(losses.back(), 0.6 * losses.front()) << "first " << losses.front() << " last " << losses.back();
  EXPECT_TRUE(fs::exists(out / "ckpt/config.json"));
  EXPECT_TRUE(fs::exists(out / "ckpt/latest"));
}

TEST(TrainTest, RejectsBadOptions) {
  TempDir out("train");
  TrainOptions o = TinyOptions(out / "ckpt");
  o.batch = 0;
  EXPECT_EQ(Train(o).status().code(), StatusCode::kInvalidArgument);
  o = TinyOptions(out / "ckpt");
  o.model.heads = 3;  // 32 is not divisible by 3
  EXPECT_EQ(Train(o).status().code(), StatusCode::kInvalidArgument);
  o = TinyOptions(out / "ckpt");
  o.dataset = out / "nothing";
  EXPECT_FALSE(Train(o).ok());
}

Observation ObservationFrom(const std::string& frame) {
  auto entries = serve::ScanMap(frame);
  Observation obs;
  for (const char* key : {"observation/image", "observation/wrist_image"}) {
    int i = serve::FindKey(frame, *entries, key);
    obs.images.push_back(*serve::ImageFromNdArray(*serve::DecodeNdArray((*entries)[i].value.In(frame))));
  }
  auto st = serve::DecodeNdArray((*entries)[serve::FindKey(frame, *entries, "observation/state")].value.In(frame));
  for (int64_t k = 0; k < st->elements(); ++k) obs.state.push_back(static_cast<float>(serve::NdArrayElement(*st, k)));
  obs.prompt = std::string(*serve::DecodeStr((*entries)[serve::FindKey(frame, *entries, "prompt")].value.In(frame)));
  return obs;
}

TEST(CheckpointTest, ResumeEqualsAnUninterruptedRunAndServesTheSameActions) {
  TempDir out("ckpt");
  // Uninterrupted: 20 steps.
  auto full = Train(TinyOptions(out / "full"));
  ASSERT_TRUE(full.ok()) << full.status().ToString();
  // Stopped after 10 (as a kill would), then the same command resumes.
  TrainOptions half = TinyOptions(out / "resumed");
  half.stop_at = 10;
  ASSERT_TRUE(Train(half).ok());
  auto resumed = Train(TinyOptions(out / "resumed"));
  ASSERT_TRUE(resumed.ok()) << resumed.status().ToString();
  EXPECT_EQ(resumed->resumed_from, 10);
  EXPECT_DOUBLE_EQ(resumed->last_loss, full->last_loss);

  // A different configuration in the same directory is refused.
  TrainOptions other = TinyOptions(out / "full");
  other.model.width = 16;
  EXPECT_EQ(Train(other).status().code(), StatusCode::kInvalidArgument);

  auto a = Policy::Load(out / "full", PolicyOptions{1, 7});
  auto b = Policy::Load(out / "resumed", PolicyOptions{1, 7});
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  EXPECT_EQ((*a)->step(), 20);
  Observation obs = ObservationFrom(serve::MakeObservation("open the drawer", 2, 32, 4, 3));
  auto ra = (*a)->Infer(obs), rb = (*b)->Infer(obs), ra2 = (*a)->Infer(obs);
  ASSERT_TRUE(ra.ok()) << ra.status().ToString();
  ASSERT_TRUE(rb.ok());
  EXPECT_EQ(ra->horizon, 8);
  EXPECT_EQ(ra->action_dim, 4);
  EXPECT_EQ(ra->actions, rb->actions);
  EXPECT_EQ(ra->actions, ra2->actions);
  obs.prompt = "press the button";
  auto other_prompt = (*a)->Infer(obs);
  ASSERT_TRUE(other_prompt.ok());
  EXPECT_NE(other_prompt->actions, ra->actions);

  obs.state.pop_back();
  EXPECT_EQ((*a)->Infer(obs).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(Policy::Load(out / "nowhere").status().code(), StatusCode::kNotFound);
}

TEST(PolicyServerTest, SpeaksTheOpenpiProtocol) {
  TempDir out("serve");
  TrainOptions o = TinyOptions(out / "ckpt");
  o.steps = 5;
  ASSERT_TRUE(Train(o).ok());
  auto policy = Policy::Load(out / "ckpt", PolicyOptions{1, 0});
  ASSERT_TRUE(policy.ok()) << policy.status().ToString();
  PolicyServerOptions so;
  so.port = 0;
  auto server = PolicyServer::Start(**policy, so);
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  const int port = (*server)->port();
  EXPECT_EQ(demian::testing::HttpGet(port, "/healthz"), "OK\n");

  auto client = serve::OpenpiClient::Connect("ws://127.0.0.1:" + std::to_string(port));
  ASSERT_TRUE(client.ok()) << client.status().ToString();
  const std::string& meta = (*client)->metadata();
  auto entries = serve::ScanMap(meta);
  ASSERT_TRUE(entries.ok());
  int h = serve::FindKey(meta, *entries, "action_horizon");
  ASSERT_GE(h, 0);
  EXPECT_EQ(*serve::DecodeScalar((*entries)[h].value.In(meta)), 8);
  EXPECT_GE(serve::FindKey(meta, *entries, "image_keys"), 0);

  const std::string request = serve::MakeObservation("open the drawer", 2, 32, 4, 1, {{"demian/attention", true}});
  auto reply = (*client)->Infer(request);
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  auto re = serve::ScanMap(*reply);
  ASSERT_TRUE(re.ok());
  int a = serve::FindKey(*reply, *re, "actions");
  ASSERT_GE(a, 0);
  auto actions = serve::DecodeNdArray((*re)[a].value.In(*reply));
  ASSERT_TRUE(actions.ok());
  EXPECT_EQ(actions->dtype, "<f4");
  EXPECT_EQ(actions->shape, (std::vector<int64_t>{8, 4}));
  auto direct = (*policy)->Infer(ObservationFrom(request));
  ASSERT_TRUE(direct.ok());
  for (int64_t i = 0; i < 32; ++i) EXPECT_FLOAT_EQ(static_cast<float>(serve::NdArrayElement(*actions, i)), direct->actions[i]);
  EXPECT_GE(serve::FindKey(*reply, *re, "server_timing"), 0);
  int att = serve::FindKey(*reply, *re, "demian/attention");
  ASSERT_GE(att, 0) << "attention was requested";

  // A request without the state: openpi's error form (text frame, close 1011).
  msgpack::sbuffer buf;
  serve::Packer pk(buf);
  pk.pack_map(1);
  serve::PackStr(pk, "prompt");
  serve::PackStr(pk, "open the drawer");
  auto bad = (*client)->Infer(std::string_view(buf.data(), buf.size()));
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("observation has no 'observation/image'"), std::string::npos)
      << bad.status().message();
  EXPECT_EQ((*client)->close_code(), 1011);

  // Not msgpack at all, on a new connection; the server keeps serving.
  auto c2 = serve::OpenpiClient::Connect("ws://127.0.0.1:" + std::to_string(port));
  ASSERT_TRUE(c2.ok());
  auto garbage = (*c2)->Infer("\xc1 not msgpack");
  ASSERT_FALSE(garbage.ok());
  EXPECT_EQ((*c2)->close_code(), 1011);
  auto c3 = serve::OpenpiClient::Connect("ws://127.0.0.1:" + std::to_string(port));
  ASSERT_TRUE(c3.ok());
  EXPECT_TRUE((*c3)->Infer(request).ok());
  EXPECT_EQ((*server)->requests(), 2);
}

TEST(PolicyCliTest, TrainsAndServesFromTheCommandLine) {
  TempDir out("cli");
  auto r = RunDemian({"train", "--dataset", MixedSampleDataset(), "--out", out / "ckpt", "--steps", "4", "--batch", "4",
                      "--log-every", "2", "--threads", "1", "--image-size", "16", "--image-grid", "2", "--width", "32",
                      "--heads", "2", "--layers", "1", "--euler-steps", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("step 4/4"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("steps/s"), std::string::npos);
  auto j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_TRUE(j.is_object()) << r.out;
  EXPECT_EQ(j["steps"], 4);
  EXPECT_NE(r.err.find(" fm "), std::string::npos) << "the progress line shows the loss components";
  EXPECT_EQ(RunDemian({"train", "--dataset", MixedSampleDataset(), "--out", out / "x", "--steps", "0"}).exit_code, 2);
  EXPECT_EQ(RunDemian({"policy", "--checkpoint", out / "missing"}).exit_code, 1);

  demian::testing::Background server({demian::testing::DemianBin(), "policy", "--checkpoint", out / "ckpt", "--listen",
                                      "127.0.0.1:0", "--threads", "1"});
  auto ready = nlohmann::json::parse(server.ReadLine(60000), nullptr, false);
  ASSERT_TRUE(ready.is_object());
  const int port = ready.value("port", 0);
  ASSERT_GT(port, 0);
  EXPECT_EQ(demian::testing::HttpGet(port, "/healthz"), "OK\n");
  auto client = serve::OpenpiClient::Connect("ws://127.0.0.1:" + std::to_string(port));
  ASSERT_TRUE(client.ok());
  EXPECT_TRUE((*client)->Infer(serve::MakeObservation("press the button", 2, 128, 4, 2)).ok());
  (*client)->Close();

  // Behind `demian serve` (an instructor appending an annotation): answers, echoes the prompt it
  // acted on, and its error frame reaches the client as openpi's (close 1011).
  const std::string upstream = "ws://127.0.0.1:" + std::to_string(port);
  demian::testing::Background proxy({demian::testing::DemianBin(), "serve", "--upstream", upstream, "--listen",
                                     "127.0.0.1:0", "--instructor", "text:The gripper moves forward.", "--mode", "sync"});
  auto proxy_ready = nlohmann::json::parse(proxy.ReadLine(20000), nullptr, false);
  ASSERT_TRUE(proxy_ready.is_object());
  const std::string via = "ws://127.0.0.1:" + std::to_string(proxy_ready.value("port", 0));
  auto pc = serve::OpenpiClient::Connect(via);
  ASSERT_TRUE(pc.ok()) << pc.status().ToString();
  auto reply = (*pc)->Infer(serve::MakeObservation("press the button", 2, 64, 4, 3));
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  auto re = serve::ScanMap(*reply);
  ASSERT_TRUE(re.ok());
  int a = serve::FindKey(*reply, *re, "actions");
  ASSERT_GE(a, 0);
  EXPECT_EQ(serve::DecodeNdArray((*re)[a].value.In(*reply))->shape, (std::vector<int64_t>{8, 4}));
  int echo = serve::FindKey(*reply, *re, "demian/prompt");
  ASSERT_GE(echo, 0);
  EXPECT_EQ(std::string(*serve::DecodeStr((*re)[echo].value.In(*reply))), "press the button The gripper moves forward.");
  msgpack::sbuffer buf;
  serve::Packer pk(buf);
  pk.pack_map(1);
  serve::PackStr(pk, "prompt");
  serve::PackStr(pk, "press the button");
  auto bad = (*pc)->Infer(std::string_view(buf.data(), buf.size()));
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("observation has no"), std::string::npos) << bad.status().message();
  EXPECT_EQ((*pc)->close_code(), 1011);
  EXPECT_EQ(proxy.Stop(15), 0);
  EXPECT_EQ(server.Stop(15), 0);
}

}  // namespace learn_test
}  // namespace
}  // namespace demian::learn
