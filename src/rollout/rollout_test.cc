// Tests of the closed-loop harness: the protocol, the task suite, the reference policies through
// the harness (directly and through the proxy), composite phases, failures, recording, and the
// results feeding `demian rewards` / `demian report`. Small: 32x32 cameras, a few episodes.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "backend/kinematic.h"
#include "dataset/dataset.h"
#include "dataset/ep_meta.h"
#include "rollout/ground_truth.h"
#include "rollout/harness.h"
#include "rollout/protocol.h"
#include "rollout/reference_policy.h"
#include "sample/sample.h"
#include "sample/scene.h"
#include "sample/sim.h"
#include "sample/tasks.h"
#include "serve/instructor_factory.h"
#include "serve/openpi_codec.h"
#include "serve/proxy.h"
#include "testing/testing.h"

namespace demian::rollout {
namespace {
namespace rollout_test {

namespace fs = std::filesystem;
using demian::testing::TempDir;

const sample::TaskSuite& Suite() {
  static const sample::TaskSuite suite = [] {
    auto s = sample::LoadTaskSuite("sample");
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    return *s;
  }();
  return suite;
}

std::unique_ptr<serve::OpenpiServer> StartExpert(std::chrono::milliseconds latency = std::chrono::milliseconds(0)) {
  auto so = ReferenceServerOptions("demian-expert");
  so.latency = latency;
  auto server = serve::OpenpiServer::Start(so, [](int64_t) { return MakeExpertSession(Suite(), ExpertOptions{}); });
  EXPECT_TRUE(server.ok()) << server.status().ToString();
  return std::move(server).value();
}

EvalOptions Small(const std::string& url, const TempDir& dir, const std::string& name = "results.csv") {
  EvalOptions o;
  o.policy = url;
  o.out = dir / name;
  o.seeds = 1;
  o.episodes = 1;
  o.jobs = 2;
  o.width = o.height = 32;
  o.timeout = std::chrono::milliseconds(20000);
  return o;
}

std::vector<nlohmann::json> ReadJsonl(const std::string& path) {
  std::vector<nlohmann::json> out;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) out.push_back(nlohmann::json::parse(line));
  return out;
}

TEST(Protocol, ObservationRoundTripsAndActionsAreChecked) {
  Image im;
  im.width = im.height = 4;
  im.rgb.assign(4 * 4 * 3, 7);
  Observation o;
  o.front = o.wrist = &im;
  o.state = {0.1f, 0.2f, 0.3f, 1.0f};
  o.prompt = "open the drawer";
  o.privileged.assign(kPrivilegedDim, 0.5f);
  o.subgoal_done = true;
  const std::string frame = EncodeObservation(o);
  auto v = ParseObservation(frame);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(v->prompt, "open the drawer");
  ASSERT_EQ(v->state.size(), 4u);
  EXPECT_FLOAT_EQ(v->state[2], 0.3f);
  EXPECT_EQ(v->privileged.size(), static_cast<size_t>(kPrivilegedDim));
  auto entries = serve::ScanMap(frame);
  ASSERT_TRUE(entries.ok());
  auto img = serve::DecodeNdArray((*entries)[serve::FindKey(frame, *entries, kImageKey)].value.In(frame));
  ASSERT_TRUE(img.ok());
  EXPECT_EQ(img->dtype, "|u1");
  EXPECT_EQ(img->shape, (std::vector<int64_t>{4, 4, 3}));
  EXPECT_GE(serve::FindKey(frame, *entries, kSubgoalDoneKey), 0);

  std::vector<Action> rows(8);
  rows[3].target = {0.4, -0.1, 0.2};
  rows[3].gripper = 0;
  auto back = DecodeActions(EncodeActions(rows, true, std::string("p")));
  ASSERT_TRUE(back.ok());
  ASSERT_EQ(back->size(), 8u);
  EXPECT_NEAR((*back)[3].target[1], -0.1, 1e-6);
  EXPECT_EQ(EchoedPrompt(EncodeActions(rows, true, std::string("p"))).value_or(""), "p");

  // Bad replies are errors naming the problem, never crashes.
  msgpack::sbuffer buf;
  serve::Packer pk(buf);
  pk.pack_map(1);
  serve::PackStr(pk, "actions");
  std::vector<float> three(3 * 2, 0.f);
  serve::PackNdArray(pk, "<f4", {2, 3}, std::string_view(reinterpret_cast<const char*>(three.data()), 24));
  auto narrow = DecodeActions(std::string(buf.data(), buf.size()));
  ASSERT_FALSE(narrow.ok());
  EXPECT_NE(narrow.status().message().find("action_dim >= 4"), std::string::npos);
  EXPECT_FALSE(DecodeActions("\x81\xa1x\x01").ok());
  EXPECT_FALSE(DecodeActions("garbage").ok());
  rows[0].target[0] = std::nan("");
  EXPECT_FALSE(DecodeActions(EncodeActions(rows)).ok());
}

TEST(TaskSuite, SampleSuiteHasAtomicAndCompositeTasks) {
  const auto& s = Suite();
  EXPECT_GE(s.atomic.size(), 6u);
  EXPECT_GE(s.composite.size(), 3u);
  EXPECT_EQ(s.atomic[0].text, "pick up the red cube and place it on the green pad");
  for (const auto& t : s.atomic) EXPECT_EQ(t.step_limit, 400);
  auto phases = s.PhasesJson();
  EXPECT_EQ(phases["open the drawer, then press the button"][1], "press the button");
  EXPECT_EQ(MatchPrompt(s, "open the drawer, then press the button"), s.FindAtomic("open_drawer"));
  EXPECT_EQ(MatchPrompt(s, "press the button The gripper moves down."), s.FindAtomic("press_button"));
  EXPECT_EQ(MatchPrompt(s, "dance"), -1);

  auto bad = sample::ParseTaskSuite(nlohmann::json::parse(R"({"tasks": [{"name": "a", "text": "t", "skill": "fly"}]})"), "x.json");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("fly"), std::string::npos);
  auto phase = sample::ParseTaskSuite(nlohmann::json::parse(
      R"({"tasks": [{"name": "a", "text": "t", "skill": "press_button"}], "composites": [{"name": "c", "text": "u", "phases": ["a", "b"]}]})"), "x.json");
  ASSERT_FALSE(phase.ok());
  EXPECT_NE(phase.status().message().find("\"b\""), std::string::npos);
}

TEST(Eval, ScriptedExpertSolvesEveryAtomicTask) {
  TempDir dir("eval");
  auto expert = StartExpert();
  EvalOptions o = Small(expert->url(), dir);
  o.privileged = true;
  auto summary = RunEvaluation(o);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_EQ(summary->episodes, static_cast<int64_t>(Suite().atomic.size()));
  for (const auto& t : Suite().atomic) {
    ASSERT_TRUE(summary->per_task.contains(t.text)) << t.text;
    EXPECT_EQ(summary->per_task[t.text]["successes"], 1) << t.text;
  }
  auto lines = ReadJsonl(summary->jsonl);
  ASSERT_EQ(lines.size(), Suite().atomic.size());
  for (const auto& l : lines) {
    EXPECT_TRUE(l["success"].get<bool>()) << l.dump();
    EXPECT_LT(l["steps"].get<int>(), 400);
    EXPECT_EQ(l["prompts"][0]["step"], 0);
    EXPECT_EQ(l["prompts"][0]["prompt"], l["task"]);
    EXPECT_GT(l["requests"].get<int>(), 0);
    // A success is the last milestone of its skill's progress.
    const std::string stage = l["progress"]["stage"];
    EXPECT_TRUE(stage == "placed" || stage == "pressed" || stage == "done") << l.dump();
    // The layout names what the task needs, where it was: a pick's cube and pad.
    const std::string name = l["task_name"];
    if (name.starts_with("pick_")) {
      const std::string cube = name.substr(5, name.find('_', 5) - 5), pad = name.substr(name.rfind('_') + 1);
      int found = 0;
      for (const auto& o : l["layout"]["objects"])
        if (o["category"] == "cube" && o["color"] == cube && o["pos"][0].get<double>() > 0.3) ++found;
      for (const auto& f : l["layout"]["fixtures"])
        if (f["category"] == "pad" && f["color"] == pad && f["pos"][0].get<double>() > 0.3) ++found;
      EXPECT_EQ(found, 2) << l.dump();
    }
  }
  // The CSV is the per-episode shape `demian report` reads.
  auto report = demian::testing::RunDemian({"report", summary->csv, "--suite", "sample", "--format", "md"});
  EXPECT_EQ(report.exit_code, 0) << report.err;
  // Columns are the suite's short names; the legend keeps the full text.
  EXPECT_NE(report.out.substr(0, report.out.find("\n|---")).find(" pick\\_blue\\_yellow |"), std::string::npos) << report.out;
  EXPECT_NE(report.out.find("`pick_blue_yellow` = pick up the blue cube and place it on the yellow pad"), std::string::npos)
      << report.out;
  EXPECT_NE(report.out.find("| Baseline | **_1.00_** |"), std::string::npos) << report.out;
}

// The rows of the paper's Table 1 from one run (baseline + the four fixed aspects), plus an
// instructor run through the proxy appended to the same file: `demian rewards` and `demian
// report` read it as it is.
TEST(Eval, ConditionsOfOneRunAndAnAppendedRunFeedRewardsAndReport) {
  TempDir dir("eval");
  auto expert = StartExpert();
  EvalOptions o = Small(expert->url(), dir);
  o.tasks = {"press_button", "open_drawer"};
  o.condition = "baseline,fixed:physical_motion,fixed:scene_composition,fixed:arm_pose,fixed:reasoning";
  o.privileged = true;
  auto summary = RunEvaluation(o);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_EQ(summary->episodes, 10);
  EXPECT_EQ(summary->per_condition.size(), 5u);
  EXPECT_EQ(summary->per_condition["arm_pose"]["open the drawer"]["successes"], 1) << summary->ToJson().dump();

  serve::ProxyOptions po;
  po.upstream = expert->url();
  po.listen_port = 0;
  po.episode.mode = serve::InjectionMode::kSync;
  auto source = serve::MakeInstructionSource("text:The gripper moves down.", serve::InstructionSourceOptions{});
  ASSERT_TRUE(source.ok());
  auto proxy = serve::Proxy::Start(po, std::move(source).value());
  ASSERT_TRUE(proxy.ok()) << proxy.status().ToString();
  EvalOptions i = o;
  i.policy = "ws://127.0.0.1:" + std::to_string((*proxy)->port());
  i.condition = "instructor";
  i.append = true;
  auto appended = RunEvaluation(i);
  ASSERT_TRUE(appended.ok()) << appended.status().ToString();
  EXPECT_EQ(ReadJsonl(appended->jsonl).size(), 12u);
  // Appending a condition the file already holds would repeat its episodes.
  i.condition = "baseline";
  EXPECT_EQ(RunEvaluation(i).status().code(), StatusCode::kInvalidArgument);

  auto rewards = demian::testing::RunDemian({"rewards", summary->csv, "--json"});
  ASSERT_EQ(rewards.exit_code, 0) << rewards.err;
  auto r = nlohmann::json::parse(rewards.out);
  EXPECT_NE(r.dump().find("press the button"), std::string::npos) << rewards.out;
  auto report = demian::testing::RunDemian({"report", summary->csv, "--suite", "sample", "--format", "md"});
  ASSERT_EQ(report.exit_code, 0) << report.err;
  EXPECT_NE(report.out.find("Physical Motion"), std::string::npos) << report.out;
  EXPECT_NE(report.out.find("instructor"), std::string::npos) << report.out;
}

// A policy server that drops every connection once, mid-episode: the attempt fails with the
// reason and the retry (a new connection, the episode from its start) succeeds.
TEST(Eval, DroppedConnectionIsRetriedOnce) {
  TempDir dir("eval");
  auto expert = StartExpert(std::chrono::milliseconds(20));
  EvalOptions o = Small(expert->url(), dir);
  o.tasks = {"press_button"};
  o.privileged = true;
  std::thread dropper([&] {
    while (expert->connections() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    expert->DropConnections();
  });
  auto summary = RunEvaluation(o);
  dropper.join();
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  auto lines = ReadJsonl(summary->jsonl);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_TRUE(lines[0]["success"].get<bool>()) << lines[0].dump();
  EXPECT_EQ(lines[0]["attempts"], 2) << lines[0].dump();
  EXPECT_TRUE(lines[0]["error"].is_null()) << lines[0].dump();
  EXPECT_EQ(expert->connections(), 2);
}

TEST(Eval, ExpertWithoutPrivilegedKeyFailsWithItsReason) {
  TempDir dir("eval");
  auto expert = StartExpert();
  EvalOptions o = Small(expert->url(), dir);
  o.tasks = {"press_button"};
  o.retries = 0;
  auto summary = RunEvaluation(o);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  auto lines = ReadJsonl(summary->jsonl);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_FALSE(lines[0]["success"].get<bool>());
  EXPECT_NE(lines[0]["error"].get<std::string>().find("--privileged"), std::string::npos) << lines[0].dump();
}

// The recorded actions of `demian sample`, replayed open loop through the openpi path on the
// demonstrations' own layouts (--training-layouts), must reproduce the demonstrations: this is
// what ties the dataset's action space, control rate and gripper scale to what the harness
// executes, and the layouts of --training-layouts to those of demian sample.
// Serves `replay` (demian sample's episodes 0, 1, 2 of a 3-episode sample) with the replay
// policy and evaluates it on the demonstrations' own layouts: every episode must succeed without
// an error. Those episodes do the suite's first three tasks, so with these --tasks the k-th
// task's episode 0 of seed 0 is sample episode k.
void ExpectReplaysSucceed(const std::vector<ReplayEpisode>& replay, const TempDir& dir) {
  auto server = serve::OpenpiServer::Start(ReferenceServerOptions("demian-replay"), [&](int64_t) {
    return MakeReplaySession(Suite(), replay, ExpertOptions{});
  });
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  EvalOptions o = Small((*server)->url(), dir);
  o.tasks = {"pick_red_green", "open_drawer", "press_button"};
  o.training_layouts = true;
  o.retries = 0;
  auto summary = RunEvaluation(o);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  for (const auto& l : ReadJsonl(summary->jsonl)) {
    EXPECT_TRUE(l["success"].get<bool>()) << l.dump();
    EXPECT_TRUE(l["error"].is_null()) << l.dump();
  }
  EXPECT_EQ(summary->episodes, 3);
}

// Noise-injected demonstrations (demian sample --noise, DART): the executed path is perturbed,
// the recorded actions are still the expert's commands, so replaying them succeeds; the states
// differ from the noise-free run's while the actions do not.
TEST(Eval, NoiseInjectedDemonstrationsStillSucceedWhenReplayed) {
  std::string error;
  const std::string clean = demian::testing::SampleDataset({"--episodes", "3", "--size", "32x32"}, "ds", &error);
  ASSERT_FALSE(clean.empty()) << error;
  const std::string noisy =
      demian::testing::SampleDataset({"--episodes", "3", "--size", "32x32", "--noise", "0.01"}, "ds-noise", &error);
  ASSERT_FALSE(noisy.empty()) << error;
  std::ifstream script(fs::path(noisy) / "meta/demian_script.jsonl");
  std::string line;
  int lines = 0;
  while (std::getline(script, line)) {
    auto j = nlohmann::json::parse(line);
    EXPECT_DOUBLE_EQ(j.value("noise", -1.0), 0.01) << line;
    EXPECT_GE(j.value("noise_draws", 0), 1) << line;
    ++lines;
  }
  EXPECT_EQ(lines, 3);
  auto a = LoadReplayEpisodes(Suite(), clean), b = LoadReplayEpisodes(Suite(), noisy);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(b->size(), 3u);
  auto ca = dataset::Dataset::Open(clean), cb = dataset::Dataset::Open(noisy);
  ASSERT_TRUE(ca.ok() && cb.ok());
  auto fa = (*ca)->ReadFrames(0), fb = (*cb)->ReadFrames(0);
  ASSERT_TRUE(fa.ok() && fb.ok());
  ASSERT_EQ(fa->frames, fb->frames);
  EXPECT_EQ(fa->action, fb->action) << "the recorded actions are the expert's commands";
  double moved = 0;
  for (size_t i = 0; i < fa->state.size(); ++i) moved = std::max(moved, std::abs(fa->state[i] - fb->state[i]));
  EXPECT_GT(moved, 0.003) << "the executed path was perturbed";

  TempDir dir("eval-noise");
  ExpectReplaysSucceed(*b, dir);
}

TEST(Eval, ReplayedDemonstrationsSucceedOnTheirOwnLayouts) {
  std::string error;
  const std::string ds = demian::testing::SampleDataset({"--episodes", "3", "--size", "32x32"}, "ds", &error);
  ASSERT_FALSE(ds.empty()) << error;
  auto episodes = LoadReplayEpisodes(Suite(), ds);
  ASSERT_TRUE(episodes.ok()) << episodes.status().ToString();
  ASSERT_EQ(episodes->size(), 3u);
  const auto& replay = *episodes;
  auto server = serve::OpenpiServer::Start(ReferenceServerOptions("demian-replay"), [&](int64_t) {
    return MakeReplaySession(Suite(), replay, ExpertOptions{});
  });
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  TempDir dir("eval");
  ExpectReplaysSucceed(replay, dir);
  // On the evaluation layouts no demonstration starts where the gripper is: the replay says so.
  EvalOptions o = Small((*server)->url(), dir);
  o.retries = 0;
  o.tasks = {"press_button"};
  o.out = dir / "test-layouts.csv";
  auto summary = RunEvaluation(o);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  auto lines = ReadJsonl(summary->jsonl);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_FALSE(lines[0]["success"].get<bool>());
  EXPECT_NE(lines[0]["error"].get<std::string>().find("--training-layouts"), std::string::npos) << lines[0].dump();
  // Composite tasks have no demonstrations to take layouts from.
  o.training_layouts = true;
  o.tasks.clear();
  o.condition = "fix";
  EXPECT_FALSE(RunEvaluation(o).ok());
}

TEST(Eval, RandomPolicyStaysNearZero) {
  TempDir dir("eval");
  auto server = serve::OpenpiServer::Start(ReferenceServerOptions("demian-random"),
                                           [](int64_t connection) { return MakeRandomSession(connection, 10); });
  ASSERT_TRUE(server.ok());
  EvalOptions o = Small((*server)->url(), dir);
  o.tasks = {"pick_red_green", "open_drawer", "press_button", "close_drawer"};
  o.step_limit = 160;
  auto summary = RunEvaluation(o);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  int successes = 0;
  for (const auto& [task, t] : summary->per_task.items()) successes += t["successes"].get<int>();
  EXPECT_EQ(successes, 0);
  for (const auto& l : ReadJsonl(summary->jsonl)) {
    EXPECT_EQ(l["steps"], 160);
    // A failure says where it stopped, never at the success milestone.
    const std::string stage = l["progress"]["stage"];
    EXPECT_TRUE(stage != "placed" && stage != "pressed" && stage != "done") << l.dump();
    if (l["task_name"] == "press_button") {
      EXPECT_LT(l["progress"]["button_depth_mm"].get<double>(), 8.0) << l.dump();
    }
  }
}

TEST(Eval, ThroughTheAsyncProxyTheExpertStillSucceedsAndTheAnnotationIsSeen) {
  TempDir dir("eval");
  auto expert = StartExpert();
  serve::ProxyOptions po;
  po.upstream = expert->url();
  po.listen_port = 0;
  po.episode.mode = serve::InjectionMode::kAsync;
  serve::InstructionSourceOptions so;
  so.delay = std::chrono::milliseconds(50);
  auto source = serve::MakeInstructionSource("text:The gripper moves forward.", so);
  ASSERT_TRUE(source.ok());
  auto proxy = serve::Proxy::Start(po, std::move(source).value());
  ASSERT_TRUE(proxy.ok()) << proxy.status().ToString();
  EvalOptions o = Small("ws://127.0.0.1:" + std::to_string((*proxy)->port()), dir);
  o.tasks = {"open_drawer", "pick_blue_yellow"};
  o.condition = "instructor";
  o.privileged = true;
  auto summary = RunEvaluation(o);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  for (const auto& l : ReadJsonl(summary->jsonl)) {
    EXPECT_TRUE(l["success"].get<bool>()) << l.dump();
    EXPECT_EQ(l["condition"], "instructor");
    ASSERT_GE(l["prompts"].size(), 2u) << l.dump();
    EXPECT_EQ(l["prompts"][1]["prompt"], l["task"].get<std::string>() + " The gripper moves forward.");
    EXPECT_GT(l["prompts"][1]["step"].get<int>(), 0);
  }
}

// Composite: with --composite dynamic the proxy switches the prompt to the next subgoal when the
// harness reports the current one done; with fix the expert only ever does the first subgoal.
TEST(Eval, DynamicCompositeReachesPhaseTwoAndFixDoesNot) {
  TempDir dir("eval");
  auto expert = StartExpert();
  const std::string task = "drawer_then_button";
  int reached[2] = {0, 0};
  for (int dynamic = 0; dynamic < 2; ++dynamic) {
    serve::ProxyOptions po;
    po.upstream = expert->url();
    po.listen_port = 0;
    po.episode.mode = serve::InjectionMode::kOff;
    po.episode.composite = dynamic ? serve::CompositeMode::kDynamic : serve::CompositeMode::kFix;
    auto table = serve::PhaseTable::Parse(Suite().PhasesJson().dump(), "phases");
    ASSERT_TRUE(table.ok());
    po.phases = *table;
    po.episode.trigger.observation_key = std::string(kSubgoalDoneKey);
    auto proxy = serve::Proxy::Start(po, nullptr);
    ASSERT_TRUE(proxy.ok()) << proxy.status().ToString();
    EvalOptions o = Small("ws://127.0.0.1:" + std::to_string((*proxy)->port()), dir,
                          dynamic ? "dynamic.csv" : "fix.csv");
    o.tasks = {task};
    o.episodes = 2;
    o.condition = dynamic ? "dynamic" : "fix";
    o.privileged = true;
    o.step_limit = 300;  // the same budget for both; open + press take about 180 steps
    auto summary = RunEvaluation(o);
    ASSERT_TRUE(summary.ok()) << summary.status().ToString();
    for (const auto& l : ReadJsonl(summary->jsonl)) {
      reached[dynamic] += l["phases_reached"].get<int>() >= 2;
      EXPECT_GE(l["phases_reached"].get<int>(), 1) << l.dump();
      EXPECT_EQ(l["condition"], dynamic ? "baseline-dynamic" : "baseline-fix");
      if (dynamic) {
        ASSERT_GE(l["prompts"].size(), 2u) << l.dump();
        EXPECT_EQ(l["prompts"][0]["prompt"], "open the drawer");
        EXPECT_EQ(l["prompts"][1]["prompt"], "press the button");
      }
    }
    if (dynamic) {
      // The composite report reads the phase columns.
      auto report = demian::testing::RunDemian({"report", summary->csv, "--suite", "composite", "--format", "md"});
      EXPECT_EQ(report.exit_code, 0) << report.err;
      EXPECT_NE(report.out.find("phase-2"), std::string::npos) << report.out;
    }
  }
  EXPECT_EQ(reached[0], 0);
  EXPECT_EQ(reached[1], 2);
}

TEST(Eval, GroundTruthInjectionAppendsTheKinematicAnnotation) {
  TempDir dir("eval");
  auto expert = StartExpert();
  EvalOptions o = Small(expert->url(), dir);
  o.tasks = {"press_button"};
  o.condition = "fixed:physical_motion";
  o.privileged = true;
  auto summary = RunEvaluation(o);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  auto lines = ReadJsonl(summary->jsonl);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0]["condition"], "physical_motion");
  const std::string p = lines[0]["prompts"][0]["prompt"];
  EXPECT_TRUE(p.starts_with("press the button ")) << p;
  EXPECT_GT(p.size(), std::string("press the button ").size() + 10) << p;
  EXPECT_TRUE(lines[0]["success"].get<bool>());
}

