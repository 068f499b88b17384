#include "dataset/hdf5.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <functional>

#include "dataset/hdf5_loader.h"
#include "dataset/hdf5_lzf.h"
#include "testing/testing.h"

namespace demian::dataset {
namespace {
namespace hdf5_test {

using demian::testing::TempDir;
using demian::testing::WriteFile;

// Writes robomimic-layout files with the HDF5 C API, so the reader is checked against files
// whose every byte the test controls.
class Writer {
 public:
  explicit Writer(const std::string& path) {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    EXPECT_TRUE(RegisterLzfFilter().ok());
    file_ = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    EXPECT_GE(file_, 0);
  }
  ~Writer() { H5Fclose(file_); }

  hid_t file() const { return file_; }

  hid_t Group(hid_t parent, const std::string& name) {
    hid_t g = H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    groups_.push_back(g);
    return g;
  }

  // A dataset of `dims`, filled with fill(i) for flat index i; compression "gzip", "lzf" or "".
  void Dataset(hid_t parent, const std::string& name, std::vector<hsize_t> dims, hid_t type,
               const std::string& compression, const std::function<double(size_t)>& fill) {
    size_t n = 1;
    for (auto d : dims) n *= d;
    hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
    hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    if (!compression.empty()) {
      std::vector<hsize_t> chunk = dims;
      chunk[0] = std::max<hsize_t>(1, std::min<hsize_t>(dims[0], 4));
      H5Pset_chunk(dcpl, static_cast<int>(chunk.size()), chunk.data());
      if (compression == "gzip") H5Pset_deflate(dcpl, 4);
      if (compression == "lzf") {
        EXPECT_GE(H5Pset_filter(dcpl, kLzfFilterId, H5Z_FLAG_OPTIONAL, 0, nullptr), 0);
      }
    }
    hid_t d = H5Dcreate2(parent, name.c_str(), type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    EXPECT_GE(d, 0) << name;
    std::vector<double> values(n);
    for (size_t i = 0; i < n; ++i) values[i] = fill(i);
    if (type == H5T_NATIVE_UINT8) {
      std::vector<uint8_t> bytes(values.begin(), values.end());
      EXPECT_GE(H5Dwrite(d, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes.data()), 0);
    } else {
      EXPECT_GE(H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), 0);
    }
    H5Dclose(d);
    H5Pclose(dcpl);
    H5Sclose(space);
  }

  // A variable-length UTF-8 string attribute, as h5py writes str attributes.
  void StringAttr(hid_t obj, const std::string& name, const std::string& value) {
    hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, H5T_VARIABLE);
    H5Tset_cset(type, H5T_CSET_UTF8);
    hid_t space = H5Screate(H5S_SCALAR);
    hid_t a = H5Acreate2(obj, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT);
    const char* p = value.c_str();
    H5Awrite(a, type, &p);
    H5Aclose(a);
    H5Sclose(space);
    H5Tclose(type);
  }

