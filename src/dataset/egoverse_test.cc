// egoverse_test.cc — the EgoVerse reader on episodes written in the authors' layout, malformed
// episodes, and the CLI (inspect, segment, annotate --backend kinematic, export) on them.

#include "dataset/egoverse.h"

#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <filesystem>
#include <string>

#include "testing/egoverse_test_corpus.h"
#include "dataset/embodiment.h"
#include "testing/testing.h"

namespace demian::dataset {
namespace {
namespace egoverse_test {

namespace fs = std::filesystem;
using namespace egoverse_fixture;
using demian::testing::RunDemian;
using demian::testing::TempDir;
using nlohmann::json;

class EgoVerseTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = tmp_.path().string() + "/corpus";
    WriteCorpus(root_);
  }
  std::string Ep(const char* name) const { return root_ + "/" + name; }

  TempDir tmp_;
  std::string root_;
};

TEST_F(EgoVerseTest, OpensADirectoryOfEpisodes) {
  auto ds = Dataset::Open(root_);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  const Info& info = (*ds)->info();
  EXPECT_EQ(info.format, Format::kEgoVerse);
  EXPECT_STREQ(FormatName(info.format), "egoverse");
  EXPECT_EQ(info.robot_type, "human_bimanual");
  EXPECT_DOUBLE_EQ(info.fps, 30);
  EXPECT_EQ(info.total_episodes, 2);
  EXPECT_EQ(info.total_frames, 250);  // total_frames, not the padded 200 + 100
  EXPECT_EQ(info.total_tasks, 2);
  EXPECT_EQ(info.state_dim, 21);
  EXPECT_EQ(info.action_dim, 0);
  ASSERT_EQ(info.state_names.size(), 21u);
  EXPECT_EQ(info.state_names[0], "left.obs_ee_pose.x");
  EXPECT_EQ(info.state_names[10], "right.obs_ee_pose.qw");
  EXPECT_EQ(info.state_names[11], "right.obs_ee_pose.qx");
  EXPECT_EQ(info.state_names[17], "obs_head_pose.qw");
  ASSERT_EQ(info.cameras.size(), 1u);
  EXPECT_EQ(info.cameras[0].key, "images.front_1");
  EXPECT_EQ(info.cameras[0].codec, "jpeg");
  EXPECT_EQ(info.cameras[0].width, 32);
  EXPECT_EQ(info.cameras[0].height, 24);
  EXPECT_TRUE(info.cameras[0].present);
  EXPECT_EQ(info.raw_info["first_episode"], kEpisodeA);
  EXPECT_EQ(info.raw_info["attributes"]["task_name"], "fold_clothes");
  ASSERT_TRUE(info.raw_info["attributes"]["intrinsics"].contains("front_1"));

  const auto& eps = (*ds)->episodes();
  ASSERT_EQ(eps.size(), 2u);
  EXPECT_EQ(eps[0].index, 0);
  EXPECT_EQ(eps[0].length, 150);
  EXPECT_EQ(eps[0].task, "fold the towel on the table");
  EXPECT_EQ(eps[0].tasks, std::vector<std::string>{"fold the towel on the table"});
  EXPECT_EQ(eps[0].global_from, 0);
  EXPECT_EQ(eps[1].index, 1);
  EXPECT_EQ(eps[1].length, 100);
  EXPECT_EQ(eps[1].task, "raise the cup");
  EXPECT_EQ(eps[1].global_from, 150);
  EXPECT_EQ((*ds)->id().size(), 16u);
  // The same data elsewhere has the same id.
  fs::create_directories(tmp_.path() / "copy");
  fs::copy(root_, tmp_.path() / "copy" / "corpus", fs::copy_options::recursive);
  auto again = Dataset::Open((tmp_.path() / "copy" / "corpus").string());
  ASSERT_TRUE(again.ok());
  EXPECT_EQ((*again)->id(), (*ds)->id());
  EXPECT_FALSE((*(*ds)->Metadata(0)).has_value());
}

TEST_F(EgoVerseTest, ReadsPosesWithTheMissingSentinelAsNaN) {
  auto ds = Dataset::Open(root_);
  ASSERT_TRUE(ds.ok());
  auto f = (*ds)->ReadFrames(0);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->frames, 150);
  ASSERT_EQ(f->state.size(), 150u * 21);
  ASSERT_EQ(f->timestamp.size(), 150u);
  EXPECT_DOUBLE_EQ(f->timestamp[30], 1.0);
  EpisodeSpec a = EpisodeA();
  for (int64_t i : {0, 25, 49, 75, 120, 149}) {
    for (int k = 0; k < 7; ++k) {
      EXPECT_DOUBLE_EQ(f->State(i, 7 + k), a.right[i][k]) << "right, frame " << i << " value " << k;
      EXPECT_DOUBLE_EQ(f->State(i, 14 + k), a.head[i][k]) << "head, frame " << i;
    }
  }
  EXPECT_DOUBLE_EQ(f->State(0, 0), 0.3);
  EXPECT_DOUBLE_EQ(f->State(9, 1), 0.2);
  for (int64_t i = 10; i < 15; ++i) {
    for (int k = 0; k < 7; ++k) EXPECT_TRUE(std::isnan(f->State(i, k))) << "sentinel frame " << i << " value " << k;
  }
  EXPECT_DOUBLE_EQ(f->State(15, 2), 0.9);
  auto b = (*ds)->ReadFrames(1);
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  EXPECT_EQ(b->frames, 100);
  EXPECT_DOUBLE_EQ(b->State(99, 2), 1.2);
  for (int64_t i = 0; i < 100; ++i) EXPECT_TRUE(std::isnan(b->State(i, 7)));  // right hand never tracked
  EXPECT_EQ((*ds)->ReadFrames(2).status().code(), StatusCode::kNotFound);
}

