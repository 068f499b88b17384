// Tests of the MolmoBot reader (molmobot.h) and its parsing (molmobot_parse.h).
//
// There is no public MolmoBot sample, so the file under test is `demian sample --format
// molmobot`'s, which follows the authors' writer layout (two trajectories, LZF-compressed
// datasets, a scalar-string obs_scene, two cameras' mp4s per trajectory). Expected values are
// read back here with the HDF5 C API and nlohmann::json, independently of the reader; malformed
// inputs are made by editing that file with the HDF5 C API.
#include "dataset/molmobot.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <filesystem>

#include "dataset/embodiment.h"
#include "dataset/hdf5_lzf.h"
#include "dataset/molmobot_parse.h"
#include "dataset/mp4_probe.h"
#include "testing/testing.h"

namespace demian::dataset {
namespace {
namespace molmobot_test {

namespace fs = std::filesystem;
using demian::testing::RunDemian;
using demian::testing::TempDir;
using nlohmann::json;

// --- the sample file and raw access to it --------------------------------------------------

struct Sample {
  std::string dir;  // the --out directory
  std::string h5;   // house_0/trajectories_batch_1_of_1.h5
  std::string house;
};

Sample MakeSample(const TempDir& tmp, const std::string& name = "molmo") {
  Sample s;
  s.dir = tmp / name;
  auto r = RunDemian({"sample", "--format", "molmobot", "--out", s.dir});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  s.h5 = (fs::path(s.dir) / "house_0" / "trajectories_batch_1_of_1.h5").string();
  s.house = (fs::path(s.dir) / "house_0").string();
  EXPECT_EQ(r.out, s.h5 + "\n");
  return s;
}

// Opens the file read-write for an edit; closes on destruction.
class Edit {
 public:
  explicit Edit(const std::string& path) {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    EXPECT_TRUE(RegisterLzfFilter().ok());
    f_ = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    EXPECT_GE(f_, 0) << path;
  }
  ~Edit() { H5Fclose(f_); }
  void Delete(const std::string& link) { EXPECT_GE(H5Ldelete(f_, link.c_str(), H5P_DEFAULT), 0) << link; }
  // Replaces `link` by a (rows, width) uint8 dataset of NUL-padded texts.
  void Rows(const std::string& link, const std::vector<std::string>& rows, size_t width = 2000) {
    if (H5Lexists(f_, link.c_str(), H5P_DEFAULT) > 0) Delete(link);
    std::vector<uint8_t> bytes(rows.size() * width, 0);
    for (size_t r = 0; r < rows.size(); ++r) std::copy(rows[r].begin(), rows[r].end(), bytes.begin() + r * width);
    hsize_t dims[2] = {rows.size(), width};
    hid_t space = H5Screate_simple(2, dims, nullptr);
    hid_t d = H5Dcreate2(f_, link.c_str(), H5T_STD_U8LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    EXPECT_GE(H5Dwrite(d, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes.data()), 0);
    H5Dclose(d);
    H5Sclose(space);
  }
  void Doubles(const std::string& link, std::vector<hsize_t> dims, double value) {
    if (H5Lexists(f_, link.c_str(), H5P_DEFAULT) > 0) Delete(link);
    size_t n = 1;
    for (auto d : dims) n *= d;
    std::vector<double> v(n, value);
    hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
    hid_t d = H5Dcreate2(f_, link.c_str(), H5T_NATIVE_DOUBLE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    EXPECT_GE(H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
    H5Dclose(d);
    H5Sclose(space);
  }
  void Ints(const std::string& link, const std::vector<int64_t>& v) {
    if (H5Lexists(f_, link.c_str(), H5P_DEFAULT) > 0) Delete(link);
    hsize_t dims[1] = {v.size()};
    hid_t space = H5Screate_simple(1, dims, nullptr);
    hid_t d = H5Dcreate2(f_, link.c_str(), H5T_STD_I64LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    EXPECT_GE(H5Dwrite(d, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
    H5Dclose(d);
    H5Sclose(space);
  }
  // A (n,) bool array as h5py writes numpy bools: an int8 enum {FALSE, TRUE}.
  void Bools(const std::string& link, const std::vector<int8_t>& v) {
    hid_t type = H5Tenum_create(H5T_NATIVE_INT8);
    int8_t f = 0, t = 1;
    H5Tenum_insert(type, "FALSE", &f);
    H5Tenum_insert(type, "TRUE", &t);
    hsize_t dims[1] = {v.size()};
    hid_t space = H5Screate_simple(1, dims, nullptr);
    hid_t d = H5Dcreate2(f_, link.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    EXPECT_GE(H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
    H5Dclose(d);
    H5Sclose(space);
    H5Tclose(type);
  }
  void ScalarString(const std::string& link, const std::string& text) {
    if (H5Lexists(f_, link.c_str(), H5P_DEFAULT) > 0) Delete(link);
    hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, H5T_VARIABLE);
    H5Tset_cset(type, H5T_CSET_UTF8);
    hid_t space = H5Screate(H5S_SCALAR);
    hid_t d = H5Dcreate2(f_, link.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    const char* p = text.c_str();
    EXPECT_GE(H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, &p), 0);
    H5Dclose(d);
    H5Sclose(space);
    H5Tclose(type);
  }

 private:
  hid_t f_ = -1;
};

// Raw reads, independent of the reader.
hid_t OpenRead(const std::string& path) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  EXPECT_TRUE(RegisterLzfFilter().ok());
  return H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
}

std::vector<hsize_t> Dims(hid_t f, const std::string& link) {
  hid_t d = H5Dopen2(f, link.c_str(), H5P_DEFAULT);
  hid_t space = H5Dget_space(d);
  std::vector<hsize_t> dims(static_cast<size_t>(H5Sget_simple_extent_ndims(space)));
  H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  H5Sclose(space);
  H5Dclose(d);
  return dims;
}

std::vector<json> RawRows(const std::string& path, const std::string& link) {
  hid_t f = OpenRead(path);
  auto dims = Dims(f, link);
  std::vector<uint8_t> bytes(dims[0] * dims[1]);
  hid_t d = H5Dopen2(f, link.c_str(), H5P_DEFAULT);
  EXPECT_GE(H5Dread(d, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes.data()), 0);
  H5Dclose(d);
  H5Fclose(f);
  std::vector<json> rows;
  for (size_t r = 0; r < dims[0]; ++r) {
    std::string text(reinterpret_cast<const char*>(bytes.data()) + r * dims[1], dims[1]);
    text.resize(text.find('\0') == std::string::npos ? text.size() : text.find('\0'));
    rows.push_back(json::parse(text, nullptr, false));
  }
  return rows;
}

std::vector<double> RawDoubles(const std::string& path, const std::string& link) {
  hid_t f = OpenRead(path);
  auto dims = Dims(f, link);
  size_t n = 1;
  for (auto d : dims) n *= d;
  std::vector<double> v(n);
  hid_t d = H5Dopen2(f, link.c_str(), H5P_DEFAULT);
  EXPECT_GE(H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
  H5Dclose(d);
  H5Fclose(f);
  return v;
}

std::vector<int64_t> RawInts(const std::string& path, const std::string& link) {
  auto v = RawDoubles(path, link);
  return std::vector<int64_t>(v.begin(), v.end());
}

std::string MessageOf(const Status& s) { return s.message(); }

// --- reading every field --------------------------------------------------------------------

TEST(MolmoBot, ReadsEveryFieldOfTheAuthorsLayout) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  auto ds = Dataset::Open(s.h5);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  const Info& info = (*ds)->info();
  EXPECT_EQ(info.format, Format::kMolmoBot);
  EXPECT_STREQ(FormatName(info.format), "molmobot");
  EXPECT_DOUBLE_EQ(info.fps, 15);  // obs_scene.policy_dt_ms 66.67
  ASSERT_EQ((*ds)->episodes().size(), 2u);
  EXPECT_EQ(info.total_episodes, 2);
  EXPECT_EQ(info.total_tasks, 2);

  std::vector<std::string> want_state = {"tcp_pose.x",  "tcp_pose.y",  "tcp_pose.z", "tcp_pose.qw",
                                         "tcp_pose.qx", "tcp_pose.qy", "tcp_pose.qz"};
  for (int i = 0; i < 7; ++i) want_state.push_back("qpos.arm." + std::to_string(i));
  want_state.push_back("qpos.gripper.0");
  want_state.push_back("qpos.gripper.1");
  EXPECT_EQ(info.state_names, want_state);
  EXPECT_EQ(info.state_dim, 16);
  std::vector<std::string> want_action;
  for (int i = 0; i < 7; ++i) want_action.push_back("commanded_action.arm." + std::to_string(i));
  want_action.push_back("commanded_action.gripper.0");
  EXPECT_EQ(info.action_names, want_action);

  ASSERT_EQ(info.cameras.size(), 2u);
  EXPECT_EQ(info.cameras[0].key, "exo_camera_1");
  EXPECT_EQ(info.cameras[1].key, "wrist_camera");
  EXPECT_TRUE(info.cameras[0].present);
  for (const auto& cam : info.cameras) {  // from the mp4's boxes
    EXPECT_TRUE(cam.codec == "h264" || cam.codec == "mpeg4") << cam.codec;
    EXPECT_EQ(cam.width, 64);
    EXPECT_EQ(cam.height, 48);
  }

  int64_t total = 0;
  for (int t = 0; t < 2; ++t) {
    const std::string traj = "traj_" + std::to_string(t);
    const Episode& ep = (*ds)->episodes()[t];
    hid_t f = OpenRead(s.h5);
    const hsize_t T = Dims(f, traj + "/obs/agent/qpos")[0];
    H5Fclose(f);
    EXPECT_EQ(ep.index, t);
    EXPECT_EQ(ep.length, static_cast<int64_t>(T) - 1) << "the last state has no action after it";
    EXPECT_EQ(ep.global_from, total);
    total += ep.length;
    EXPECT_EQ(ep.task,
              t == 0 ? "pick up the apple and place it in the bowl" : "pick up the mug and place it in the bowl");

    auto frames = (*ds)->ReadFrames(ep.index);
    ASSERT_TRUE(frames.ok()) << frames.status().ToString();
    ASSERT_EQ(frames->frames, ep.length);
    auto tcp = RawDoubles(s.h5, traj + "/obs/extra/tcp_pose");
    auto qpos = RawRows(s.h5, traj + "/obs/agent/qpos");
    auto cmd = RawRows(s.h5, traj + "/actions/commanded_action");
    EXPECT_EQ(cmd[0], json::object()) << "the first action is the dummy {}";
    EXPECT_FALSE(cmd[T - 1].empty()) << "the last commanded_action row is a real action";
    // Moves command only the arm; the gripper command holds from the last row that has one.
    ASSERT_TRUE(cmd[1].contains("gripper"));
    int arm_only = 0;
    double gripper = 0;
    for (int64_t r = 0; r < ep.length; ++r) {
      if (cmd[r + 1].contains("gripper")) {
        gripper = cmd[r + 1]["gripper"][0].get<double>();
      } else {
        ++arm_only;
      }
      EXPECT_DOUBLE_EQ(frames->Action(r, 7), gripper) << r;
    }
    EXPECT_GT(arm_only, 10);
    for (int64_t r = 0; r < ep.length; ++r) {
      for (int i = 0; i < 7; ++i) EXPECT_DOUBLE_EQ(frames->State(r, i), tcp[r * 7 + i]) << r;
      for (int i = 0; i < 7; ++i) EXPECT_DOUBLE_EQ(frames->State(r, 7 + i), qpos[r]["arm"][i].get<double>()) << r;
      EXPECT_DOUBLE_EQ(frames->State(r, 14), qpos[r]["gripper"][0].get<double>());
      EXPECT_DOUBLE_EQ(frames->State(r, 15), qpos[r]["gripper"][1].get<double>());
      // Frame r's action is row r + 1 (state i pairs with action i + 1).
      for (int i = 0; i < 7; ++i) EXPECT_DOUBLE_EQ(frames->Action(r, i), cmd[r + 1]["arm"][i].get<double>()) << r;
      EXPECT_NEAR(frames->timestamp[r], r / 15.0, 1e-12);
    }

    // Phases: runs of policy_phase over the episode's frames, named by obs_scene's map.
    auto ids = RawInts(s.h5, traj + "/obs/extra/policy_phase");
    auto labels = (*ds)->Labels(ep.index);
    ASSERT_TRUE(labels.ok()) << labels.status().ToString();
    ASSERT_FALSE(labels->empty());
    const char* names[] = {"unknown", "gripper open", "pregrasp", "grasp",   "gripper close",
                           "lift",    "preplace",     "place",    "retreat", "go home"};
    int64_t at = 0;
    for (const auto& span : *labels) {
      EXPECT_EQ(span.from, at);
      EXPECT_GT(span.to, span.from);
      for (int64_t r = span.from; r < span.to; ++r) EXPECT_EQ(names[ids[r]], span.label) << r;
      if (span.to < ep.length) {
        EXPECT_NE(ids[span.to], ids[span.from]);
      }
      at = span.to;
    }
    EXPECT_EQ(at, ep.length);
    EXPECT_EQ(labels->front().label, "gripper open");
    EXPECT_EQ((*labels)[1].label, "pregrasp");
    EXPECT_EQ(labels->back().label, "go home");

    auto meta = (*ds)->Metadata(ep.index);
    ASSERT_TRUE(meta.ok()) << meta.status().ToString();
    ASSERT_TRUE(meta->has_value());
    const std::string object = t == 0 ? "apple" : "mug";
    EXPECT_EQ((*meta)->objects, (std::vector<std::string>{object, "bowl"}));
    EXPECT_EQ((*meta)->raw["task_type"], "pick_and_place");
    EXPECT_TRUE((*meta)->raw["task_info"].is_object());
    EXPECT_EQ((*meta)->raw["task_info"]["num_steps_taken"], T - 1);

    for (const auto& cam : {"exo_camera_1", "wrist_camera"}) {
      auto v = (*ds)->Video(ep.index, cam);
      ASSERT_TRUE(v.ok()) << v.status().ToString();
      char name[128];
      std::snprintf(name, sizeof name, "episode_%08d_%s_batch_1_of_1.mp4", t, cam);
      EXPECT_EQ(v->path, (fs::path(s.house) / name).string());
      EXPECT_EQ(v->frames, ep.length);
      EXPECT_DOUBLE_EQ(v->fps, 15);
      EXPECT_DOUBLE_EQ(v->from_timestamp, 0);
    }
  }
  EXPECT_EQ(info.total_frames, total);
  EXPECT_EQ((*ds)->Video(0, "exo_camera_1_depth").status().code(), StatusCode::kNotFound);
  EXPECT_EQ((*ds)->ReadFrames(7).status().code(), StatusCode::kNotFound);

  // The preset speaks of the end-effector and the gripper command.
  auto emb = ResolveEmbodiment(info);
  ASSERT_TRUE(emb.ok()) << emb.status().ToString();
  EXPECT_EQ(emb->name, "molmobot_franka");
  ASSERT_TRUE(emb->eef_pos.has_value());
  EXPECT_EQ(emb->eef_pos->indices, (std::vector<int>{0, 1, 2}));
  ASSERT_TRUE(emb->eef_quat.has_value());
  EXPECT_EQ(emb->eef_quat->indices, (std::vector<int>{4, 5, 6, 3}));  // x, y, z, w of a wxyz pose
  ASSERT_TRUE(emb->gripper.has_value());
  EXPECT_EQ(emb->gripper->source, "action");
  EXPECT_EQ(emb->gripper->index, 7);
  auto f0 = (*ds)->ReadFrames(0);
  ASSERT_TRUE(f0.ok());
  auto openings = emb->GripperOpenings(*f0);
  ASSERT_EQ(openings.size(), static_cast<size_t>(f0->frames));
  EXPECT_DOUBLE_EQ(openings.front(), 1.0);                                                        // open at the start
  EXPECT_TRUE(std::any_of(openings.begin(), openings.end(), [](double o) { return o == 0.0; }));  // closes
}

TEST(MolmoBot, DirectoryOfHouses) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  auto file = Dataset::Open(s.h5);
  auto dir = Dataset::Open(s.dir);
  ASSERT_TRUE(dir.ok()) << dir.status().ToString();
  ASSERT_TRUE(file.ok());
  EXPECT_EQ((*dir)->info().format, Format::kMolmoBot);
  EXPECT_EQ((*dir)->info().root, fs::absolute(s.dir).string());
  ASSERT_EQ((*dir)->episodes().size(), 2u);
  EXPECT_EQ((*dir)->episodes()[1].index, 1);
  EXPECT_EQ((*dir)->episodes()[1].length, (*file)->episodes()[1].length);
  EXPECT_EQ((*dir)->info().raw_info["files"], json::array({"house_0/trajectories_batch_1_of_1.h5"}));
  auto v = (*dir)->Video(1, "wrist_camera");
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(fs::path(v->path).filename(), "episode_00000001_wrist_camera_batch_1_of_1.mp4");
  // The id is stable across opens.
  EXPECT_EQ((*dir)->id(), (*Dataset::Open(s.dir))->id());
}

TEST(MolmoBot, DirectoryOfTwoHousesNumbersEpisodesAcrossFiles) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  fs::copy(s.house, fs::path(s.dir) / "house_1");
  auto ds = Dataset::Open(s.dir);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  ASSERT_EQ((*ds)->episodes().size(), 4u);
  for (int i = 0; i < 4; ++i) EXPECT_EQ((*ds)->episodes()[i].index, i);
  EXPECT_EQ((*ds)->episodes()[2].global_from, (*ds)->episodes()[0].length + (*ds)->episodes()[1].length);
  EXPECT_EQ((*ds)->info().raw_info["file_count"], 2);
  // Episode 2 is house_1's traj_0: its video is beside that file.
  auto v = (*ds)->Video(2, "exo_camera_1");
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(v->path, (fs::path(s.dir) / "house_1" / "episode_00000000_exo_camera_1_batch_1_of_1.mp4").string());
  EXPECT_EQ((*ds)->episodes()[2].task, (*ds)->episodes()[0].task);
}

TEST(MolmoBot, DepthAndSegmentationEntriesAreNotCameras) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  hid_t f = OpenRead(s.h5);
  hsize_t T = Dims(f, "traj_0/obs/agent/qpos")[0];
  H5Fclose(f);
  {
    Edit e(s.h5);
    e.Rows("traj_0/obs/sensor_data/exo_camera_1_seg", std::vector<std::string>(T, "x"), 16);  // a (T, 16) array
  }
  {
    // A depth stream's file name entry, as the writer stores it.
    hid_t w = H5Fopen(s.h5.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    std::string name = "episode_00000000_exo_camera_1_depth_batch_1_of_1.mp4";
    std::vector<uint8_t> bytes(100, 0);
    std::copy(name.begin(), name.end(), bytes.begin());
    hsize_t dims[1] = {100};
    hid_t space = H5Screate_simple(1, dims, nullptr);
    hid_t d = H5Dcreate2(w, "traj_0/obs/sensor_data/exo_camera_1_depth", H5T_STD_U8LE, space, H5P_DEFAULT, H5P_DEFAULT,
                         H5P_DEFAULT);
    EXPECT_GE(H5Dwrite(d, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes.data()), 0);
    H5Dclose(d);
    H5Sclose(space);
    H5Fclose(w);
  }
  auto ds = Dataset::Open(s.h5);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  ASSERT_EQ((*ds)->info().cameras.size(), 2u);
  EXPECT_EQ((*ds)->info().cameras[0].key, "exo_camera_1");
  EXPECT_EQ((*ds)->info().cameras[1].key, "wrist_camera");
}

TEST(MolmoBot, UnrepairedSensorDataFallsBackToTheNamingConvention) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  {
    Edit e(s.h5);
    e.Delete("traj_1/obs/sensor_data/exo_camera_1");
    e.Delete("traj_1/obs/sensor_data/wrist_camera");
  }
  auto ds = Dataset::Open(s.h5);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  auto v = (*ds)->Video(1, "exo_camera_1");
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(v->path, (fs::path(s.house) / "episode_00000001_exo_camera_1_batch_1_of_1.mp4").string());

  // Without the mp4 the error names the expected file and how it was derived.
  fs::remove(v->path);
  auto missing = (*ds)->Video(1, "exo_camera_1");
  ASSERT_EQ(missing.status().code(), StatusCode::kNotFound);
  const std::string m = MessageOf(missing.status());
  EXPECT_NE(m.find(s.h5 + ": /traj_1"), std::string::npos) << m;
  EXPECT_NE(m.find("episode_00000001_exo_camera_1_batch_1_of_1.mp4"), std::string::npos) << m;
  EXPECT_NE(m.find("naming convention"), std::string::npos) << m;
  EXPECT_NE(m.find("repair_video_paths.py"), std::string::npos) << m;
}

TEST(MolmoBot, MissingMp4NamedBySensorData) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  fs::remove(fs::path(s.house) / "episode_00000000_wrist_camera_batch_1_of_1.mp4");
  auto ds = Dataset::Open(s.h5);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  EXPECT_TRUE((*ds)->info().cameras[0].present);
  EXPECT_FALSE((*ds)->info().cameras[1].present) << "the first episode's wrist mp4 is gone";
  auto v = (*ds)->Video(0, "wrist_camera");
  ASSERT_EQ(v.status().code(), StatusCode::kNotFound);
  EXPECT_NE(MessageOf(v.status()).find("/traj_0/obs/sensor_data/wrist_camera"), std::string::npos)
      << v.status().message();
  EXPECT_NE(MessageOf(v.status()).find("episode_00000000_wrist_camera_batch_1_of_1.mp4"), std::string::npos);
  // Frames and labels do not need the videos.
  EXPECT_TRUE((*ds)->ReadFrames(0).ok());
}

// --- malformed inputs -----------------------------------------------------------------------

Status OpenError(const std::string& path) {
  auto ds = Dataset::Open(path);
  return ds.ok() ? Status::Ok() : ds.status();
}

TEST(MolmoBot, MissingArrayNamesFileAndPath) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  { Edit(s.h5).Delete("traj_1/obs/agent/qpos"); }
  Status st = OpenError(s.h5);
  EXPECT_EQ(st.code(), StatusCode::kCorrupt);
  EXPECT_EQ(st.message(), s.h5 + ": /traj_1/obs/agent/qpos: missing");
}

TEST(MolmoBot, MissingActionFields) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  {
    Edit e(s.h5);
    e.Delete("traj_0/actions/commanded_action");
    e.Delete("traj_0/actions/joint_pos");
  }
  Status st = OpenError(s.h5);
  EXPECT_EQ(st.code(), StatusCode::kCorrupt);
  EXPECT_NE(st.message().find(s.h5 + ": /traj_0/actions/commanded_action: missing"), std::string::npos) << st.message();
}

TEST(MolmoBot, WrongShapeNamesFileAndPath) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  hid_t f = OpenRead(s.h5);
  hsize_t T = Dims(f, "traj_0/obs/agent/qpos")[0];
  H5Fclose(f);
  { Edit(s.h5).Doubles("traj_0/obs/extra/tcp_pose", {T, 6}, 0.5); }
  Status st = OpenError(s.h5);
  EXPECT_EQ(st.code(), StatusCode::kCorrupt);
  EXPECT_NE(st.message().find(s.h5 + ": /traj_0/obs/extra/tcp_pose: expected a float [" + std::to_string(T) + ", 7]"),
            std::string::npos)
      << st.message();