  void IntAttr(hid_t obj, const std::string& name, int64_t value) {
    hid_t space = H5Screate(H5S_SCALAR);
    hid_t a = H5Acreate2(obj, name.c_str(), H5T_STD_I64LE, space, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(a, H5T_NATIVE_INT64, &value);
    H5Aclose(a);
    H5Sclose(space);
  }

  void Close() {
    for (auto g : groups_) H5Gclose(g);
    groups_.clear();
  }

 private:
  hid_t file_ = -1;
  std::vector<hid_t> groups_;
};

// Storage bytes of a dataset and whether it was created with the LZF filter.
std::pair<hsize_t, bool> StorageOf(const std::string& path, const std::string& dset) {
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  hid_t d = H5Dopen2(f, dset.c_str(), H5P_DEFAULT);
  hid_t dcpl = H5Dget_create_plist(d);
  unsigned flags = 0;
  size_t n = 0;
  bool lzf = H5Pget_filter_by_id2(dcpl, kLzfFilterId, &flags, &n, nullptr, 0, nullptr, nullptr) >= 0;
  hsize_t bytes = H5Dget_storage_size(d);
  H5Pclose(dcpl);
  H5Dclose(d);
  H5Fclose(f);
  return {bytes, lzf};
}

// Value of element (frame, col) of a demo's dataset, distinct per demo and key.
double Value(int demo, int key, size_t frame, size_t col) { return demo * 1000 + key * 100 + frame + col * 0.125; }

// Two demos (demo_0 with gzip, demo_1 with LZF, plus demo_10 to check numeric ordering is not
// required to be dense): actions [N, 12] float32, eef_pos [N, 3], eef_quat [N, 4], gripper
// qpos [N, 2], one camera [N, 4, 6, 3] uint8.
void WriteRobomimic(const std::string& path, std::function<void(Writer&, hid_t data)> extra = nullptr) {
  Writer w(path);
  hid_t data = w.Group(w.file(), "data");
  w.StringAttr(data, "env_args",
               R"({"env_name": "PnPCounterToSink", "type": 1, "env_kwargs": {"robots": ["PandaOmron"], "control_freq": 25}})");
  w.IntAttr(data, "total", 13);
  struct DemoSpec {
    int number, frames;
    const char* compression;
    const char* lang;
  } demos[] = {{0, 5, "gzip", "pick the apple from the counter and place it in the sink"},
               {10, 3, "", "open the cabinet"},
               {1, 5, "lzf", "turn on the faucet"}};
  for (const auto& d : demos) {
    hid_t g = w.Group(data, "demo_" + std::to_string(d.number));
    w.IntAttr(g, "num_samples", d.frames);
    w.StringAttr(g, "ep_meta",
                 std::string(R"({"lang": ")") + d.lang +
                     R"(", "layout_id": 3, "style_id": 7, "object_cfgs": [{"name": "obj", "info": {"cat": "apple"}},
                        {"name": "distr_counter"}], "fixtures": {"sink_main": {}, "counter_1": {}},
                        "fixture_refs": {"sink": "sink_main"}})");
    hsize_t n = static_cast<hsize_t>(d.frames);
    w.Dataset(g, "actions", {n, 12}, H5T_NATIVE_FLOAT, d.compression,
              [&](size_t i) { return Value(d.number, 0, i / 12, i % 12); });
    w.Dataset(g, "states", {n, 20}, H5T_NATIVE_DOUBLE, d.compression, [](size_t i) { return 0.0; });
    hid_t obs = w.Group(g, "obs");
    const char* keys[] = {"robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"};
    const hsize_t widths[] = {3, 4, 2};
    for (int k = 0; k < 3; ++k) {
      w.Dataset(obs, keys[k], {n, widths[k]}, H5T_NATIVE_DOUBLE, d.compression,
                [&](size_t i) { return Value(d.number, k + 1, i / widths[k], i % widths[k]); });
    }
    w.Dataset(obs, "robot0_agentview_left_image", {n, 4, 6, 3}, H5T_NATIVE_UINT8, d.compression,
              [&](size_t i) { return static_cast<double>((i * 7 + d.number) % 251); });
  }
  if (extra) extra(w, data);
  w.Close();
}

// libhdf5, and the libcurl and TLS libraries Debian's build of it needs, are loaded by the first
// HDF5 file a process reads (hdf5_loader.h), not by every demian process.
TEST(Hdf5, IsLoadedOnlyWhenAnHdf5FileIsRead) {
  auto r = demian::testing::Run({"env", "LD_DEBUG=libs", demian::testing::DemianBin(), "--help"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_NE(r.err.find("libduckdb"), std::string::npos) << "LD_DEBUG=libs printed no library loads";
  EXPECT_EQ(r.err.find("libhdf5"), std::string::npos);
  EXPECT_EQ(r.err.find("libcurl"), std::string::npos);
  Status s = Hdf5Status();
  EXPECT_TRUE(s.ok()) << s.ToString();
}

TEST(Hdf5, ReadsEveryField) {
  TempDir dir;
  std::string path = dir / "demo.hdf5";
  WriteRobomimic(path);
  EXPECT_TRUE(StorageOf(path, "/data/demo_1/obs/robot0_eef_pos").second);  // demo_1 is the LZF one
  auto opened = OpenHdf5(path);
  ASSERT_TRUE(opened.ok()) << opened.status().ToString();
  const Dataset& ds = **opened;
  const Info& info = ds.info();
  EXPECT_EQ(info.format, Format::kHdf5);
  EXPECT_EQ(info.robot_type, "PandaOmron");
  EXPECT_DOUBLE_EQ(info.fps, 25);
  EXPECT_EQ(info.total_episodes, 3);
  EXPECT_EQ(info.total_frames, 13);
  EXPECT_EQ(info.total_tasks, 3);
  EXPECT_EQ(info.state_dim, 9);
  EXPECT_EQ(info.action_dim, 12);
  ASSERT_EQ(info.state_names.size(), 9u);
  EXPECT_EQ(info.state_names[0], "robot0_eef_pos.x");
  EXPECT_EQ(info.state_names[6], "robot0_eef_quat.w");
  EXPECT_EQ(info.state_names[8], "robot0_gripper_qpos.1");
  EXPECT_EQ(info.raw_info["env_args"]["env_name"], "PnPCounterToSink");
  ASSERT_EQ(info.cameras.size(), 1u);
  EXPECT_EQ(info.cameras[0].key, "robot0_agentview_left_image");
  EXPECT_EQ(info.cameras[0].codec, "raw");
  EXPECT_EQ(info.cameras[0].width, 6);
  EXPECT_EQ(info.cameras[0].height, 4);
  EXPECT_TRUE(info.cameras[0].present);
  EXPECT_EQ(ds.id().size(), 16u);

  // Episodes sorted by demo number, not by name.
  const auto& eps = ds.episodes();
  ASSERT_EQ(eps.size(), 3u);
  EXPECT_EQ(eps[0].index, 0);
  EXPECT_EQ(eps[1].index, 1);
  EXPECT_EQ(eps[2].index, 10);
  EXPECT_EQ(eps[1].length, 5);
  EXPECT_EQ(eps[1].global_from, 5);
  EXPECT_EQ(eps[2].global_from, 10);
  EXPECT_EQ(eps[1].task, "turn on the faucet");
  EXPECT_EQ(ds.Find(10), 2);

  // Frames of the gzip demo and of the LZF demo.
  for (int demo : {0, 1}) {
    auto f = ds.ReadFrames(demo);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    ASSERT_EQ(f->frames, 5);
    ASSERT_EQ(f->state_dim, 9);
    ASSERT_EQ(f->action_dim, 12);
    for (int64_t t = 0; t < 5; ++t) {
      EXPECT_FLOAT_EQ(static_cast<float>(f->Action(t, 11)), static_cast<float>(Value(demo, 0, t, 11)));
      EXPECT_DOUBLE_EQ(f->State(t, 0), Value(demo, 1, t, 0));
      EXPECT_DOUBLE_EQ(f->State(t, 2), Value(demo, 1, t, 2));
      EXPECT_DOUBLE_EQ(f->State(t, 3), Value(demo, 2, t, 0));
      EXPECT_DOUBLE_EQ(f->State(t, 6), Value(demo, 2, t, 3));
      EXPECT_DOUBLE_EQ(f->State(t, 8), Value(demo, 3, t, 1));
      EXPECT_DOUBLE_EQ(f->timestamp[t], t / 25.0);
    }
  }

  // One image frame through the VideoSource decoder.
  auto v = ds.Video(1, "robot0_agentview_left_image");
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_TRUE(v->path.empty());
  EXPECT_EQ(v->frames, 5);
  ASSERT_TRUE(v->decode);
  auto img = v->decode(2);
  ASSERT_TRUE(img.ok()) << img.status().ToString();
  EXPECT_EQ(img->width, 6);
  EXPECT_EQ(img->height, 4);
  ASSERT_EQ(img->rgb.size(), 72u);
  for (size_t i = 0; i < 72; ++i) {
    size_t flat = 2 * 72 + i;
    ASSERT_EQ(img->rgb[i], (flat * 7 + 1) % 251) << i;
  }
  EXPECT_FALSE(v->decode(5).ok());
  EXPECT_EQ(ds.Video(1, "nope").status().code(), StatusCode::kNotFound);

  // Metadata from ep_meta.
  auto meta = ds.Metadata(0);
  ASSERT_TRUE(meta.ok());
  ASSERT_TRUE(meta->has_value());
  EXPECT_EQ((*meta)->objects, (std::vector<std::string>{"apple", "distr_counter"}));
  EXPECT_EQ((*meta)->fixtures, (std::vector<std::string>{"sink_main", "counter_1"}));
  EXPECT_EQ((*meta)->scene, "layout 3, style 7");
  EXPECT_EQ((*meta)->raw["lang"], "pick the apple from the counter and place it in the sink");

  auto labels = ds.Labels(0);
  ASSERT_TRUE(labels.ok());
  EXPECT_TRUE(labels->empty());
  EXPECT_EQ(ds.ReadFrames(2).status().code(), StatusCode::kNotFound);
}

TEST(Hdf5, LzfCompressedChunksDecompress) {
  TempDir dir;
  std::string path = dir / "lzf.hdf5";
  const hsize_t frames = 400;
  {
    Writer w(path);
    hid_t data = w.Group(w.file(), "data");
    hid_t g = w.Group(data, "demo_0");
    w.IntAttr(g, "num_samples", frames);
    // Repetitive values, so LZF really shrinks the chunks (a chunk that does not shrink would
    // be stored raw and prove nothing).
    w.Dataset(g, "actions", {frames, 12}, H5T_NATIVE_DOUBLE, "lzf", [](size_t i) { return double((i / 12) % 3); });
    w.Close();
  }
  auto [bytes, lzf] = StorageOf(path, "/data/demo_0/actions");
  EXPECT_TRUE(lzf);
  EXPECT_LT(bytes, frames * 12 * 8 / 4);
  auto ds = OpenHdf5(path);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  auto f = (*ds)->ReadFrames(0);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  for (hsize_t t = 0; t < frames; ++t) ASSERT_DOUBLE_EQ(f->Action(t, 5), double(t % 3)) << t;
}

TEST(Hdf5, OpensThroughDatasetOpen) {
  TempDir dir;
  std::string path = dir / "demo.h5";
  WriteRobomimic(path);
  auto ds = Dataset::Open(path);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  EXPECT_EQ((*ds)->info().format, Format::kHdf5);
  EXPECT_STREQ(FormatName((*ds)->info().format), "hdf5");
}

TEST(Hdf5, DefaultsWithoutOptionalAttributes) {
  TempDir dir;
  std::string path = dir / "bare.hdf5";
  {
    Writer w(path);
    hid_t data = w.Group(w.file(), "data");
    hid_t g = w.Group(data, "demo_0");
    w.Dataset(g, "actions", {4, 7}, H5T_NATIVE_DOUBLE, "", [](size_t i) { return double(i); });
    w.Close();
  }
  auto ds = OpenHdf5(path);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  EXPECT_DOUBLE_EQ((*ds)->info().fps, 20);
  EXPECT_EQ((*ds)->episodes()[0].length, 4);  // from the actions' length
  EXPECT_EQ((*ds)->info().state_dim, 0);
  EXPECT_TRUE((*ds)->info().cameras.empty());
  auto meta = (*ds)->Metadata(0);
  ASSERT_TRUE(meta.ok());
  EXPECT_FALSE(meta->has_value());
  auto f = (*ds)->ReadFrames(0);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_DOUBLE_EQ(f->Action(3, 6), 27);
}

void ExpectCorrupt(const std::string& path, const std::string& fragment) {
  auto ds = OpenHdf5(path);
  ASSERT_FALSE(ds.ok()) << path;
  EXPECT_EQ(ds.status().code(), StatusCode::kCorrupt) << ds.status().ToString();
  EXPECT_NE(ds.status().message().find(path), std::string::npos) << ds.status().message();
  EXPECT_NE(ds.status().message().find(fragment), std::string::npos) << ds.status().message();
}

TEST(Hdf5, MalformedFilesGiveClearErrors) {
  TempDir dir;
  WriteFile(dir / "text.hdf5", "this is not HDF5\n");
  ExpectCorrupt(dir / "text.hdf5", "not an HDF5 file");

  {
    Writer w(dir / "nodata.hdf5");
    w.Group(w.file(), "mask");
    w.Close();
  }
  ExpectCorrupt(dir / "nodata.hdf5", "no /data group");

  {
    Writer w(dir / "nodemos.hdf5");
    w.Group(w.file(), "data");
    w.Close();
  }
  ExpectCorrupt(dir / "nodemos.hdf5", "no demo_N groups");

  {
    Writer w(dir / "rank.hdf5");
    hid_t g = w.Group(w.Group(w.file(), "data"), "demo_0");
    w.Dataset(g, "actions", {5}, H5T_NATIVE_DOUBLE, "", [](size_t) { return 0.0; });
    w.Close();
  }
  ExpectCorrupt(dir / "rank.hdf5", "/data/demo_0/actions: expected shape [frames, width], got [5]");

  {
    Writer w(dir / "rows.hdf5");
    hid_t g = w.Group(w.Group(w.file(), "data"), "demo_0");
    w.IntAttr(g, "num_samples", 5);
    w.Dataset(g, "actions", {5, 7}, H5T_NATIVE_DOUBLE, "", [](size_t) { return 0.0; });
    hid_t obs = w.Group(g, "obs");
    w.Dataset(obs, "robot0_eef_pos", {4, 3}, H5T_NATIVE_DOUBLE, "", [](size_t) { return 0.0; });
    w.Close();
  }
  ExpectCorrupt(dir / "rows.hdf5", "/data/demo_0/obs/robot0_eef_pos: has 4 rows, the demo has 5 frames");

  {
    Writer w(dir / "noactions.hdf5");
    w.Group(w.Group(w.file(), "data"), "demo_0");
    w.Close();
  }
  ExpectCorrupt(dir / "noactions.hdf5", "/data/demo_0/actions: missing");

  // A second demo whose layout differs from the first.
  WriteRobomimic(dir / "mixed.hdf5", [](Writer& w, hid_t data) {
    hid_t g = w.Group(data, "demo_20");
    w.IntAttr(g, "num_samples", 2);
    w.Dataset(g, "actions", {2, 7}, H5T_NATIVE_DOUBLE, "", [](size_t) { return 0.0; });
  });
  ExpectCorrupt(dir / "mixed.hdf5", "/data/demo_20/actions: width 7, the first demo's is 12");

  // Truncated: a valid file cut in half.
  WriteRobomimic(dir / "full.hdf5");
  std::string bytes = demian::testing::ReadFile(dir / "full.hdf5");
  WriteFile(dir / "cut.hdf5", bytes.substr(0, bytes.size() / 2));
  auto cut = OpenHdf5(dir / "cut.hdf5");
  if (cut.ok()) {  // metadata may all sit in the first half; then reading must fail cleanly
    bool any_failed = false;
    for (const auto& ep : (*cut)->episodes()) any_failed |= !(*cut)->ReadFrames(ep.index).ok();
    EXPECT_TRUE(any_failed);
  } else {
    EXPECT_EQ(cut.status().code(), StatusCode::kCorrupt);
  }

  EXPECT_EQ(OpenHdf5(dir / "missing.hdf5").status().code(), StatusCode::kNotFound);
}

}  // namespace hdf5_test
}  // namespace
}  // namespace demian::dataset