TEST_F(EgoVerseTest, DecodesOneJpegPerFrameAndHidesThePadding) {
  auto ds = Dataset::Open(root_);
  ASSERT_TRUE(ds.ok());
  auto src = (*ds)->Video(0, "images.front_1");
  ASSERT_TRUE(src.ok()) << src.status().ToString();
  EXPECT_EQ(src->frames, 150);
  EXPECT_DOUBLE_EQ(src->fps, 30);
  EXPECT_TRUE(src->path.empty());
  ASSERT_TRUE(src->decode);
  for (int64_t i : {0, 1, 77, 149}) {
    auto img = src->decode(i);
    ASSERT_TRUE(img.ok()) << img.status().ToString();
    EXPECT_EQ(img->width, 32);
    EXPECT_EQ(img->height, 24);
    const uint8_t* p = img->pixel(16, 12);
    EXPECT_NEAR(p[0], FrameRed(i), 3) << "frame " << i;
    EXPECT_NEAR(p[1], 128, 3);
  }
  EXPECT_EQ(src->decode(150).status().code(), StatusCode::kInvalidArgument);  // padding frames are not frames
  EXPECT_EQ(src->decode(-1).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*ds)->Video(0, "images.left_wrist").status().code(), StatusCode::kNotFound);
  EXPECT_EQ((*ds)->Video(0, "left.obs_ee_pose").status().code(), StatusCode::kNotFound);
}

TEST_F(EgoVerseTest, LabelsAreTheAnnotationSpansWithInclusiveEnds) {
  auto ds = Dataset::Open(root_);
  ASSERT_TRUE(ds.ok());
  auto l = (*ds)->Labels(0);
  ASSERT_TRUE(l.ok()) << l.status().ToString();
  ASSERT_EQ(l->size(), 3u);
  EXPECT_EQ((*l)[0].label, "reach for the towel");
  EXPECT_EQ((*l)[0].from, 0);
  EXPECT_EQ((*l)[0].to, 60);  // end_idx 59 inclusive
  EXPECT_EQ((*l)[1].from, 60);
  EXPECT_EQ((*l)[1].to, 100);
  EXPECT_EQ((*l)[2].label, "bring the towel back");
  EXPECT_EQ((*l)[2].to, 150);
  auto lb = (*ds)->Labels(1);
  ASSERT_TRUE(lb.ok());
  ASSERT_EQ(lb->size(), 1u);
  EXPECT_EQ((*lb)[0].to, 100);
}