  // A per-step array with the wrong number of rows.
  Sample s2 = MakeSample(tmp, "second");
  { Edit(s2.h5).Ints("traj_1/obs/extra/policy_phase", {1, 2, 3}); }
  st = OpenError(s2.h5);
  EXPECT_EQ(st.code(), StatusCode::kCorrupt);
  EXPECT_NE(st.message().find("/traj_1/obs/extra/policy_phase: expected"), std::string::npos) << st.message();
}

TEST(MolmoBot, ActionsJsonGarbageNamesTheRow) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  // traj_1: Open reads only its shapes; the rows are parsed when its frames are read.
  auto rows = RawRows(s.h5, "traj_1/actions/commanded_action");
  std::vector<std::string> text;
  for (const auto& r : rows) text.push_back(r.dump());
  auto frames_error = [&](const std::vector<std::string>& t) {
    { Edit(s.h5).Rows("traj_1/actions/commanded_action", t); }
    auto ds = Dataset::Open(s.h5);
    EXPECT_TRUE(ds.ok()) << ds.status().ToString();
    if (!ds.ok()) return ds.status();
    EXPECT_TRUE((*ds)->ReadFrames(0).ok());
    auto f = (*ds)->ReadFrames(1);
    return f.ok() ? Status::Ok() : f.status();
  };
  auto bad = text;
  bad[5] = "{\"arm\": [0.1, 0.2";  // truncated JSON
  Status st = frames_error(bad);
  EXPECT_EQ(st.code(), StatusCode::kCorrupt);
  EXPECT_EQ(st.message().rfind(s.h5 + ": /traj_1/actions/commanded_action row 5: not JSON", 0), 0u) << st.message();

