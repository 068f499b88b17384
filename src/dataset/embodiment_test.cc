#include "dataset/embodiment.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "testing/testing.h"

namespace demian::dataset {
namespace {
namespace embodiment_test {

using demian::testing::TempDir;
using demian::testing::WriteFile;

// Points PresetsDir() at a directory for the life of the object.
class PresetsEnv {
 public:
  explicit PresetsEnv(const std::string& dir) {
    const char* old = std::getenv("DEMIAN_PRESETS");
    if (old) old_ = old;
    setenv("DEMIAN_PRESETS", dir.c_str(), 1);
  }
  ~PresetsEnv() {
    if (old_) {
      setenv("DEMIAN_PRESETS", old_->c_str(), 1);
    } else {
      unsetenv("DEMIAN_PRESETS");
    }
  }

 private:
  std::optional<std::string> old_;
};

FrameData Frames(int dim, const std::vector<std::vector<double>>& rows) {
  FrameData f;
  f.frames = static_cast<int64_t>(rows.size());
  f.state_dim = dim;
  for (const auto& r : rows) f.state.insert(f.state.end(), r.begin(), r.end());
  return f;
}

TEST(Embodiment, LoadsEveryFieldOfTheSchema) {
  TempDir dir;
  WriteFile(dir / "p.json", R"({
    "name": "arm", "match": {"robot_type": ["x"], "state_names_any": ["gripper"]},
    "eef_pos": {"source": "state", "indices": [0, 1, 2]},
    "eef_quat": {"source": "action", "indices": [3, 4, 5, 6]},
    "gripper": {"source": "state", "index": 3, "open_value": 0.04, "closed_value": 0.0,
                "close_below": 0.3, "open_above": 0.7},
    "joints": [{"name": "shoulder_pan", "index": 0, "positive": "pans left", "negative": "pans right"}],
    "axes": {"x": ["ahead", "back"], "y": ["port", "starboard"], "z": ["up", "down"]},
    "motion": {"smoothing_seconds": 0.3, "motion_fraction": 0.2, "min_displacement": 0.02,
               "min_segment_seconds": 1.5}})");
  auto e = LoadEmbodiment(dir / "p.json");
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_EQ(e->name, "arm");
  EXPECT_EQ(e->file, dir / "p.json");
  ASSERT_TRUE(e->eef_pos);
  EXPECT_EQ(e->eef_pos->indices, (std::vector<int>{0, 1, 2}));
  ASSERT_TRUE(e->eef_quat);
  EXPECT_EQ(e->eef_quat->source, "action");
  ASSERT_TRUE(e->gripper);
  EXPECT_EQ(e->gripper->index, 3);
  EXPECT_DOUBLE_EQ(e->gripper->open_value, 0.04);
  EXPECT_DOUBLE_EQ(e->gripper->close_below, 0.3);
  EXPECT_DOUBLE_EQ(e->gripper->open_above, 0.7);
  ASSERT_EQ(e->joints.size(), 1u);
  EXPECT_EQ(e->joints[0].positive_word, "pans left");
  EXPECT_EQ(e->joints[0].negative_word, "pans right");
  EXPECT_EQ(e->pos_x, "ahead");
  EXPECT_EQ(e->neg_y, "starboard");
  EXPECT_DOUBLE_EQ(e->smoothing_seconds, 0.3);
  EXPECT_DOUBLE_EQ(e->min_segment_seconds, 1.5);
}

TEST(Embodiment, OnlyNameIsRequired) {
  TempDir dir;
  WriteFile(dir / "p.json", R"({"name": "bare"})");
  auto e = LoadEmbodiment(dir / "p.json");
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_FALSE(e->gripper);
  EXPECT_FALSE(e->eef_pos);
  EXPECT_EQ(e->pos_z, "up");
  EXPECT_DOUBLE_EQ(e->min_segment_seconds, 0.5);
}

TEST(Embodiment, ErrorsNameTheFileAndTheKey) {
  TempDir dir;
  struct Case {
    std::string json, key;
  } cases[] = {
      {R"({"eef_pos": {"indices": [0,1,2]}})", "'name'"},
      {R"({"name": "a", "eef_pos": {"indices": [0,1]}})", "'eef_pos.indices'"},
      {R"({"name": "a", "eef_pos": {"source": "torque", "indices": [0,1,2]}})", "'eef_pos.source'"},
      {R"({"name": "a", "gripper": {"index": -2}})", "'gripper.index'"},
      {R"({"name": "a", "gripper": {"index": 1, "open_value": "wide"}})", "'gripper.open_value'"},
      {R"({"name": "a", "gripper": {"index": 1, "close_below": 0.8, "open_above": 0.2}})", "'gripper.close_below'"},
      {R"({"name": "a", "gripper": {"open_value": 1}})", "'gripper'"},
      {R"({"name": "a", "joints": [{"name": "j"}]})", "'joints[0].index'"},
      {R"({"name": "a", "axes": {"x": ["forward"]}})", "'axes.x'"},
      {R"({"name": "a", "motion": {"min_segment_seconds": -1}})", "'motion.min_segment_seconds'"},
  };
  for (const auto& c : cases) {
    WriteFile(dir / "bad.json", c.json);
    auto e = LoadEmbodiment(dir / "bad.json");
    ASSERT_FALSE(e.ok()) << c.json;
    EXPECT_EQ(e.status().code(), StatusCode::kCorrupt) << c.json;
    EXPECT_NE(e.status().message().find(dir / "bad.json"), std::string::npos) << e.status().message();
    EXPECT_NE(e.status().message().find(c.key), std::string::npos) << e.status().message();
  }
  WriteFile(dir / "broken.json", "{\"name\": ");
  auto broken = LoadEmbodiment(dir / "broken.json");
  ASSERT_FALSE(broken.ok());
  EXPECT_NE(broken.status().message().find("not valid JSON"), std::string::npos);
  EXPECT_EQ(LoadEmbodiment(dir / "missing.json").status().code(), StatusCode::kNotFound);
}

TEST(Embodiment, GripperOpeningNormalisesAndClamps) {
  Embodiment e;
  GripperSpec g;
  g.index = 1;
  g.open_value = 0.04;
  g.closed_value = 0.0;
  e.gripper = g;
  FrameData f = Frames(2, {{0, 0.04}, {0, 0.02}, {0, 0.0}, {0, 0.05}, {0, -1}});
  EXPECT_DOUBLE_EQ(*e.GripperOpening(f, 0), 1.0);
  EXPECT_DOUBLE_EQ(*e.GripperOpening(f, 1), 0.5);
  EXPECT_DOUBLE_EQ(*e.GripperOpening(f, 2), 0.0);
  EXPECT_DOUBLE_EQ(*e.GripperOpening(f, 3), 1.0);  // clamped
  EXPECT_DOUBLE_EQ(*e.GripperOpening(f, 4), 0.0);
  EXPECT_FALSE(e.GripperOpening(f, 5));  // past the end
  EXPECT_EQ(e.GripperOpenings(f).size(), 5u);

  // Inverted units: larger raw value = more closed (RoboCasa's gripper action, +1 = close).
  e.gripper->open_value = -1;
  e.gripper->closed_value = 1;
  FrameData a = Frames(2, {{0, -1}, {0, 1}});
  EXPECT_DOUBLE_EQ(*e.GripperOpening(a, 0), 1.0);
  EXPECT_DOUBLE_EQ(*e.GripperOpening(a, 1), 0.0);

  // An index outside the vector means no gripper, never a read past the end.
  e.gripper->index = 7;
  EXPECT_FALSE(e.GripperOpening(a, 0));
  EXPECT_TRUE(e.GripperOpenings(a).empty());
  EXPECT_FALSE(Embodiment{}.GripperOpening(a, 0));
}

TEST(Embodiment, EpisodeRangeNormalisation) {
  Embodiment e;
  GripperSpec g;
  g.index = 0;
  g.normalise_episode_range = true;
  e.gripper = g;
  FrameData f = Frames(1, {{10}, {20}, {15}});
  auto o = e.GripperOpenings(f);
  ASSERT_EQ(o.size(), 3u);
  EXPECT_DOUBLE_EQ(o[0], 0.0);
  EXPECT_DOUBLE_EQ(o[1], 1.0);
  EXPECT_DOUBLE_EQ(o[2], 0.5);
  EXPECT_DOUBLE_EQ(*e.GripperOpening(f, 2), 0.5);
  // A gripper that never moves gives no openings.
  EXPECT_TRUE(e.GripperOpenings(Frames(1, {{3}, {3}})).empty());
}

TEST(Embodiment, ResolvesByRobotTypeThenStateNamesThenGeneric) {
  TempDir dir;
  PresetsEnv env(dir.path().string());
  WriteFile(dir / "a_names.json", R"({"name": "by_names", "match": {"state_names_all": ["eef.x", "eef.y"]},
                                    "gripper": {"index": 0}})");
  WriteFile(dir / "b_robot.json", R"({"name": "by_robot", "match": {"robot_type": ["koch"]}})");
  WriteFile(dir / "generic.json", R"({"name": "generic",
      "gripper": {"name_contains": "gripper", "normalise": "episode_range"}, "joints": "from_state_names"})");