TEST_F(EgoVerseTest, AnEmptyAnnotationsArrayHasNoSpans) {
  // "An empty annotations array (shape (0,)) is valid" (CONTRIBUTING_DATA.md §8.1); its chunk
  // shape may be 0 or 1 depending on how it was created.
  for (int64_t chunk : {0, 1}) {
    const std::string dir = Ep(kEpisodeB) + "/annotations";
    fs::remove_all(dir);
    WriteBytesFile(dir + "/zarr.json", ShardedArrayMeta({0}, {chunk}, "variable_length_bytes", "").dump());
    auto l = (*Dataset::Open(root_))->Labels(1);
    ASSERT_TRUE(l.ok()) << "chunk " << chunk << ": " << l.status().ToString();
    EXPECT_TRUE(l->empty());
  }
  fs::remove_all(Ep(kEpisodeB) + "/annotations");  // no array at all: no spans either
  auto none = (*Dataset::Open(root_))->Labels(1);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
  // The labels strategy then keeps the episode whole, labelled with its task.
  auto seg = RunDemian({"segment", "--strategy", "labels", "--json", "--episode", "1", root_});
  ASSERT_EQ(seg.exit_code, 0) << seg.err;
  json segs = json::parse(seg.out);
  ASSERT_EQ(segs.size(), 1u);
  EXPECT_EQ(segs[0]["to"], 100);
  EXPECT_EQ(segs[0]["label"], "raise the cup");
}

TEST_F(EgoVerseTest, OpensASingleEpisodeGroup) {
  auto ds = Dataset::Open(Ep(kEpisodeB));
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  ASSERT_EQ((*ds)->episodes().size(), 1u);
  EXPECT_EQ((*ds)->episodes()[0].length, 100);
  EXPECT_EQ((*ds)->info().total_frames, 100);
}

TEST_F(EgoVerseTest, TheHandsPresetMatchesHumanEmbodiments) {
  auto ds = Dataset::Open(root_);
  ASSERT_TRUE(ds.ok());
  auto e = ResolveEmbodiment((*ds)->info());
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_EQ(e->name, "egoverse_hands");
  ASSERT_EQ(e->hands.size(), 2u);
  EXPECT_EQ(e->hands[0].side, "left");
  EXPECT_EQ(e->hands[1].pos.indices, (std::vector<int>{7, 8, 9}));
  ASSERT_TRUE(e->head.has_value());
  EXPECT_EQ(e->head->quat.indices, (std::vector<int>{18, 19, 20, 17}));
  EXPECT_FALSE(e->gripper.has_value());
}

TEST(EgoVersePreset, HandsAndHeadKeysAreChecked) {
  TempDir tmp;
  auto load = [&](const std::string& body) {
    const std::string path = tmp.path().string() + "/p.json";
    WriteBytesFile(path, body);
    return LoadEmbodiment(path);
  };
  auto bad_side = load(R"({"name": "x", "hands": [{"side": "middle", "pos": {"indices": [0, 1, 2]}}]})");
  ASSERT_FALSE(bad_side.ok());
  EXPECT_NE(bad_side.status().message().find("key 'hands[0].side'"), std::string::npos) << bad_side.status().message();
  auto short_pos = load(R"({"name": "x", "hands": [{"side": "left", "pos": {"indices": [0, 1]}}]})");
  EXPECT_NE(short_pos.status().message().find("expected 3 indices"), std::string::npos) << short_pos.status().message();
  auto no_quat = load(R"({"name": "x", "head": {"pos": {"indices": [0, 1, 2]}}})");
  EXPECT_NE(no_quat.status().message().find("key 'head'"), std::string::npos) << no_quat.status().message();
  auto ok = load(R"({"name": "x", "hands": [{"side": "right", "pos": {"indices": [7, 8, 9]}}],
                     "head": {"pos": {"indices": [14, 15, 16]}, "quat": {"indices": [18, 19, 20, 17]}}})");
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_EQ(ok->hands[0].side, "right");
  Info info;
  info.state_dim = 10;  // the right hand (7-9) fits, the head (14-20) does not
  auto bound = ResolveEmbodiment(info, tmp.path().string() + "/p.json");
  ASSERT_FALSE(bound.ok());
  EXPECT_NE(bound.status().message().find("head pos index 14"), std::string::npos) << bound.status().message();
}