  bad[5] = "{\"arm\":[1,2,3],\"gripper\":[0]}";  // JSON, but not the layout
  st = frames_error(bad);
  EXPECT_NE(st.message().find("/traj_1/actions/commanded_action row 5: key 'arm': expected 7 numbers"),
            std::string::npos)
      << st.message();

  bad[5] = "{}";  // the done sentinel only in the last row
  st = frames_error(bad);
  EXPECT_NE(st.message().find("row 5: empty action {}; only the last row may be the done sentinel"), std::string::npos)
      << st.message();

  bad[5] = "[1, 2]";
  st = frames_error(bad);
  EXPECT_NE(st.message().find("row 5: expected a JSON object, got array"), std::string::npos) << st.message();

  // traj_0 fixes the layout: Open parses its action rows.
  { Edit(s.h5).Rows("traj_1/actions/commanded_action", text); }
  auto rows0 = RawRows(s.h5, "traj_0/actions/commanded_action");
  std::vector<std::string> text0;
  for (const auto& r : rows0) text0.push_back(r.dump());
  text0[3] = "not json at all";
  { Edit(s.h5).Rows("traj_0/actions/commanded_action", text0); }
  st = OpenError(s.h5);
  EXPECT_EQ(st.code(), StatusCode::kCorrupt);
  EXPECT_EQ(st.message().rfind(s.h5 + ": /traj_0/actions/commanded_action row 3: not JSON", 0), 0u) << st.message();
  text0[3] = "{\"arm\":[1,2,3]}";
  { Edit(s.h5).Rows("traj_0/actions/commanded_action", text0); }
  st = OpenError(s.h5);
  EXPECT_EQ(st.message(), s.h5 + ": /traj_0/actions/commanded_action row 3: key 'arm': 3 values, earlier rows have 7");
}

TEST(MolmoBot, JointPosFallbackHoldsThroughTheDoneSentinel) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  { Edit(s.h5).Delete("traj_0/actions/commanded_action"); }
  { Edit(s.h5).Delete("traj_1/actions/commanded_action"); }
  auto ds = Dataset::Open(s.h5);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  EXPECT_EQ((*ds)->info().action_names.front(), "joint_pos.arm.0");
  EXPECT_EQ((*ds)->info().raw_info["action_field"], "joint_pos");
  auto jp = RawRows(s.h5, "traj_0/actions/joint_pos");
  const size_t T = jp.size();
  EXPECT_EQ(jp[T - 1], json::object()) << "joint_pos ends with the done sentinel";
  auto f = (*ds)->ReadFrames(0);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  ASSERT_EQ(f->frames, static_cast<int64_t>(T) - 1);
  for (int64_t r = 0; r + 1 < f->frames; ++r) EXPECT_DOUBLE_EQ(f->Action(r, 0), jp[r + 1]["arm"][0].get<double>());
  // The frame before the sentinel keeps the previous command.
  for (int i = 0; i < f->action_dim; ++i) EXPECT_DOUBLE_EQ(f->Action(f->frames - 1, i), f->Action(f->frames - 2, i));
}