  Info info;
  info.robot_type = "koch";
  info.state_names = {"eef.x", "eef.y"};
  info.state_dim = 2;
  auto e = ResolveEmbodiment(info);
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_EQ(e->name, "by_robot");  // robot type wins over a preset listed earlier by names

  info.robot_type = "other";
  e = ResolveEmbodiment(info);
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->name, "by_names");

  info.state_names = {"shoulder.pos", "Gripper.pos"};
  e = ResolveEmbodiment(info);
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->name, "generic");
  ASSERT_TRUE(e->gripper);
  EXPECT_EQ(e->gripper->index, 1);
  ASSERT_EQ(e->joints.size(), 1u);  // every state name but the gripper
  EXPECT_EQ(e->joints[0].name, "shoulder.pos");

  info.state_names = {"a", "b"};
  e = ResolveEmbodiment(info);
  ASSERT_TRUE(e.ok());
  EXPECT_FALSE(e->gripper);  // generic without a gripper name: no gripper

  // Overrides: by name, by path; unknown names list the presets.
  e = ResolveEmbodiment(info, "b_robot");
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->name, "by_robot");
  e = ResolveEmbodiment(info, dir / "a_names.json");
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->name, "by_names");
  e = ResolveEmbodiment(info, "nope");
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(e.status().message().find("b_robot"), std::string::npos) << e.status().message();
}