// Eval-time annotations are worded as training-time ones: the scene caption of the expert's run
// on a test layout equals the caption of the ep_meta.json `demian sample` writes for that layout
// (read back as the LeRobot reader does), and names the cube's and the pad's colours.
TEST(GroundTruth, SceneCaptionOfTheTestLayoutMatchesTheSampleMetadata) {
  auto gt = GroundTruth::Create();
  ASSERT_TRUE(gt.ok()) << gt.status().ToString();
  auto sim = sample::Simulator::Create(32, 32);
  ASSERT_TRUE(sim.ok()) << sim.status().ToString();
  const auto& suite = Suite();
  int k = -1;
  for (size_t i = 0; i < suite.atomic.size(); ++i)
    if (suite.atomic[i].name == "pick_blue_yellow") k = static_cast<int>(i);
  ASSERT_GE(k, 0);
  const sample::AtomicTask& task = suite.atomic[k];
  const sample::Layout layout = sample::MakeLayout(7, 3, sample::NeedsOf({&task}));
  auto caption = gt->Annotate(*sim, task, k, layout, 10, "scene_composition");
  ASSERT_TRUE(caption.ok()) << caption.status().ToString();
  EXPECT_NE(caption->find("blue cube"), std::string::npos) << *caption;
  EXPECT_NE(caption->find("yellow pad"), std::string::npos) << *caption;
  EXPECT_NE(caption->find("near the robot"), std::string::npos) << *caption;
  // What `demian sample` writes for the same layout, parsed from its text as the reader does.
  const auto written = nlohmann::json::parse(sample::EpisodeMetaJson(3, k, task, layout).dump(2));
  const dataset::EpisodeMeta meta = dataset::ParseRoboCasaEpMeta(written);
  EXPECT_EQ(*caption, backend::DescribeScene(&meta, 2).value_or("")) << *caption;
  auto reasoning = gt->Annotate(*sim, task, k, layout, 10, "reasoning");
  ASSERT_TRUE(reasoning.ok()) << reasoning.status().ToString();
  EXPECT_NE(reasoning->find("the blue cube"), std::string::npos) << *reasoning;
}