TEST(MolmoBot, ObsSceneNotJson) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  { Edit(s.h5).ScalarString("traj_1/obs_scene", "task: pick the apple"); }
  Status st = OpenError(s.h5);
  EXPECT_EQ(st.code(), StatusCode::kCorrupt);
  EXPECT_EQ(st.message().rfind(s.h5 + ": /traj_1/obs_scene: not JSON", 0), 0u) << st.message();

  { Edit(s.h5).ScalarString("traj_1/obs_scene", "[1, 2]"); }
  st = OpenError(s.h5);
  EXPECT_EQ(st.message(), s.h5 + ": /traj_1/obs_scene: expected a JSON object, got array");

  { Edit(s.h5).Delete("traj_1/obs_scene"); }
  st = OpenError(s.h5);
  EXPECT_EQ(st.message(), s.h5 + ": /traj_1/obs_scene: missing");
}

TEST(MolmoBot, ObsSceneVariants) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  // An id -> name phase map, a bare Infinity (Python's json.dumps of inf), no policy_dt_ms,
  // no referral expressions: object names come from the simulator names.
  const std::string scene =
      R"({"task_description": "put the cup away", "frozen_config": {"horizon": Infinity},
          "policy_phases": {"2": "approach_object", "3": "descend"},
          "object_name": "Cup_3_a1b2c3d4e5", "place_receptacle_name": "Shelf_12"})";
  { Edit(s.h5).ScalarString("traj_0/obs_scene", scene); }
  auto ti = RawRows(s.h5, "traj_0/obs/extra/task_info");
  std::vector<std::string> text;
  for (const auto& r : ti) text.push_back(r.dump());
  text.back() = R"({"position_error":Infinity,"success":false,"worst":-Infinity,"nan":NaN,"note":"Infinity"})";
  { Edit(s.h5).Rows("traj_0/obs/extra/task_info", text, 4000); }
  auto ds = Dataset::Open(s.h5);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  EXPECT_DOUBLE_EQ((*ds)->info().fps, 15) << "no policy_dt_ms: the default";
  EXPECT_EQ((*ds)->episodes()[0].task, "put the cup away");
  auto labels = (*ds)->Labels(0);
  ASSERT_TRUE(labels.ok());
  EXPECT_EQ((*labels)[1].label, "approach object");
  EXPECT_EQ((*labels)[2].label, "descend");
  EXPECT_EQ((*labels)[0].label, "gripper open") << "ids missing from the map keep the planner's names";
  auto meta = (*ds)->Metadata(0);
  ASSERT_TRUE(meta.ok()) << meta.status().ToString();
  EXPECT_EQ((*meta)->objects, (std::vector<std::string>{"cup", "shelf"}));
  EXPECT_TRUE((*meta)->raw["frozen_config"]["horizon"].is_null());
  const json& info = (*meta)->raw["task_info"];
  EXPECT_TRUE(info["position_error"].is_null());
  EXPECT_TRUE(info["worst"].is_null());
  EXPECT_TRUE(info["nan"].is_null());
  EXPECT_EQ(info["note"], "Infinity") << "inside a string it is text";
  EXPECT_EQ(info["success"], false);
}

