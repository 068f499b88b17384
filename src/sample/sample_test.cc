// Black-box tests of `demian sample`: the dataset it writes is checked with independent readers
// (DuckDB SQL over the parquet, ffprobe/ffmpeg over the videos, a JSON parser over the metadata)
// against each other and against the scripted controller's ground truth.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "sample/scene.h"
#include "sample/tasks.h"
#include "sql/duck.h"
#include "testing/testing.h"

namespace demian::sample {
namespace {
namespace sample_test {

namespace fs = std::filesystem;
using demian::testing::ReadFile;
using demian::testing::RunDemian;
using demian::testing::TempDir;
using Json = nlohmann::json;

constexpr const char* kFront = "observation.images.front";
constexpr const char* kWrist = "observation.images.wrist";

// One small dataset shared by the read-only tests (generating takes a few seconds).
class SampleDataset : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("sample");
    // Generated once per test run and shared (read-only) by every test process.
    root_ = demian::testing::SampleDataset({"--episodes", "3", "--size", "64x48", "--seed", "7"}, "ds", &run_err_);
    run_code_ = root_.empty() ? 1 : 0;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override { ASSERT_EQ(run_code_, 0) << run_err_; }

  static sql::Table Query(const std::string& q) {
    auto con = sql::Connection::Open(":memory:");
    EXPECT_TRUE(con.ok()) << con.status().ToString();
    auto t = con->Query(q);
    EXPECT_TRUE(t.ok()) << q << ": " << t.status().ToString();
    return t.ok() ? *t : sql::Table();
  }
  static std::string P(const std::string& rel) { return sql::Quote(root_ + "/" + rel); }
  static Json Info() { return Json::parse(ReadFile(root_ + "/meta/info.json")); }