// --- malformed episodes ------------------------------------------------------------------------

TEST_F(EgoVerseTest, MissingHandArraysAreNamed) {
  fs::remove_all(Ep(kEpisodeB) + "/left.obs_ee_pose");
  fs::remove_all(Ep(kEpisodeB) + "/right.obs_ee_pose");
  auto ds = Dataset::Open(root_);
  ASSERT_TRUE(ds.ok());
  auto f = (*ds)->ReadFrames(1);
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kNotFound);
  EXPECT_NE(f.status().message().find(kEpisodeB), std::string::npos) << f.status().message();
  EXPECT_NE(f.status().message().find("left.obs_ee_pose"), std::string::npos);
  // One hand alone is enough (human_right_arm episodes have only one).
  WriteEpisode(root_, EpisodeB());
  fs::remove_all(Ep(kEpisodeB) + "/right.obs_ee_pose");
  EXPECT_TRUE((*Dataset::Open(root_))->ReadFrames(1).ok());
}

TEST_F(EgoVerseTest, MissingImageArray) {
  fs::remove_all(Ep(kEpisodeB) + "/images.front_1");
  auto ds = Dataset::Open(root_);
  ASSERT_TRUE(ds.ok());
  auto v = (*ds)->Video(1, "images.front_1");
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().code(), StatusCode::kNotFound);
  EXPECT_NE(v.status().message().find(Ep(kEpisodeB) + "/images.front_1"), std::string::npos) << v.status().message();
}

TEST_F(EgoVerseTest, WrongPoseShape) {
  // (T, 6) instead of (T, 7).
  std::vector<double> v(200 * 6, 0.5);
  WriteNumericArray(Ep(kEpisodeA) + "/right.obs_ee_pose", {200, 6}, 100, v);
  auto f = (*Dataset::Open(root_))->ReadFrames(0);
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(f.status().message().find("right.obs_ee_pose"), std::string::npos) << f.status().message();
  EXPECT_NE(f.status().message().find("[200,6]"), std::string::npos) << f.status().message();
}

TEST_F(EgoVerseTest, WrongChunkShape) {
  // The metadata's inner chunk shape does not divide the shard: refused when the array opens.
  const std::string meta_path = Ep(kEpisodeA) + "/right.obs_ee_pose/zarr.json";
  json meta = json::parse(ReadBytesFile(meta_path));
  meta["codecs"][0]["configuration"]["chunk_shape"] = {100, 6};
  WriteBytesFile(meta_path, meta.dump());
  auto f = (*Dataset::Open(root_))->ReadFrames(0);
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(f.status().message().find(meta_path), std::string::npos) << f.status().message();
  EXPECT_NE(f.status().message().find("not a multiple of the inner chunk shape"), std::string::npos) << f.status().message();

  // Chunks written as (100, 6) under metadata that says (100, 7): the decoded size is wrong.
  std::vector<double> v(200 * 6, 0.5);
  WriteNumericArray(Ep(kEpisodeA) + "/left.obs_ee_pose", {200, 6}, 100, v);
  json good = json::parse(ReadBytesFile(Ep(kEpisodeA) + "/obs_head_pose/zarr.json"));
  WriteBytesFile(Ep(kEpisodeA) + "/left.obs_ee_pose/zarr.json", good.dump());
  WriteEpisode(root_, EpisodeA());  // restore the right hand
  WriteNumericArray(Ep(kEpisodeA) + "/left.obs_ee_pose", {200, 6}, 100, v);
  WriteBytesFile(Ep(kEpisodeA) + "/left.obs_ee_pose/zarr.json", good.dump());
  auto g = (*Dataset::Open(root_))->ReadFrames(0);
  ASSERT_FALSE(g.ok());
  EXPECT_EQ(g.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(g.status().message().find("decodes to 4800 bytes"), std::string::npos) << g.status().message();
  EXPECT_NE(g.status().message().find("left.obs_ee_pose"), std::string::npos) << g.status().message();
}

TEST_F(EgoVerseTest, ShortArray) {
  // An array with fewer rows than total_frames.
  WritePose(Ep(kEpisodeA) + "/left.obs_ee_pose", EpisodeA().left, 100);
  auto f = (*Dataset::Open(root_))->ReadFrames(0);
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.status().message().find("has 100 rows, fewer than the episode's total_frames 150"), std::string::npos)
      << f.status().message();
}