TEST(MolmoBot, PhasesAtTheTrajectoryRootOrNone) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  auto ids = RawInts(s.h5, "traj_0/obs/extra/policy_phase");
  {
    Edit e(s.h5);
    e.Delete("traj_0/obs/extra/policy_phase");
    e.Ints("traj_0/policy_phase", ids);
    e.Delete("traj_1/obs/extra/policy_phase");
  }
  auto ds = Dataset::Open(s.h5);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  auto l0 = (*ds)->Labels(0);
  ASSERT_TRUE(l0.ok());
  EXPECT_EQ(l0->size(), 10u);
  auto l1 = (*ds)->Labels(1);
  ASSERT_TRUE(l1.ok());
  EXPECT_TRUE(l1->empty()) << "no phase ids: no labels (the labels strategy falls back to the whole clip)";
}

TEST(MolmoBot, ValidTrajMaskSkipsInvalidTrajectories) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  { Edit(s.h5).Bools("valid_traj_mask", {0, 1}); }
  auto ds = Dataset::Open(s.h5);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  ASSERT_EQ((*ds)->episodes().size(), 1u);
  EXPECT_EQ((*ds)->episodes()[0].index, 1);
  EXPECT_TRUE((*ds)->ReadFrames(1).ok());
  EXPECT_EQ((*ds)->ReadFrames(0).status().code(), StatusCode::kNotFound);
}