TEST(Eval, SlowPolicyFailsTheEpisodeAfterOneRetryWithoutStalling) {
  TempDir dir("eval");
  auto slow = StartExpert(std::chrono::milliseconds(1500));
  EvalOptions o = Small(slow->url(), dir);
  o.tasks = {"press_button"};
  o.privileged = true;
  o.timeout = std::chrono::milliseconds(200);
  const auto t0 = std::chrono::steady_clock::now();
  auto summary = RunEvaluation(o);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_LT(s, 5.0);
  auto lines = ReadJsonl(summary->jsonl);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_FALSE(lines[0]["success"].get<bool>());
  EXPECT_EQ(lines[0]["attempts"], 2);
  EXPECT_NE(lines[0]["error"].get<std::string>().find("no reply within 200 ms"), std::string::npos) << lines[0].dump();
}

TEST(Eval, UnreachablePolicyAndBadOptionsAreReported) {
  TempDir dir("eval");
  EvalOptions o = Small("ws://127.0.0.1:1", dir);
  o.tasks = {"press_button"};
  auto summary = RunEvaluation(o);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_EQ(summary->failures_with_error, 1);
  o.condition = "fixed:colour";
  EXPECT_EQ(RunEvaluation(o).status().code(), StatusCode::kInvalidArgument);
  o.condition = "baseline";
  o.tasks = {"fly"};
  EXPECT_EQ(RunEvaluation(o).status().code(), StatusCode::kInvalidArgument);
}