// Like the authors' loader, a camera is any array whose `features` entry says dtype "jpeg",
// whatever its name; an undeclared array that is not images.* is not a camera.
TEST_F(EgoVerseTest, CamerasAreTheJpegFeaturesWhateverTheirName) {
  std::vector<std::string> jpegs;
  for (int i = 0; i < 200; ++i) jpegs.push_back(SolidJpeg(32, 24, 200, 10, FrameRed(i)));
  WriteBytesArray(Ep(kEpisodeA) + "/observations.images.left", jpegs, 1);
  WriteBytesArray(Ep(kEpisodeA) + "/observations.images.undeclared", jpegs, 1);
  const std::string group = Ep(kEpisodeA) + "/zarr.json";
  auto meta = nlohmann::json::parse(testing::ReadFile(group));
  meta["attributes"]["features"]["observations.images.left"] = {{"dtype", "jpeg"}, {"shape", {24, 32, 3}}};
  testing::WriteFile(group, meta.dump());
  auto ds = Dataset::Open(root_);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  std::vector<std::string> keys;
  for (const auto& c : (*ds)->info().cameras) keys.push_back(c.key);
  EXPECT_EQ(keys, (std::vector<std::string>{"images.front_1", "observations.images.left"}));
  auto src = (*ds)->Video(0, "observations.images.left");
  ASSERT_TRUE(src.ok()) << src.status().ToString();
  auto img = src->decode(3);
  ASSERT_TRUE(img.ok()) << img.status().ToString();
  EXPECT_EQ(img->width, 32);
  EXPECT_GT(img->pixel(5, 5)[0], 150);  // the red of this array, not front_1's
  EXPECT_EQ((*ds)->Video(0, "observations.images.undeclared").status().code(), StatusCode::kNotFound);
  EXPECT_EQ((*ds)->Video(0, "../x").status().code(), StatusCode::kNotFound);
}