TEST(MolmoBot, NotMolmoBot) {
  TempDir tmp("molmo");
  // A robomimic file is not MolmoBot's; an empty directory is no dataset.
  hid_t f = H5Fcreate((tmp / "demo.h5").c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  H5Gclose(H5Gcreate2(f, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
  H5Fclose(f);
  EXPECT_FALSE(IsMolmoBotFile(tmp / "demo.h5"));
  auto ds = Dataset::Open(tmp / "demo.h5");
  EXPECT_NE(ds.status().message().find("demo_N"), std::string::npos) << ds.status().message();
  EXPECT_FALSE(IsMolmoBotDirectory(tmp.path().string()));
  fs::create_directories(tmp / "empty");
  EXPECT_EQ(Dataset::Open(tmp / "empty").status().code(), StatusCode::kInvalidArgument);
  demian::testing::WriteFile(tmp / "trajectories_batch_1_of_1.h5", "not hdf5");
  EXPECT_FALSE(IsMolmoBotFile(tmp / "trajectories_batch_1_of_1.h5"));
  EXPECT_EQ(OpenMolmoBot(tmp / "trajectories_batch_1_of_1.h5").status().message(),
            (tmp / "trajectories_batch_1_of_1.h5") + ": not an HDF5 file");
}

TEST(Mp4Probe, SizeAndCodecOrClearErrors) {
  TempDir tmp("molmo");
  Sample s = MakeSample(tmp);
  const std::string mp4 = (fs::path(s.house) / "episode_00000001_wrist_camera_batch_1_of_1.mp4").string();
  auto info = ProbeMp4(mp4);
  ASSERT_TRUE(info.ok()) << info.status().ToString();
  EXPECT_EQ(info->width, 64);
  EXPECT_EQ(info->height, 48);
  EXPECT_TRUE(info->codec == "h264" || info->codec == "mpeg4") << info->codec;
  // Truncated: the moov box (written last by FFmpeg) is cut.
  std::string bytes = demian::testing::ReadFile(mp4);
  demian::testing::WriteFile(tmp / "cut.mp4", bytes.substr(0, bytes.size() - 100));
  auto cut = ProbeMp4(tmp / "cut.mp4");
  EXPECT_EQ(cut.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(cut.status().message().find(tmp / "cut.mp4"), std::string::npos) << cut.status().message();
  demian::testing::WriteFile(tmp / "text.mp4", "hello, this is not a video at all");
  EXPECT_EQ(ProbeMp4(tmp / "text.mp4").status().code(), StatusCode::kCorrupt);
  EXPECT_EQ(ProbeMp4(tmp / "absent.mp4").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(ParseMoov(std::string_view("\0\0\0\x20trak", 8)).status().message(), "moov: truncated box");
}

// --- the parsing layer ------------------------------------------------------------------------

TEST(MolmoBotParse, LenientJson) {
  using molmobot::ParseLenientJson;
  auto j = ParseLenientJson(R"({"a": Infinity, "b": [-Infinity, NaN, 1.5], "c": "NaN Infinity", "d": "\"Infinity"})");
  ASSERT_TRUE(j.ok()) << j.status().ToString();
  EXPECT_TRUE((*j)["a"].is_null());
  EXPECT_TRUE((*j)["b"][0].is_null());
  EXPECT_TRUE((*j)["b"][1].is_null());
  EXPECT_EQ((*j)["b"][2], 1.5);
  EXPECT_EQ((*j)["c"], "NaN Infinity");
  EXPECT_EQ((*j)["d"], "\"Infinity");
  // Only those exact bare tokens.
  EXPECT_FALSE(ParseLenientJson(R"({"a": Infinityx})").ok());
  EXPECT_FALSE(ParseLenientJson(R"({"a": inf})").ok());
  EXPECT_FALSE(ParseLenientJson(R"({"a": -NaN})").ok());
  EXPECT_FALSE(ParseLenientJson("").ok());
  EXPECT_FALSE(ParseLenientJson("   ").ok());
  EXPECT_EQ(ParseLenientJson(std::string(300, '[') + std::string(300, ']')).status().message(),
            "JSON nested deeper than 256 levels");
  EXPECT_EQ(molmobot::TrimNul(std::string_view("{}\0\0junk", 8)), "{}");
}

TEST(MolmoBotParse, LayoutAndFlatten) {
  auto row = json::parse(R"({"gripper": [255], "arm": [1, 2, 3], "base": 0.5})");
  auto layout = molmobot::LayoutOf(row);
  ASSERT_TRUE(layout.ok());
  EXPECT_EQ(layout->width(), 5);
  EXPECT_EQ(layout->Names("a"), (std::vector<std::string>{"a.arm.0", "a.arm.1", "a.arm.2", "a.base.0", "a.gripper.0"}));
  double out[5];
  ASSERT_TRUE(molmobot::Flatten(row, *layout, out).ok());
  EXPECT_EQ(out[0], 1);
  EXPECT_EQ(out[3], 0.5);
  EXPECT_EQ(out[4], 255);
  EXPECT_FALSE(molmobot::LayoutOf(json::object()).ok());
  EXPECT_FALSE(molmobot::LayoutOf(json::parse(R"({"arm": [[1]]})")).ok());
  EXPECT_FALSE(molmobot::LayoutOf(json::parse(R"({"arm": "x"})")).ok());
  EXPECT_EQ(molmobot::Flatten(json::parse(R"({"arm": [1, 2, 3], "base": 1, "grip": [1]})"), *layout, out).message(),
            "key 'gripper' missing (the first row has it)");
}

TEST(MolmoBotParse, UnionLayoutAndPartialRows) {
  molmobot::VectorLayout layout;
  ASSERT_TRUE(molmobot::MergeLayout(json::parse(R"({"arm": [1, 2]})"), &layout).ok());
  ASSERT_TRUE(
      molmobot::MergeLayout(json::parse(R"({"gripper": [9], "arm": [3, 4], "base": [0, 0, 0]})"), &layout).ok());
  EXPECT_EQ(layout.Names("c"),
            (std::vector<std::string>{"c.arm.0", "c.arm.1", "c.base.0", "c.base.1", "c.base.2", "c.gripper.0"}));
  EXPECT_EQ(molmobot::MergeLayout(json::parse(R"({"arm": [1]})"), &layout).message(),
            "key 'arm': 1 values, earlier rows have 2");
  std::vector<double> out(6, -1);
  std::vector<bool> present;
  ASSERT_TRUE(
      molmobot::FlattenPresent(json::parse(R"({"arm": [5, 6], "other": 1})"), layout, out.data(), &present).ok());
  EXPECT_EQ(present, (std::vector<bool>{true, false, false}));
  EXPECT_EQ(out, (std::vector<double>{5, 6, -1, -1, -1, -1}));
  EXPECT_FALSE(molmobot::FlattenPresent(json::parse(R"({"gripper": [1, 2]})"), layout, out.data(), &present).ok());
}

TEST(MolmoBotParse, SceneAndPhases) {
  auto s = molmobot::ParseObsScene(json::parse(
      R"({"task_description": "t", "policy_dt_ms": 100, "policy_phases": {"lift": 5, "7": "put_down", "x": [1]},
          "referral_expressions": {"pickup_obj": [["mug", 0.2], ["blue mug", 0.8]]},
          "object_name": "ignored_because_referred", "place_receptacle_name": "Plate_4",
          "objects": ["spoon", {"category": "fork"}, {"name": "Knife_2"}]})"));
  EXPECT_EQ(s.task, "t");
  EXPECT_DOUBLE_EQ(molmobot::FpsFromPolicyDt(s.policy_dt_ms), 10);
  EXPECT_EQ(s.phases, (std::map<int64_t, std::string>{{5, "lift"}, {7, "put_down"}}));
  EXPECT_EQ(s.objects, (std::vector<std::string>{"blue mug", "plate", "spoon", "fork", "knife"}));
  EXPECT_EQ(molmobot::PhaseName(7, s.phases), "put down");
  EXPECT_EQ(molmobot::PhaseName(9, s.phases), "go home");
  EXPECT_EQ(molmobot::PhaseName(-1, {}), "unknown");
  EXPECT_EQ(molmobot::PhaseName(42, {}), "phase 42");
  EXPECT_NEAR(molmobot::FpsFromPolicyDt(66.6667), 15, 0);
  EXPECT_NEAR(molmobot::FpsFromPolicyDt(30), 33.333333, 1e-5);
  EXPECT_EQ(molmobot::FpsFromPolicyDt(0), 0);
  auto spans = molmobot::PhaseSpans({1, 1, 2, 2, 2, 9, 9}, 6, {});
  ASSERT_EQ(spans.size(), 3u);
  EXPECT_EQ(spans[2].from, 5);
  EXPECT_EQ(spans[2].to, 6);
  EXPECT_EQ(spans[2].label, "go home");
  EXPECT_TRUE(molmobot::ParseObsScene(json::array()).objects.empty());
}

}  // namespace molmobot_test
}  // namespace
}  // namespace demian::dataset
