// lerobot_features_test.cc — LeRobot datasets as they are found: state/action columns under
// other names (chosen by dtype and shape, ordered by name), --state-key/--action-key, the
// warning when nothing is usable, and the hint when videos sit under video/ instead of videos/.
#include "dataset/lerobot_features.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <functional>

#include "dataset/dataset.h"
#include "testing/lerobot_test_dataset.h"
#include "sql/duck.h"
#include "testing/testing.h"

namespace demian::dataset {
namespace {
namespace lerobot_features_test {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::RunDemian;
using testing::TempDir;

json Vec(const char* dtype, int n) { return {{"dtype", dtype}, {"shape", {n}}, {"names", nullptr}}; }

json BaseFeatures() {
  return {{"observation.images.top", {{"dtype", "video"}, {"shape", {64, 64, 3}}}},
          {"timestamp", Vec("float32", 1)},
          {"frame_index", Vec("int64", 1)},
          {"episode_index", Vec("int64", 1)},
          {"index", Vec("int64", 1)},
          {"task_index", Vec("int64", 1)},
          {"next.reward", Vec("float32", 1)}};
}

VectorKeys Choose(const json& features, const std::string& state = "", const std::string& action = "") {
  auto k = ChooseVectorKeys(features, state, action, "info.json");
  EXPECT_TRUE(k.ok()) << k.status().ToString();
  return k.ok() ? *k : VectorKeys{};
}

TEST(VectorKeys, DefaultNamesWin) {
  json f = BaseFeatures();
  f["observation.state"] = Vec("float32", 6);
  f["state"] = Vec("float32", 6);
  f["action"] = Vec("float32", 6);
  f["actions"] = Vec("float32", 6);
  auto k = Choose(f);
  EXPECT_EQ(k.state_key, "observation.state");
  EXPECT_EQ(k.action_key, "action");
  EXPECT_EQ(k.state_dim, 6);
}

TEST(VectorKeys, CommonVariantsAreDetected) {
  json f = BaseFeatures();
  f["state"] = Vec("float32", 34);
  f["actions"] = Vec("float64", 34);
  auto k = Choose(f);
  EXPECT_EQ(k.state_key, "state");
  EXPECT_EQ(k.action_key, "actions");
  EXPECT_EQ(k.action_dim, 34);

  json g = BaseFeatures();
  g["observation.eef_pos"] = Vec("float32", 3);
  g["observation.joint_state"] = Vec("float32", 7);
  g["action.joint_position"] = Vec("float32", 7);
  k = Choose(g);
  EXPECT_EQ(k.state_key, "observation.joint_state") << "joints before the end-effector";
  EXPECT_EQ(k.action_key, "action.joint_position");
  EXPECT_EQ(Choose(g, "observation.eef_pos").state_key, "observation.eef_pos");
}

TEST(VectorKeys, DtypeAndShapeDecideNamesOnlyOrder) {
  json f = BaseFeatures();
  f["observation.state"] = {{"dtype", "string"}, {"shape", {1}}};        // text, not numbers
  f["state"] = {{"dtype", "float32"}, {"shape", {2, 3}}};                // a matrix
  f["observation.proprio"] = {{"dtype", "bool"}, {"shape", {4}}};        // flags
  f["observation.qpos"] = Vec("float32", 9);
  f["action"] = {{"dtype", "video"}, {"shape", {64, 64, 3}}};
  f["actions"] = Vec("int32", 5);  // integer commands are numbers too
  auto k = Choose(f);
  EXPECT_EQ(k.state_key, "observation.qpos");
  EXPECT_EQ(k.action_key, "actions");
  EXPECT_EQ(k.state_dim, 9);
  // A scalar only under the default names; bookkeeping columns never.
  json s = BaseFeatures();
  s["observation.gripper"] = Vec("float32", 1);
  s["observation.battery_state"] = Vec("float32", 1);
  k = Choose(s);
  EXPECT_EQ(k.state_key, "");
  EXPECT_EQ(k.action_key, "");
  EXPECT_FALSE(k.seen.empty());
  // Any other observation vector is the last resort; ties go to the first name.
  json o = BaseFeatures();
  o["observation.velocity"] = Vec("float32", 6);
  o["observation.arm"] = Vec("float32", 6);
  EXPECT_EQ(Choose(o).state_key, "observation.arm");
}

TEST(VectorKeys, ExplicitKeysAreCheckedAndNeverShared) {
  json f = BaseFeatures();
  f["state"] = Vec("float32", 4);
  f["actions"] = Vec("float32", 4);
  f["label"] = {{"dtype", "string"}, {"shape", {1}}};
  auto bad = ChooseVectorKeys(f, "nope", "", "meta/info.json");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("state [4]"), std::string::npos) << bad.status().message();
  auto text = ChooseVectorKeys(f, "label", "", "meta/info.json");
  ASSERT_FALSE(text.ok());
  EXPECT_NE(text.status().message().find("not a numeric vector"), std::string::npos);
  // --state-key actions: the detected action must then be another feature (here: none).
  auto k = Choose(f, "actions");
  EXPECT_EQ(k.state_key, "actions");
  EXPECT_EQ(k.action_key, "");
  EXPECT_FALSE(ChooseVectorKeys(f, "state", "state", "info.json").ok());
  EXPECT_FALSE(ChooseVectorKeys(json::array(), "", "", "info.json").ok());
}

// --- whole datasets, in the layouts found in the wild --------------------------------------

// Rewrites every data parquet file of `ds` with `select` (over `d`, the file's rows).
void RewriteData(const fs::path& ds, const std::string& select) {
  auto con = sql::Connection::Open("");
  ASSERT_TRUE(con.ok());
  for (const auto& e : fs::recursive_directory_iterator(ds / "data")) {
    if (e.path().extension() != ".parquet") continue;
    const std::string f = e.path().string(), tmp = f + ".tmp";
    auto s = con->Execute("COPY (SELECT " + select + " FROM read_parquet(" + sql::Quote(f) + ") d) TO " +
                          sql::Quote(tmp) + " (FORMAT parquet)");
    ASSERT_TRUE(s.ok()) << s.ToString();
    fs::rename(tmp, f);
  }
}

void EditInfo(const fs::path& ds, const std::function<void(json&)>& edit) {
  auto info = json::parse(testing::ReadFile((ds / "meta/info.json").string()));
  edit(info);
  testing::WriteFile((ds / "meta/info.json").string(), info.dump(2));
}

void RenameFeature(json& info, const std::string& from, const std::string& to) {
  info["features"][to] = info["features"][from];
  info["features"].erase(from);
}

TEST(LeRobotInTheWild, StateAndActionsUnderOtherNamesAreReadAndReported) {
  TempDir dir("features");
  const fs::path ds = dir.path() / "ds";
  ASSERT_TRUE(testdata::WriteSyntheticV30(ds));
  RewriteData(ds, "* EXCLUDE (\"observation.state\", action), \"observation.state\" AS state, action AS actions");
  EditInfo(ds, [](json& info) {
    RenameFeature(info, "observation.state", "state");
    RenameFeature(info, "action", "actions");
  });
  auto opened = Dataset::Open(ds.string());
  ASSERT_TRUE(opened.ok()) << opened.status().ToString();
  const auto& info = (*opened)->info();
  EXPECT_EQ(info.state_key, "state");
  EXPECT_EQ(info.action_key, "actions");
  EXPECT_EQ(info.state_dim, 3);
  EXPECT_EQ(info.state_names, (std::vector<std::string>{"x", "y", "gripper"}));
  auto f = (*opened)->ReadFrames(1);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  ASSERT_EQ(f->state_dim, 3);
  EXPECT_DOUBLE_EQ(f->State(4, 0), 1.0);  // {episode, frame, 0.5}
  EXPECT_DOUBLE_EQ(f->State(4, 1), 4.0);
  EXPECT_NEAR(f->Action(4, 0), 0.4, 1e-6);

  auto inspect = RunDemian({"inspect", ds.string()});
  ASSERT_EQ(inspect.exit_code, 0) << inspect.err;
  EXPECT_NE(inspect.out.find("state     3  (column state)"), std::string::npos) << inspect.out;
  EXPECT_NE(inspect.out.find("(column actions)"), std::string::npos) << inspect.out;
  EXPECT_NE(inspect.err.find("state read from `state`"), std::string::npos) << inspect.err;
  // The gripper segmenter reads the detected column (state index 2 is named "gripper").
  auto seg = RunDemian({"segment", ds.string(), "--strategy", "gripper", "--json"});
  EXPECT_EQ(seg.exit_code, 0) << seg.err;
}

TEST(LeRobotInTheWild, KeyFlagsOnEveryCommandThatReadsVectors) {
  TempDir dir("features");
  const fs::path ds = dir.path() / "ds";
  ASSERT_TRUE(testdata::WriteSyntheticV30(ds));
  // Two candidate state vectors; the joint one is detected, the flag picks the other.
  RewriteData(ds, "*, [d.\"observation.state\"[2], d.\"observation.state\"[1]] AS \"observation.eef_pos\"");
  EditInfo(ds, [](json& info) {
    RenameFeature(info, "observation.state", "observation.joint_state");
    info["features"]["observation.eef_pos"] = Vec("float32", 2);
  });
  RewriteData(ds, "* EXCLUDE (\"observation.state\"), \"observation.state\" AS \"observation.joint_state\"");
  auto j = RunDemian({"inspect", ds.string(), "--json"});
  ASSERT_EQ(j.exit_code, 0) << j.err;
  EXPECT_EQ(json::parse(j.out)["state_key"], "observation.joint_state");
  auto k = RunDemian({"inspect", ds.string(), "--json", "--state-key", "observation.eef_pos"});
  ASSERT_EQ(k.exit_code, 0) << k.err;
  EXPECT_EQ(json::parse(k.out)["state_key"], "observation.eef_pos");
  EXPECT_EQ(json::parse(k.out)["state_dim"], 2);
  for (std::vector<std::string> cmd :
       {std::vector<std::string>{"segment", ds.string()},
        {"annotate", ds.string(), "--store", dir / "s.duckdb", "-q"},
        {"cost", "--dataset", ds.string()}}) {
    SCOPED_TRACE(cmd[0]);
    auto ok = cmd;
    ok.insert(ok.end(), {"--state-key", "observation.eef_pos", "--action-key", "action"});
    auto r = RunDemian(ok);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    auto bad = cmd;
    bad.insert(bad.end(), {"--state-key", "observation.nope"});
    auto b = RunDemian(bad);
    EXPECT_EQ(b.exit_code, 2) << b.err;
    EXPECT_NE(b.err.find("observation.nope is not a feature"), std::string::npos) << b.err;
  }
}

TEST(LeRobotInTheWild, NoUsableVectorWarnsWithTheFeatureNames) {
  TempDir dir("features");
  const fs::path ds = dir.path() / "ds";
  ASSERT_TRUE(testdata::WriteSyntheticV30(ds));
  RewriteData(ds, "* EXCLUDE (\"observation.state\", action), \"observation.state\" AS foo, action AS bar");
  EditInfo(ds, [](json& info) {
    RenameFeature(info, "observation.state", "foo");
    RenameFeature(info, "action", "bar");
  });
  auto r = RunDemian({"inspect", ds.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("no usable state or action vector"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("foo float32[3]"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("bar float32[2]"), std::string::npos) << r.err;
  EXPECT_NE(r.out.find("state     0  (no usable column)"), std::string::npos) << r.out;
  // Naming it makes it usable.
  auto named = RunDemian({"inspect", ds.string(), "--json", "--state-key", "foo", "--action-key", "bar"});
  ASSERT_EQ(named.exit_code, 0) << named.err;
  EXPECT_EQ(json::parse(named.out)["state_dim"], 3);
  EXPECT_EQ(json::parse(named.out)["action_dim"], 2);
}

TEST(LeRobotInTheWild, VideosUnderVideoInsteadOfVideosAreFoundAndNamed) {
  TempDir dir("features");
  const fs::path ds = dir.path() / "ds";
  ASSERT_TRUE(testdata::WriteSyntheticV30(ds));
  fs::rename(ds / "videos", ds / "video");
  auto r = RunDemian({"inspect", ds.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("NOT PRESENT"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("found video/observation.images.front/chunk-000/file-000.mp4 instead"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("gives videos/observation.images.front/chunk-000/file-000.mp4"), std::string::npos) << r.out;
  auto j = RunDemian({"inspect", ds.string(), "--json"});
  ASSERT_EQ(j.exit_code, 0);
  EXPECT_NE(json::parse(j.out)["cameras"][0]["missing_hint"].get<std::string>().find("video/"), std::string::npos);
  // Nothing similar anywhere: no hint.
  fs::remove_all(ds / "video");
  auto none = RunDemian({"inspect", ds.string(), "--json"});
  ASSERT_EQ(none.exit_code, 0);
  EXPECT_EQ(json::parse(none.out)["cameras"][0]["missing_hint"], "");
}

TEST(LeRobotInTheWild, KeysOnAFormatWithoutColumnsAreAUsageError) {
  TempDir dir("features");
  testing::WriteFile(dir / "x.h5", "not really hdf5");
  OpenOptions o;
  o.state_key = "obs";
  auto r = Dataset::Open(dir / "x.h5", o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
}

}  // namespace lerobot_features_test
}  // namespace
}  // namespace demian::dataset