TEST_F(EgoVerseTest, TruncatedJpeg) {
  EpisodeSpec b = EpisodeB();
  b.write_images = false;
  WriteEpisode(root_, b);
  std::vector<std::string> jpegs;
  for (int i = 0; i < 100; ++i) jpegs.push_back(SolidJpeg(32, 24, FrameRed(i), 128, 40));
  jpegs[7] = jpegs[7].substr(0, jpegs[7].size() / 2);
  WriteBytesArray(Ep(kEpisodeB) + "/images.front_1", jpegs, 1);
  auto src = (*Dataset::Open(root_))->Video(1, "images.front_1");
  ASSERT_TRUE(src.ok()) << src.status().ToString();
  EXPECT_TRUE(src->decode(6).ok());
  auto img = src->decode(7);
  ASSERT_FALSE(img.ok());
  EXPECT_EQ(img.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(img.status().message().find("images.front_1 frame 7"), std::string::npos) << img.status().message();
}

TEST_F(EgoVerseTest, CorruptShardIndex) {
  const std::string shard = Ep(kEpisodeA) + "/images.front_1/c/0";
  std::string bytes = ReadBytesFile(shard);
  bytes[bytes.size() - 20] ^= 0x40;  // an index entry: the checksum no longer matches
  WriteBytesFile(shard, bytes);
  auto src = (*Dataset::Open(root_))->Video(0, "images.front_1");
  ASSERT_TRUE(src.ok());
  auto img = src->decode(3);
  ASSERT_FALSE(img.ok());
  EXPECT_EQ(img.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(img.status().message().find(shard), std::string::npos) << img.status().message();
  EXPECT_NE(img.status().message().find("crc32c mismatch"), std::string::npos) << img.status().message();
}

TEST_F(EgoVerseTest, SpanOutsideTheEpisode) {
  EpisodeSpec a = EpisodeA();
  a.annotations = {Span("reach", 0, 59), Span("too far", 100, 151)};
  WriteEpisode(root_, a);
  auto l = (*Dataset::Open(root_))->Labels(0);
  ASSERT_FALSE(l.ok());
  EXPECT_EQ(l.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(l.status().message().find("annotation 1"), std::string::npos) << l.status().message();
  EXPECT_NE(l.status().message().find("'too far'"), std::string::npos) << l.status().message();
  EXPECT_NE(l.status().message().find("[0, 149]"), std::string::npos) << l.status().message();

  // An exclusive end at the episode's end (the contribution guide's convention) is the last frame.
  a.annotations = {Span("whole", 0, 150)};
  WriteEpisode(root_, a);
  auto whole = (*Dataset::Open(root_))->Labels(0);
  ASSERT_TRUE(whole.ok()) << whole.status().ToString();
  EXPECT_EQ((*whole)[0].to, 150);

  a.annotations = {Span("backwards", 50, 40)};
  WriteEpisode(root_, a);
  EXPECT_EQ((*Dataset::Open(root_))->Labels(0).status().code(), StatusCode::kCorrupt);
  a.annotations = {R"({"text": "no end", "start_idx": 3})"};
  WriteEpisode(root_, a);
  auto noend = (*Dataset::Open(root_))->Labels(0);
  EXPECT_NE(noend.status().message().find("no integer 'end_idx'"), std::string::npos) << noend.status().message();
  a.annotations = {"not json"};
  WriteEpisode(root_, a);
  EXPECT_EQ((*Dataset::Open(root_))->Labels(0).status().code(), StatusCode::kCorrupt);
}

TEST_F(EgoVerseTest, BadRootAttributes) {
  const std::string path = Ep(kEpisodeA) + "/zarr.json";
  json g = json::parse(ReadBytesFile(path));
  g["attributes"]["total_frames"] = "150";
  WriteBytesFile(path, g.dump());
  auto ds = Dataset::Open(root_);
  ASSERT_FALSE(ds.ok());
  EXPECT_EQ(ds.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(ds.status().message().find(path), std::string::npos) << ds.status().message();
  EXPECT_NE(ds.status().message().find("total_frames"), std::string::npos);
  g["attributes"]["total_frames"] = 150;
  g["attributes"].erase("fps");
  WriteBytesFile(path, g.dump());
  auto nofps = Dataset::Open(root_);
  ASSERT_FALSE(nofps.ok());
  EXPECT_NE(nofps.status().message().find("no attribute fps"), std::string::npos) << nofps.status().message();
  WriteBytesFile(path, "{\"zarr_format\": 3, \"node_type\": ");
  EXPECT_EQ(Dataset::Open(root_).status().code(), StatusCode::kCorrupt);
}

TEST(EgoVerseOpen, EmptyDirectoryIsNotEgoVerse) {
  TempDir tmp;
  fs::create_directories(tmp.path() / "a");
  auto ds = Dataset::Open(tmp.path().string());
  EXPECT_EQ(ds.status().code(), StatusCode::kInvalidArgument);
  // A directory with Zarr nodes but no episode group.
  WriteBytesFile((tmp.path() / "a" / "zarr.json").string(), R"({"zarr_format":3,"node_type":"group","attributes":{}})");
  auto none = Dataset::Open(tmp.path().string());
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.status().code(), StatusCode::kNotFound);
  EXPECT_NE(none.status().message().find("no EgoVerse episode group"), std::string::npos) << none.status().message();
}

// --- the CLI on the test episodes ----------------------------------------------------------------

TEST_F(EgoVerseTest, CliInspectSegmentAnnotateExport) {
  auto inspect = RunDemian({"inspect", "--json", root_});
  ASSERT_EQ(inspect.exit_code, 0) << inspect.err;
  json info = json::parse(inspect.out);
  EXPECT_EQ(info["format"], "egoverse");
  EXPECT_EQ(info["episodes"], 2);
  EXPECT_EQ(info["frames"], 250);  // total_frames summed, not the padded array lengths
  EXPECT_EQ(info["cameras"][0]["key"], "images.front_1");
  EXPECT_FALSE(info.contains("info_total_frames")) << inspect.out;

  auto seg = RunDemian({"segment", "--strategy", "labels", "--json", root_});
  ASSERT_EQ(seg.exit_code, 0) << seg.err;
  json segs = json::parse(seg.out);
  ASSERT_EQ(segs.size(), 4u) << seg.out;
  EXPECT_EQ(segs[0]["label"], "reach for the towel");
  EXPECT_EQ(segs[0]["from"], 0);
  EXPECT_EQ(segs[0]["to"], 60);
  EXPECT_EQ(segs[1]["from"], 60);
  EXPECT_EQ(segs[2]["to"], 150);
  EXPECT_EQ(segs[3]["episode"], 1);
  EXPECT_EQ(segs[3]["label"], "raise the cup");

  const std::string frames_dir = tmp_.path().string() + "/frames";
  auto frames = RunDemian({"frames", root_, "--episode", "0", "--count", "3", "--out", frames_dir});
  ASSERT_EQ(frames.exit_code, 0) << frames.err;
  EXPECT_TRUE(fs::exists(frames_dir + "/frame_25.png")) << frames.out;  // bin centres of [0, 150)
  EXPECT_TRUE(fs::exists(frames_dir + "/frame_125.png")) << frames.out;

  const std::string store = tmp_.path().string() + "/ann.duckdb";
  auto ann = RunDemian({"annotate", root_, "--store", store, "--backend", "kinematic", "--strategy", "labels", "-q"});
  ASSERT_EQ(ann.exit_code, 0) << ann.err << ann.out;
  json summary = json::parse(ann.out);
  EXPECT_EQ(summary["prompts"], "egocentric") << ann.out;  // the default for this format

  const std::string out = tmp_.path().string() + "/ann.jsonl";
  auto exp = RunDemian({"export", store, "--format", "jsonl", "--out", out});
  ASSERT_EQ(exp.exit_code, 0) << exp.err;
  std::string text = ReadBytesFile(out);
  ASSERT_FALSE(text.empty());
  std::string all;
  int rows = 0;
  for (size_t at = 0; at < text.size();) {
    size_t nl = text.find('\n', at);
    std::string line = text.substr(at, nl == std::string::npos ? std::string::npos : nl - at);
    at = nl == std::string::npos ? text.size() : nl + 1;
    if (line.empty()) continue;
    json row = json::parse(line);
    ++rows;
    all += row.dump() + "\n";
  }
  for (char& c : all) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  EXPECT_GT(rows, 0);
  EXPECT_EQ(all.find("gripper"), std::string::npos) << all;
  EXPECT_NE(all.find("the right hand reaches forward"), std::string::npos) << all;
  EXPECT_NE(all.find("lifts"), std::string::npos) << all;
  EXPECT_NE(all.find("moves back toward the body"), std::string::npos) << all;
  EXPECT_NE(all.find("the left hand"), std::string::npos) << all;
  EXPECT_NE(all.find("the right hand is not tracked"), std::string::npos) << all;
}

}  // namespace egoverse_test
}  // namespace
}  // namespace demian::dataset