TEST(Embodiment, ResolveRejectsIndicesOutsideTheDataset) {
  TempDir dir;
  PresetsEnv env(dir.path().string());
  WriteFile(dir / "big.json", R"({"name": "big", "eef_pos": {"indices": [7, 8, 9]}})");
  Info info;
  info.state_dim = 7;
  auto e = ResolveEmbodiment(info, "big");
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(e.status().message().find("eef_pos index 7"), std::string::npos) << e.status().message();
}

TEST(Embodiment, ShippedPresetsLoadAndMatchTheFixtureRobots) {
  std::string dir = demian::testing::SourceDir() + "/presets/embodiments";
  PresetsEnv env(dir);
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() != ".json") continue;
    auto e = LoadEmbodiment(entry.path().string());
    EXPECT_TRUE(e.ok()) << e.status().ToString();
  }
  Info rebot;
  rebot.robot_type = "seeed_b601_dm_follower";
  rebot.state_dim = 7;
  auto e = ResolveEmbodiment(rebot);
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_EQ(e->name, "rebot_devarm");
  EXPECT_FALSE(e->eef_pos);
  EXPECT_EQ(e->gripper->index, 6);

  Info gr1;
  gr1.robot_type = "GR1ArmsOnly";
  gr1.state_dim = 44;
  e = ResolveEmbodiment(gr1);
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_EQ(e->name, "gr00t_gr1");

  Info robomimic;  // what the HDF5 reader reports
  robomimic.state_names = {"robot0_eef_pos.x", "robot0_eef_pos.y", "robot0_eef_pos.z", "robot0_eef_quat.x",
                           "robot0_eef_quat.y", "robot0_eef_quat.z", "robot0_eef_quat.w",
                           "robot0_gripper_qpos.0", "robot0_gripper_qpos.1"};
  robomimic.state_dim = 9;
  robomimic.action_dim = 12;
  e = ResolveEmbodiment(robomimic);
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_EQ(e->name, "robomimic_panda");
}

}  // namespace embodiment_test
}  // namespace
}  // namespace demian::dataset
