// Black-box tests of `demian segment`: the built binary on the shared fixtures and on a
// robomimic HDF5 file written here.
#include <gtest/gtest.h>
#include <hdf5.h>

#include <nlohmann/json.hpp>

#include "testing/testing.h"

namespace demian::segment {
namespace {
namespace segment_cli_test {

using demian::testing::RunDemian;
using demian::testing::TempDir;
using nlohmann::json;

json Segments(const std::vector<std::string>& args) {
  auto r = RunDemian(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  json j = json::parse(r.out, nullptr, false);
  EXPECT_TRUE(j.is_array()) << r.out;
  return j.is_array() ? j : json::array();
}

TEST(SegmentCli, RebotFixtureIsOnePickAndPlace) {
  DEMIAN_FIXTURE_OR_SKIP(path, "lerobot/rebot_devarm_v30");
  json segs = Segments({"segment", path, "--strategy", "gripper", "--json"});
  // The arm's gripper opens once before the reach and never closes again (see
  // presets/embodiments/README.md): one primitive, the whole episode.
  ASSERT_EQ(segs.size(), 1u);
  EXPECT_EQ(segs[0]["from"], 0);
  EXPECT_EQ(segs[0]["to"], 871);
  EXPECT_EQ(segs[0]["label"], "pick and place");
  EXPECT_EQ(segs[0]["strategy"], "gripper");
  // Ids are stable across runs.
  EXPECT_EQ(Segments({"segment", path, "--json"})[0]["id"], segs[0]["id"]);

  auto table = RunDemian({"segment", path, "--strategy", "episode"});
  EXPECT_EQ(table.exit_code, 0);
  EXPECT_NE(table.out.find(segs[0]["id"].get<std::string>()), std::string::npos) << table.out;
  EXPECT_NE(table.err.find("embodiment rebot_devarm"), std::string::npos) << table.err;
}

TEST(SegmentCli, Gr00tFixtureOneClipPerEpisodeFromTheRightHand) {
  DEMIAN_FIXTURE_OR_SKIP(path, "lerobot/gr00t_pick_v20");
  json segs = Segments({"segment", path, "--json"});
  ASSERT_EQ(segs.size(), 5u);
  for (const auto& s : segs) {
    EXPECT_EQ(s["from"], 0);
    EXPECT_EQ(s["primitive_count"], 1);
    EXPECT_EQ(s["label"], s["task"]);
  }
}

// A robomimic file whose one demo grasps twice (gripper command +1 twice), 20 fps.
void WriteDoubleGrasp(const std::string& path) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  hid_t data = H5Gcreate2(f, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  hid_t demo = H5Gcreate2(data, "demo_0", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  hid_t obs = H5Gcreate2(demo, "obs", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  const hsize_t n = 200;
  auto write = [&](hid_t loc, const char* name, hsize_t width, auto fill) {
    hsize_t dims[2] = {n, width};
    hid_t space = H5Screate_simple(2, dims, nullptr);
    hid_t d = H5Dcreate2(loc, name, H5T_NATIVE_DOUBLE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    std::vector<double> v(n * width);
    for (hsize_t t = 0; t < n; ++t)
      for (hsize_t c = 0; c < width; ++c) v[t * width + c] = fill(t, c);
    H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    H5Dclose(d);
    H5Sclose(space);
  };
  // closed (+1) on frames [40, 80) and [120, 160): releases at 80 and 160.
  write(demo, "actions", 7, [](hsize_t t, hsize_t c) {
    bool closed = (t >= 40 && t < 80) || (t >= 120 && t < 160);
    return c == 6 ? (closed ? 1.0 : -1.0) : 0.0;
  });
  write(obs, "robot0_eef_pos", 3, [](hsize_t t, hsize_t c) { return 0.01 * t; });
  write(obs, "robot0_eef_quat", 4, [](hsize_t, hsize_t c) { return c == 3 ? 1.0 : 0.0; });
  write(obs, "robot0_gripper_qpos", 2, [](hsize_t, hsize_t) { return 0.02; });
  hid_t str = H5Tcopy(H5T_C_S1);
  H5Tset_size(str, H5T_VARIABLE);
  hid_t scalar = H5Screate(H5S_SCALAR);
  hid_t a = H5Acreate2(demo, "ep_meta", str, scalar, H5P_DEFAULT, H5P_DEFAULT);
  const char* meta = R"({"lang": "open both cabinet doors"})";
  H5Awrite(a, str, &meta);
  H5Aclose(a);
  H5Sclose(scalar);
  H5Tclose(str);
  H5Gclose(obs);
  H5Gclose(demo);
  H5Gclose(data);
  H5Fclose(f);
}

TEST(SegmentCli, RobomimicDoubleGraspSplitsInTwo) {
  TempDir dir;
  std::string path = dir / "doors.hdf5";
  WriteDoubleGrasp(path);
  json segs = Segments({"segment", path, "--json"});
  ASSERT_EQ(segs.size(), 2u);
  EXPECT_EQ(segs[0]["from"], 0);
  EXPECT_EQ(segs[0]["to"], 100);  // midway between the release (80) and the next grasp (120)
  EXPECT_EQ(segs[1]["from"], 100);
  EXPECT_EQ(segs[1]["to"], 200);
  EXPECT_EQ(segs[0]["label"], "open both cabinet doors (part 1 of 2)");
  EXPECT_EQ(segs[1]["prev_label"], segs[0]["label"]);
  // The same file with the episode strategy: one clip.
  EXPECT_EQ(Segments({"segment", path, "--strategy", "episode", "--json"}).size(), 1u);
}

TEST(SegmentCli, BadInputExitCodes) {
  TempDir dir;
  auto r = RunDemian({"segment", dir / "nothing-here"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("nothing-here"), std::string::npos) << r.err;

  std::string path = dir / "doors.hdf5";
  WriteDoubleGrasp(path);
  r = RunDemian({"segment", path, "--strategy", "phases"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("phases"), std::string::npos) << r.err;
  r = RunDemian({"segment", path, "--embodiment", "no_such_robot"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("no_such_robot"), std::string::npos) << r.err;
  r = RunDemian({"segment", path, "--episode", "7"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("no episode 7"), std::string::npos) << r.err;
}

}  // namespace segment_cli_test
}  // namespace
}  // namespace demian::segment