TEST(Eval, RecordWritesVideosSidecarsAndAnIndex) {
  TempDir dir("eval");
  auto expert = StartExpert();
  EvalOptions o = Small(expert->url(), dir);
  o.tasks = {"press_button"};
  o.privileged = true;
  o.record_dir = dir / "record";
  auto summary = RunEvaluation(o);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  const std::string id = "press_button_baseline_s0_e000";
  EXPECT_GT(std::filesystem::file_size(dir / ("record/" + id + ".mp4")), 1000u);
  auto side = nlohmann::json::parse(demian::testing::ReadFile(dir / ("record/" + id + ".json")));
  EXPECT_TRUE(side["success"].get<bool>());
  EXPECT_EQ(side["prompts"][0]["prompt"], "press the button");
  const std::string html = demian::testing::ReadFile(dir / "record/index.html");
  EXPECT_NE(html.find(id + ".mp4"), std::string::npos);
  EXPECT_NE(html.find("success"), std::string::npos);
}

TEST(Eval, StopFlagEndsTheRunWithWhatIsDone) {
  TempDir dir("eval");
  auto expert = StartExpert();
  EvalOptions o = Small(expert->url(), dir);
  o.privileged = true;
  o.jobs = 1;
  o.episodes = 3;
  o.tasks = {"pick_red_green"};
  std::atomic<bool> stop{false};
  o.stop = &stop;
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    stop = true;
  });
  auto summary = RunEvaluation(o);
  stopper.join();
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_TRUE(summary->interrupted);
  EXPECT_LT(summary->episodes, 3);
  auto csv = demian::testing::ReadFile(summary->csv);
  EXPECT_TRUE(csv.starts_with("task,condition,seed,episode,success,phases_reached,steps\n"));
}

}  // namespace rollout_test
}  // namespace
}  // namespace demian::rollout