  static TempDir* dir_;
  static std::string root_, run_err_;
  static int run_code_;
};
TempDir* SampleDataset::dir_ = nullptr;
std::string SampleDataset::root_, SampleDataset::run_err_;
int SampleDataset::run_code_ = -1;

TEST(SampleRun, PrintsThePathOnStdoutAndProgressOnStderr) {
  TempDir dir("sample-run");
  std::string root = dir / "ds";
  auto r = RunDemian({"sample", "--out", root, "--episodes", "2", "--size", "16x16"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, fs::absolute(root).string() + "\n");
  EXPECT_NE(r.err.find("episode 2/2"), std::string::npos) << r.err;
}

TEST_F(SampleDataset, InfoJsonDescribesTheFiles) {
  Json info = Info();
  EXPECT_EQ(info["codebase_version"], "v3.0");
  EXPECT_EQ(info["robot_type"], "demian_sample_gripper");
  EXPECT_EQ(info["fps"], 20);
  EXPECT_EQ(info["total_episodes"], 3);
  EXPECT_EQ(info["total_tasks"], 3);
  EXPECT_EQ(info["data_path"], "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet");
  EXPECT_EQ(info["video_path"], "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4");
  const Json& f = info["features"];
  EXPECT_EQ(f["observation.state"]["dtype"], "float32");
  EXPECT_EQ(f["observation.state"]["shape"], Json::array({4}));
  EXPECT_EQ(f["observation.state"]["names"], Json({"eef.x", "eef.y", "eef.z", "gripper.opening"}));
  EXPECT_EQ(f["action"]["names"], Json({"target.x", "target.y", "target.z", "gripper.command"}));
  for (const char* key : {kFront, kWrist}) {
    ASSERT_TRUE(f.contains(key)) << key;
    EXPECT_EQ(f[key]["dtype"], "video");
    EXPECT_EQ(f[key]["shape"], Json({48, 64, 3}));
    EXPECT_EQ(f[key]["info"]["video.codec"], "h264");
    EXPECT_EQ(f[key]["info"]["video.width"], 64);
    EXPECT_EQ(f[key]["info"]["video.height"], 48);
    EXPECT_EQ(f[key]["info"]["video.fps"], 20);
    EXPECT_EQ(f[key]["info"]["video.pix_fmt"], "yuv420p");
  }
  auto frames = Query("SELECT count(*) FROM read_parquet(" + P("data/chunk-000/file-000.parquet") + ")");
  EXPECT_EQ(frames.Int(0, 0), info["total_frames"].get<int64_t>());
  Json stats = Json::parse(ReadFile(root_ + "/meta/stats.json"));
  EXPECT_EQ(stats["observation.state"]["count"][0], info["total_frames"]);
  EXPECT_EQ(stats["observation.state"]["min"].size(), 4u);
  EXPECT_LE(stats["observation.state"]["min"][3].get<double>(), 0.35);  // a grasp happened
  EXPECT_GE(stats["observation.state"]["max"][3].get<double>(), 0.95);  // and it started open
}

TEST_F(SampleDataset, EpisodeRowsAgreeWithTheDataParquet) {
  const std::string data = "read_parquet(" + P("data/chunk-000/file-000.parquet") + ")";
  const std::string eps = "read_parquet(" + P("meta/episodes/chunk-000/file-000.parquet") + ")";
  // Per episode: the data rows' count, index range and task agree with the episode row.
  auto t = Query(
      "SELECT e.episode_index, e.length, e.dataset_from_index, e.dataset_to_index, e.tasks[1], "
      "d.n, d.lo, d.hi, d.fmin, d.fmax, tk.task, d.tmax, "
      "e.\"videos/observation.images.front/from_timestamp\", e.\"videos/observation.images.front/to_timestamp\", "
      "e.\"videos/observation.images.wrist/from_timestamp\", len(e.tasks), e.\"data/file_index\" "
      "FROM " + eps + " e JOIN (SELECT episode_index, count(*) n, min(\"index\") lo, max(\"index\") hi, "
      "min(frame_index) fmin, max(frame_index) fmax, any_value(task_index) ti, max(timestamp) tmax, "
      "count(DISTINCT task_index) nt FROM " + data + " GROUP BY episode_index) d USING (episode_index) "
      "JOIN read_parquet(" + P("meta/tasks.parquet") + ") tk ON tk.task_index = d.ti ORDER BY episode_index");
  ASSERT_EQ(t.rows(), 3u);
  const char* tasks[] = {"pick up the red cube and place it on the green pad", "open the drawer", "press the button"};
  int64_t expected_from = 0;
  for (size_t r = 0; r < t.rows(); ++r) {
    SCOPED_TRACE("episode " + std::to_string(r));
    EXPECT_EQ(t.Int(0, r), static_cast<int64_t>(r));
    int64_t len = t.Int(1, r);
    EXPECT_GT(len, 40);
    EXPECT_EQ(t.Int(5, r), len);                 // rows
    EXPECT_EQ(t.Int(2, r), expected_from);       // dataset_from_index
    EXPECT_EQ(t.Int(6, r), expected_from);       // min index
    EXPECT_EQ(t.Int(3, r), expected_from + len); // dataset_to_index (exclusive)
    EXPECT_EQ(t.Int(7, r), expected_from + len - 1);
    EXPECT_EQ(t.Int(8, r), 0);
    EXPECT_EQ(t.Int(9, r), len - 1);
    EXPECT_EQ(t.String(4, r), tasks[r]);
    EXPECT_EQ(t.String(10, r), tasks[r]);
    EXPECT_EQ(t.Int(15, r), 1);
    EXPECT_EQ(t.Int(16, r), 0);
    EXPECT_NEAR(t.Double(11, r), (len - 1) / 20.0, 1e-5);
    EXPECT_NEAR(t.Double(12, r), expected_from / 20.0, 1e-9);
    EXPECT_NEAR(t.Double(13, r), (expected_from + len) / 20.0, 1e-9);
    EXPECT_NEAR(t.Double(14, r), expected_from / 20.0, 1e-9);
    expected_from += len;
  }
  // Vectors are 4-long float lists, as LeRobot writes them.
  auto lists = Query("SELECT min(len(\"observation.state\")), max(len(\"observation.state\")), min(len(action)), "
                     "max(len(action)), typeof(any_value(action)) FROM " + data);
  EXPECT_EQ(lists.Int(0, 0), 4);
  EXPECT_EQ(lists.Int(1, 0), 4);
  EXPECT_EQ(lists.Int(2, 0), 4);
  EXPECT_EQ(lists.Int(3, 0), 4);
  EXPECT_EQ(lists.String(4, 0), "FLOAT[]");
}

TEST_F(SampleDataset, VideosHoldEveryFrameOfEveryEpisode) {
  Json info = Info();
  const int64_t total = info["total_frames"].get<int64_t>();
  for (const char* key : {kFront, kWrist}) {
    std::string path = root_ + "/videos/" + key + "/chunk-000/file-000.mp4";
    auto probe = demian::testing::Run({"ffprobe", "-v", "error", "-select_streams", "v:0", "-count_frames",
                                       "-show_entries", "stream=codec_name,width,height,r_frame_rate,nb_read_frames",
                                       "-of", "json", path});
    ASSERT_EQ(probe.exit_code, 0) << probe.err;
    Json s = Json::parse(probe.out)["streams"][0];
    EXPECT_EQ(s["codec_name"], "h264") << key;
    EXPECT_EQ(s["width"], 64);
    EXPECT_EQ(s["height"], 48);
    EXPECT_EQ(s["r_frame_rate"], "20/1");
    EXPECT_EQ(std::stoll(s["nb_read_frames"].get<std::string>()), total) << key;
  }
}

// Decodes a video with the ffmpeg CLI into RGB frames.
std::vector<std::string> DecodeFrames(const std::string& mp4, const std::string& tmp, int w, int h) {
  auto r = demian::testing::Run({"ffmpeg", "-v", "error", "-y", "-i", mp4, "-f", "rawvideo", "-pix_fmt", "rgb24", tmp});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  std::string bytes = ReadFile(tmp);
  const size_t frame = static_cast<size_t>(w) * h * 3;
  std::vector<std::string> out;
  for (size_t at = 0; at + frame <= bytes.size(); at += frame) out.push_back(bytes.substr(at, frame));
  return out;
}

TEST_F(SampleDataset, RenderedFramesShowTheSceneAndTheGripperMoving) {
  TempDir tmp("frames");
  for (const char* key : {kFront, kWrist}) {
    SCOPED_TRACE(key);
    auto frames = DecodeFrames(root_ + "/videos/" + key + "/chunk-000/file-000.mp4", tmp / "f.rgb", 64, 48);
    ASSERT_GT(frames.size(), 100u);
    // Not blank: the pixel values vary within a frame.
    double mean = 0, var = 0;
    const std::string& f0 = frames[0];
    for (unsigned char c : f0) mean += c;
    mean /= f0.size();
    for (unsigned char c : f0) var += (c - mean) * (c - mean);
    EXPECT_GT(std::sqrt(var / f0.size()), 10.0);
    // Moving: frames far apart in an episode differ clearly.
    double diff = 0;
    const std::string& f1 = frames[30];
    for (size_t i = 0; i < f0.size(); ++i) diff += std::abs(static_cast<int>(static_cast<unsigned char>(f0[i])) -
                                                            static_cast<unsigned char>(f1[i]));
    EXPECT_GT(diff / f0.size(), 1.0);
  }
  // While the pick episode grasps, the red cube fills a good part of the wrist view.
  std::istringstream lines(ReadFile(root_ + "/meta/demian_script.jsonl"));
  std::string first;
  std::getline(lines, first);
  Json grasp_phase = Json::parse(first)["phases"][2];
  ASSERT_EQ(grasp_phase["name"], "close");
  auto wrist = DecodeFrames(root_ + "/videos/" + std::string(kWrist) + "/chunk-000/file-000.mp4", tmp / "g.rgb", 64, 48);
  const std::string& grasp = wrist.at((grasp_phase["from"].get<int>() + grasp_phase["to"].get<int>()) / 2);
  int red = 0;
  for (size_t i = 0; i + 2 < grasp.size(); i += 3) {
    int r = static_cast<unsigned char>(grasp[i]), g = static_cast<unsigned char>(grasp[i + 1]),
        b = static_cast<unsigned char>(grasp[i + 2]);
    if (r > 100 && g < 70 && b < 70) ++red;
  }
  EXPECT_GT(red, 64 * 48 / 20);
  int red_at_start = 0;
  for (size_t i = 0; i + 2 < wrist[0].size(); i += 3) {
    int r = static_cast<unsigned char>(wrist[0][i]), g = static_cast<unsigned char>(wrist[0][i + 1]),
        b = static_cast<unsigned char>(wrist[0][i + 2]);
    if (r > 100 && g < 70 && b < 70) ++red_at_start;
  }
  EXPECT_LT(red_at_start, red / 2);  // far from the cube at the start
}

TEST_F(SampleDataset, ScriptMatchesTheRecordedState) {
  std::istringstream lines(ReadFile(root_ + "/meta/demian_script.jsonl"));
  std::string line;
  std::vector<Json> script;
  while (std::getline(lines, line)) script.push_back(Json::parse(line));
  ASSERT_EQ(script.size(), 3u);
  const std::string data = "read_parquet(" + P("data/chunk-000/file-000.parquet") + ")";
  std::map<std::string, int> axis = {{"forward", 0}, {"backward", 0}, {"left", 1}, {"right", 1}, {"up", 2}, {"down", 2}};
  for (const Json& ep : script) {
    int e = ep["episode_index"];
    SCOPED_TRACE("episode " + std::to_string(e));
    auto t = Query("SELECT \"observation.state\", action FROM " + data + " WHERE episode_index = " +
                   std::to_string(e) + " ORDER BY frame_index");
    ASSERT_EQ(static_cast<int64_t>(t.rows()), ep["length"].get<int64_t>());
    int expect_from = 0;
    for (const Json& ph : ep["phases"]) {
      SCOPED_TRACE(ph["name"].get<std::string>());
      int from = ph["from"], to = ph["to"];
      EXPECT_EQ(from, expect_from);
      expect_from = to;
      // The measured eef moves the named way: compare the state at the phase's ends, allowing the
      // tracking lag by looking a few frames past the end.
      int end = std::min<int>(to - 1 + 4, static_cast<int>(t.rows()) - 1);
      auto [s0, n0] = t.DoubleList(0, from);
      auto [s1, n1] = t.DoubleList(0, end);
      ASSERT_EQ(n0, 4u);
      for (const auto& w : ph["motion"]) {
        std::string word = w;
        int k = axis.at(word);
        double d = s1[k] - s0[k];
        bool positive = word == "forward" || word == "left" || word == "up";
        EXPECT_GT(positive ? d : -d, 0.01) << word << " d=" << d;
      }
      // The action's gripper command during the phase matches the script's gripper events.
      auto [a, na] = t.DoubleList(1, to - 1);
      if (ph["gripper"] == "close") {
        EXPECT_EQ(a[3], 0.0);
      }
      if (ph["gripper"] == "open") {
        EXPECT_EQ(a[3], 1.0);
      }
    }
    EXPECT_EQ(expect_from, ep["length"].get<int>());
  }
  // The pick episode closes on the cube (opening about 0.3) and the drawer one on its handle.
  EXPECT_EQ(script[0]["phases"][2]["gripper"], "close");
  auto closed = Query("SELECT min(\"observation.state\"[4]) FROM " + data + " WHERE episode_index = 0");
  EXPECT_NEAR(closed.Double(0, 0), kCubeHalf / kFingerTravel, 0.05);
}

TEST_F(SampleDataset, EpisodeMetaSidecarsListObjectsAndFixtures) {
  for (int e = 0; e < 3; ++e) {
    char name[64];
    std::snprintf(name, sizeof(name), "/extras/episode_%06d/ep_meta.json", e);
    Json m = Json::parse(ReadFile(root_ + name));
    const char* texts[] = {"pick up the red cube and place it on the green pad", "open the drawer", "press the button"};
    EXPECT_EQ(m["lang"], texts[e]);
    EXPECT_EQ(m["objects"][0]["name"], "cube");
    EXPECT_EQ(m["objects"][0]["color"], "red");
    EXPECT_EQ(m["object_cfgs"][0]["info"]["cat"], "cube");
    for (const char* f : {"table", "drawer", "button", "pad"}) EXPECT_TRUE(m["fixtures"].contains(f)) << f;
    // The yellow pad is a distractor these tasks do not need: present or not by the seed.
    EXPECT_EQ(m["fixture_list"].size(), m["fixtures"].contains("yellow_pad") ? 5u : 4u);
  }
}

TEST(Sample, SameSeedSameNumbersOtherSeedOtherLayout) {
  TempDir dir("det");
  for (const char* sub : {"a", "b", "c"}) {
    std::string seed = std::string(sub) == "c" ? "1" : "0";
    auto r = RunDemian({"sample", "--out", dir / sub, "--episodes", "2", "--size", "32x32", "--seed", seed});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  auto con = sql::Connection::Open(":memory:");
  ASSERT_TRUE(con.ok());
  auto digest = [&](const std::string& sub) {
    auto t = con->Query(
        "SELECT string_agg(\"observation.state\"::VARCHAR || action::VARCHAR || timestamp::VARCHAR, ';' "
        "ORDER BY \"index\") FROM read_parquet(" + sql::Quote(dir / (sub + "/data/chunk-000/file-000.parquet")) + ")");
    EXPECT_TRUE(t.ok()) << t.status().ToString();
    return t.ok() ? t->String(0, 0) : std::string();
  };
  EXPECT_EQ(digest("a"), digest("b"));
  EXPECT_NE(digest("a"), digest("c"));
  EXPECT_EQ(ReadFile(dir / "a/meta/demian_script.jsonl"), ReadFile(dir / "b/meta/demian_script.jsonl"));
  EXPECT_EQ(ReadFile(dir / "a/extras/episode_000001/ep_meta.json"), ReadFile(dir / "b/extras/episode_000001/ep_meta.json"));
}

// The demonstrations' rows are balanced: every four consecutive demonstrations of a task hold the
// four colour-to-row assignments once each, in an order that depends on the seed and the task;
// forcing an assignment moves the colours between the rows and changes nothing else.
TEST(Sample, DemonstrationRowsAreBalancedInBlocksOfFour) {
  std::set<std::vector<int>> orders;
  for (uint64_t seed : {0, 1, 7}) {
    for (int task = 0; task < 3; ++task) {
      for (int block = 0; block < 3; ++block) {
        std::vector<int> order;
        for (int k = 4 * block; k < 4 * block + 4; ++k) order.push_back(BalancedRows(seed, task, k));
        EXPECT_EQ(std::set<int>(order.begin(), order.end()), (std::set<int>{0, 1, 2, 3}));
        orders.insert(order);
      }
    }
  }
  EXPECT_GT(orders.size(), 6u);  // not one fixed order
  LayoutNeeds needs;
  needs.cube[kRed] = needs.pad[kGreen] = true;
  const Layout drawn = MakeLayout(3, 5, needs);
  for (int rows = 0; rows < 4; ++rows) {
    needs.rows = rows;
    const Layout l = MakeLayout(3, 5, needs);
    const bool red_near = l.cube[kRed][0] < l.cube[kBlue][0], green_near = l.pad[kGreen][0] < l.pad[kYellow][0];
    EXPECT_EQ(red_near, (rows & 1) != 0);
    EXPECT_EQ(green_near, (rows & 2) != 0);
    EXPECT_EQ(l.home, drawn.home);
    EXPECT_EQ(l.button, drawn.button);
    EXPECT_EQ(l.cabinet, drawn.cabinet);
    // The same two cube slots and two pad slots, whichever colour is in which.
    EXPECT_EQ((std::set<Vec3>{l.cube[0], l.cube[1]}), (std::set<Vec3>{drawn.cube[0], drawn.cube[1]}));
    EXPECT_EQ((std::set<Vec3>{l.pad[0], l.pad[1]}), (std::set<Vec3>{drawn.pad[0], drawn.pad[1]}));
  }
}

// The milestones of a pick-and-place in order: reached, grasped, lifted, over the pad, placed;
// a cube carried over the wrong pad is not "over_goal"; press and drawer report their extremes.
TEST(TaskProgress, PickPlaceMilestonesAndPressAndDrawerExtremes) {
  AtomicTask pick{"pick_red_green", "pick", Goal{}, 400};
  pick.goal.skill = Skill::kPickPlace;
  pick.goal.cube = kRed;
  pick.goal.pad = kGreen;
  WorldState w;
  w.cube_present[kRed] = w.pad_present[kGreen] = w.pad_present[kYellow] = true;
  w.cube[kRed] = {0.36, 0.15, kCubeHalf};
  w.pad[kGreen] = {0.50, -0.15, 0.0};
  w.pad[kYellow] = {0.36, -0.15, 0.0};
  w.eef = {0.30, 0.0, 0.20};
  TaskProgress p;
  p.Update(pick, w);
  EXPECT_EQ(p.Stage(pick), "none");
  w.eef = {0.365, 0.155, 0.02};
  p.Update(pick, w);
  EXPECT_EQ(p.Stage(pick), "reached");
  w.holding[kRed] = true;
  w.opening = 0.2;
  p.Update(pick, w);
  EXPECT_EQ(p.Stage(pick), "grasped");
  w.cube[kRed] = {0.36, 0.15, 0.10};
  p.Update(pick, w);
  EXPECT_EQ(p.Stage(pick), "lifted");
  w.cube[kRed] = {0.36, -0.15, 0.10};  // over the yellow pad
  p.Update(pick, w);
  EXPECT_EQ(p.Stage(pick), "lifted");
  w.cube[kRed] = {0.51, -0.14, 0.10};
  p.Update(pick, w);
  EXPECT_EQ(p.Stage(pick), "over_goal");
  w.holding[kRed] = false;
  w.cube[kRed] = {0.51, -0.14, 0.004 + kCubeHalf};
  p.Update(pick, w);
  EXPECT_EQ(p.Stage(pick), "placed");
  EXPECT_EQ(p.ToJson(pick).dump(), R"({"stage":"placed"})");

  AtomicTask press{"press_button", "press", Goal{}, 400};
  press.goal.skill = Skill::kPressButton;
  TaskProgress q;
  WorldState b;
  b.button_max_depth = 0.0064;
  q.Update(press, b);
  EXPECT_EQ(q.Stage(press), "touched");
  EXPECT_DOUBLE_EQ(q.ToJson(press)["button_depth_mm"].get<double>(), 6.4);

  AtomicTask open{"open_drawer", "open", Goal{}, 400};
  open.goal.skill = Skill::kOpenDrawer;
  TaskProgress d;
  WorldState s;
  d.Update(open, s);
  EXPECT_EQ(d.Stage(open), "none");
  s.drawer = 0.05;
  d.Update(open, s);
  s.drawer = 0.01;  // pushed back: the extreme stays
  d.Update(open, s);
  EXPECT_EQ(d.Stage(open), "moved");
  EXPECT_DOUBLE_EQ(d.ToJson(open)["drawer_cm"].get<double>(), 5.0);
}

TEST(Sample, RefusesToOverwriteAndRejectsBadFlags) {
  TempDir dir("bad");
  auto first = RunDemian({"sample", "--out", dir / "ds", "--episodes", "1", "--size", "16x16"});
  ASSERT_EQ(first.exit_code, 0) << first.err;
  auto again = RunDemian({"sample", "--out", dir / "ds", "--episodes", "1", "--size", "16x16"});
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_NE(again.err.find("--force"), std::string::npos) << again.err;
  auto forced = RunDemian({"sample", "--out", dir / "ds", "--episodes", "1", "--size", "16x16", "--force"});
  EXPECT_EQ(forced.exit_code, 0) << forced.err;

  EXPECT_EQ(RunDemian({"sample", "--out", dir / "x", "--size", "15x16"}).exit_code, 2);
  EXPECT_EQ(RunDemian({"sample", "--out", dir / "x", "--size", "big"}).exit_code, 2);
  EXPECT_EQ(RunDemian({"sample", "--out", dir / "x", "--episodes", "0"}).exit_code, 2);
  EXPECT_EQ(RunDemian({"sample"}).exit_code, 2);
  EXPECT_FALSE(fs::exists(dir / "x/meta/info.json"));
}

TEST_F(SampleDataset, InspectAgreesWithTheIndependentReaders) {
  auto help = RunDemian({"--help"});
  if (help.out.find("  inspect ") == std::string::npos) GTEST_SKIP() << "demian inspect not built yet";
  auto r = RunDemian({"inspect", root_, "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  Json j = Json::parse(r.out);
  Json info = Info();
  EXPECT_EQ(j["format"], "lerobot");
  EXPECT_EQ(j["codebase_version"], "v3.0");
  EXPECT_EQ(j["fps"].get<double>(), 20.0);
  EXPECT_EQ(j["episodes"], 3);
  EXPECT_EQ(j["frames"], info["total_frames"]);
  EXPECT_EQ(j["tasks"], 3);
  EXPECT_EQ(j["state_dim"], 4);
  EXPECT_EQ(j["action_dim"], 4);
  ASSERT_EQ(j["cameras"].size(), 2u);
  for (const auto& c : j["cameras"]) {
    EXPECT_EQ(c["codec"], "h264");
    EXPECT_EQ(c["width"], 64);
    EXPECT_EQ(c["height"], 48);
    EXPECT_EQ(c["present"], true);
  }
}

}  // namespace sample_test
}  // namespace
}  // namespace demian::sample