namespace demian::rollout {
namespace {
namespace rollout_test {

// The command line as a person runs it: the reference policy tool, `demian eval` interrupted by
// Ctrl-C (SIGINT) part-way, the finished episodes in both files, exit code 1.
TEST(EvalCli, CtrlCWritesTheFinishedEpisodes) {
  TempDir dir("eval-cli");
  demian::testing::Background expert({demian::testing::ToolBin("reference_policy"), "--policy", "expert", "--port", "0"});
  const auto ready = nlohmann::json::parse(expert.ReadLine(20000), nullptr, false);
  ASSERT_TRUE(ready.is_object() && ready.contains("port")) << ready.dump();
  const int port = ready["port"].get<int>();
  const std::string csv = dir / "r.csv";
  demian::testing::Background eval({demian::testing::DemianBin(), "eval", "--policy",
                                    "ws://127.0.0.1:" + std::to_string(port), "--privileged", "--tasks",
                                    "press_button", "--seeds", "1", "--episodes", "200", "--jobs", "1", "--size",
                                    "16x16", "--out", csv});
  auto rows = [&] {
    std::ifstream in(csv);
    int n = 0;
    for (std::string line; std::getline(in, line);) n += !line.empty();
    return n - 1;  // the header
  };
  for (int i = 0; i < 600 && rows() < 2; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_GE(rows(), 2) << "no episode finished";
  EXPECT_EQ(eval.Stop(2), 1);
  const int done = rows();
  EXPECT_GE(done, 2);
  EXPECT_LT(done, 200);
  EXPECT_EQ(ReadJsonl(dir / "r.jsonl").size(), static_cast<size_t>(done));
  for (const auto& l : ReadJsonl(dir / "r.jsonl")) EXPECT_TRUE(l["success"].get<bool>()) << l.dump();
}

}  // namespace rollout_test
}  // namespace
}  // namespace demian::rollout
