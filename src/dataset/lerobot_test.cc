// Tests of the LeRobot reader through the Dataset API: the two real fixtures, a synthetic v3.0
// dataset with cameras (many episodes per file), path templates and broken inputs.
#include "dataset/lerobot.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>

#include <nlohmann/json.hpp>

#include "dataset/dataset.h"
#include "testing/lerobot_test_dataset.h"
#include "testing/testing.h"

namespace demian::dataset {
namespace {
namespace lerobot_test {

namespace fs = std::filesystem;
using ::demian::testing::TempDir;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

std::unique_ptr<Dataset> MustOpen(const std::string& path) {
  auto ds = Dataset::Open(path);
  EXPECT_TRUE(ds.ok()) << ds.status().ToString();
  if (!ds.ok()) return nullptr;
  return std::move(*ds);
}

const Camera* FindCamera(const Info& info, const std::string& key) {
  for (const auto& c : info.cameras)
    if (c.key == key) return &c;
  return nullptr;
}

// --- path templates -------------------------------------------------------------------------

TEST(PathTemplate, FormatsPythonStyleFields) {
  TemplateVars vars{{"episode_index", int64_t{7}}, {"episode_chunk", int64_t{0}}, {"video_key", std::string("cam.a")}};
  auto r = FormatPathTemplate("videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4", vars);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(*r, "videos/chunk-000/cam.a/episode_000007.mp4");
  EXPECT_EQ(*FormatPathTemplate("{episode_index}-{episode_index:d}-{{x}}", vars), "7-7-{x}");
  EXPECT_EQ(*FormatPathTemplate("{episode_index:3d}", vars), "  7");
  EXPECT_EQ(*FormatPathTemplate("{episode_index:02d}", TemplateVars{{"episode_index", int64_t{1234}}}), "1234");
}

TEST(PathTemplate, RejectsUnknownFieldsAndBadSpecs) {
  TemplateVars vars{{"episode_index", int64_t{1}}};
  for (const char* bad : {"{chunk_index:03d}", "{episode_index:03x}", "{episode_index", "x}", "{episode_index:0a3d}"}) {
    auto r = FormatPathTemplate(bad, vars);
    EXPECT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << bad;
  }
}

TEST(PathTemplate, StandardChunkReplacesAnyChunkField) {
  EXPECT_EQ(StandardChunkTemplate("data/chunk-{episode_index:03d}/episode_{episode_index:06d}.parquet"),
            "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet");
  EXPECT_EQ(StandardChunkTemplate("data/file.parquet"), "data/file.parquet");
}

TEST(DatasetId, IsFnv1aOfIdentityFields) {
  // FNV-1a 64 reference values.
  EXPECT_EQ(Fnv1aHex(""), "cbf29ce484222325");
  EXPECT_EQ(Fnv1aHex("a"), "af63dc4c8601ec8c");
}

// --- the real fixtures ------------------------------------------------------------------------

TEST(LeRobotV20, Gr00tFixtureMetadata) {
  DEMIAN_FIXTURE_OR_SKIP(root, "lerobot/gr00t_pick_v20");
  auto ds = MustOpen(root);
  ASSERT_TRUE(ds);
  const Info& info = ds->info();
  EXPECT_EQ(info.format, Format::kLeRobot);
  EXPECT_EQ(info.codebase_version, "v2.0");
  EXPECT_EQ(info.robot_type, "GR1ArmsOnly");
  EXPECT_EQ(info.fps, 20.0);
  EXPECT_EQ(info.total_episodes, 5);
  EXPECT_EQ(info.total_frames, 2096);
  EXPECT_EQ(info.total_tasks, 6);
  EXPECT_EQ(info.state_dim, 44);
  EXPECT_EQ(info.action_dim, 44);
  ASSERT_EQ(info.state_names.size(), 44u);
  EXPECT_EQ(info.state_names[43], "motor_43");

  const Camera* ego = FindCamera(info, "observation.images.ego_view");
  ASSERT_NE(ego, nullptr);
  EXPECT_EQ(ego->codec, "h264");
  EXPECT_EQ(ego->width, 256);
  EXPECT_EQ(ego->height, 256);
  EXPECT_TRUE(ego->present);
  const Camera* declared = FindCamera(info, "observation.images.egoview");
  ASSERT_NE(declared, nullptr);
  EXPECT_FALSE(declared->present);
  EXPECT_EQ(declared->width, 1280);
  EXPECT_EQ(declared->height, 800);

  const auto& eps = ds->episodes();
  ASSERT_EQ(eps.size(), 5u);
  // The real task comes first; the pseudo-task "valid" is kept in `tasks`.
  EXPECT_EQ(eps[1].task, "pick the sweet potato from the counter and place it in the plate");
  EXPECT_THAT(eps[1].tasks, ElementsAre(eps[1].task, "valid"));
  EXPECT_EQ(eps[0].global_from, 0);
  EXPECT_EQ(eps[1].global_from, 416);
  EXPECT_EQ(eps[4].global_from, 1768);
  EXPECT_EQ(ds->Find(3), 3);
  EXPECT_EQ(ds->Find(9), -1);
}

TEST(LeRobotV20, Gr00tFramesResolveTheStandardChunk) {
  DEMIAN_FIXTURE_OR_SKIP(root, "lerobot/gr00t_pick_v20");
  auto ds = MustOpen(root);
  ASSERT_TRUE(ds);
  // Episode 1's template path is chunk-001 (episode_index:03d); the file sits in chunk-000.
  auto f = ds->ReadFrames(1);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->frames, 470);
  EXPECT_EQ(f->state_dim, 44);
  EXPECT_EQ(f->action_dim, 44);
  EXPECT_EQ(f->state.size(), 470u * 44u);
  EXPECT_EQ(f->action.size(), 470u * 44u);
  ASSERT_EQ(f->task_index.size(), 470u);
  EXPECT_EQ(f->task_index[0], 2);
  // The data's timestamps start at 0.05 s and step by 1/20 s.
  EXPECT_NEAR(f->timestamp[0], 0.05, 1e-6);
  EXPECT_NEAR(f->timestamp[469] - f->timestamp[0], 469 / 20.0, 1e-3);

  auto v = ds->Video(1, "observation.images.ego_view");
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(v->path, root + "/videos/chunk-000/observation.images.ego_view/episode_000001.mp4");
  EXPECT_EQ(v->from_timestamp, 0.0);
  EXPECT_EQ(v->frames, 470);
  EXPECT_EQ(v->fps, 20.0);

  auto missing = ds->Video(1, "observation.images.egoview");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("episode_000001.mp4"));
  EXPECT_EQ(ds->Video(1, "nope").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(ds->ReadFrames(99).status().code(), StatusCode::kNotFound);

  auto labels = ds->Labels(1);
  ASSERT_TRUE(labels.ok());
  EXPECT_TRUE(labels->empty());
  auto meta = ds->Metadata(1);
  ASSERT_TRUE(meta.ok());
  EXPECT_FALSE(meta->has_value());
}

// v2.0 episode files are read under the first file's schema, and without an ORDER BY when
// the rows are stored in order: a file stored backwards, and lacking a column the first file
// has, still reads as the original did (the reader sorts it and describes it on its own).
TEST(LeRobotV20, AFileOutOfOrderAndWithOtherColumnsReadsLikeTheOriginal) {
  DEMIAN_FIXTURE_OR_SKIP(fixture, "lerobot/gr00t_pick_v20");
  auto original = MustOpen(fixture);
  ASSERT_TRUE(original);
  auto want = original->ReadFrames(1);
  ASSERT_TRUE(want.ok()) << want.status().ToString();

  TempDir tmp("lerobot-v20-order");
  fs::path root = tmp.path() / "gr00t";
  testdata::CopyWritable(fixture, root);
  auto con = sql::Connection::Open("");
  ASSERT_TRUE(con.ok());
  std::string f = (root / "data/chunk-000/episode_000001.parquet").string();
  ASSERT_TRUE(con->Execute("COPY (SELECT * EXCLUDE (task_index) FROM read_parquet(" + sql::Quote(f) +
                           ") ORDER BY \"index\" DESC) TO " + sql::Quote(f + ".tmp") + " (FORMAT parquet)")
                  .ok());
  fs::rename(f + ".tmp", f);
  auto ds = MustOpen(root.string());
  ASSERT_TRUE(ds);
  ASSERT_TRUE(ds->ReadFrames(0).ok());  // the first file: its schema is the dataset's
  auto got = ds->ReadFrames(1);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->frames, want->frames);
  EXPECT_EQ(got->state, want->state);
  EXPECT_EQ(got->action, want->action);
  EXPECT_EQ(got->timestamp, want->timestamp);
  EXPECT_TRUE(got->task_index.empty());  // the column this file lacks
}

TEST(LeRobotV30, RebotFixture) {
  DEMIAN_FIXTURE_OR_SKIP(root, "lerobot/rebot_devarm_v30");
  auto ds = MustOpen(root);
  ASSERT_TRUE(ds);
  const Info& info = ds->info();
  EXPECT_EQ(info.codebase_version, "v3.0");
  EXPECT_EQ(info.fps, 30.0);
  EXPECT_EQ(info.total_episodes, 1);
  EXPECT_EQ(info.total_frames, 871);
  EXPECT_EQ(info.total_tasks, 1);
  EXPECT_TRUE(info.cameras.empty());
  EXPECT_EQ(info.state_dim, 7);
  ASSERT_EQ(info.state_names.size(), 7u);
  EXPECT_EQ(info.state_names[6], "gripper.pos");
  ASSERT_EQ(ds->episodes().size(), 1u);
  // `tasks` is NULL in the episode row; the text comes via task_index and __index_level_0__.
  EXPECT_EQ(ds->episodes()[0].task, "pick and place");
  EXPECT_EQ(ds->id().size(), 16u);

  auto f = ds->ReadFrames(0);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->frames, 871);
  EXPECT_EQ(f->state_dim, 7);
  EXPECT_EQ(f->action_dim, 7);
  EXPECT_NEAR(f->timestamp[30], 1.0, 1e-4);
  EXPECT_EQ(ds->Video(0, "observation.images.front").status().code(), StatusCode::kNotFound);
}

TEST(LeRobot, IdDoesNotDependOnTheMountPoint) {
  DEMIAN_FIXTURE_OR_SKIP(root, "lerobot/rebot_devarm_v30");
  TempDir tmp("lerobot-id");
  fs::path copy = tmp.path() / "mnt" / "rebot_devarm_v30";
  testdata::CopyWritable(root, copy);
  auto a = MustOpen(root), b = MustOpen(copy.string());
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->id(), b->id());
  DEMIAN_FIXTURE_OR_SKIP(other, "lerobot/gr00t_pick_v20");
  auto c = MustOpen(other);
  ASSERT_TRUE(c);
  EXPECT_NE(a->id(), c->id());
}

// --- synthetic v3.0 with cameras ---------------------------------------------------------------

class SyntheticV30 : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("lerobot-v30");
    root_ = (dir_->path() / "toy_v30").string();
    ok_ = testdata::WriteSyntheticV30(root_);
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override { ASSERT_TRUE(ok_) << ok_.message(); }

  static TempDir* dir_;
  static std::string root_;
  static ::testing::AssertionResult ok_;
};
TempDir* SyntheticV30::dir_ = nullptr;
std::string SyntheticV30::root_;
::testing::AssertionResult SyntheticV30::ok_ = ::testing::AssertionFailure();

TEST_F(SyntheticV30, Metadata) {
  auto ds = MustOpen(root_);
  ASSERT_TRUE(ds);
  const Info& info = ds->info();
  EXPECT_EQ(info.codebase_version, "v3.0");
  EXPECT_EQ(info.total_episodes, 3);
  EXPECT_EQ(info.total_frames, 45);
  EXPECT_EQ(info.total_tasks, 4);
  EXPECT_EQ(info.state_dim, 3);
  EXPECT_THAT(info.state_names, ElementsAre("x", "y", "gripper"));  // names as {"motors": [...]}
  EXPECT_EQ(info.action_dim, 2);
  EXPECT_TRUE(info.action_names.empty());  // names: null
  ASSERT_EQ(info.cameras.size(), 1u);
  EXPECT_EQ(info.cameras[0].key, "observation.images.front");
  EXPECT_EQ(info.cameras[0].codec, "h264");
  EXPECT_EQ(info.cameras[0].width, 64);
  EXPECT_TRUE(info.cameras[0].present);

  const auto& eps = ds->episodes();
  ASSERT_EQ(eps.size(), 3u);
  EXPECT_EQ(eps[0].task, "pick the cube");
  EXPECT_EQ(eps[1].task, "push the button");  // NULL tasks: from the frames' task_index
  EXPECT_EQ(eps[2].task, "open the drawer");
  EXPECT_THAT(eps[2].tasks, ElementsAre("open the drawer", "valid"));
  EXPECT_EQ(eps[1].global_from, 20);
  EXPECT_EQ(eps[2].length, 10);
}

TEST_F(SyntheticV30, ReadFramesFiltersTheSharedFile) {
  auto ds = MustOpen(root_);
  ASSERT_TRUE(ds);
  auto f = ds->ReadFrames(1);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  ASSERT_EQ(f->frames, 15);
  for (int64_t i = 0; i < f->frames; ++i) {
    EXPECT_EQ(f->State(i, 0), 1.0);
    EXPECT_EQ(f->State(i, 1), static_cast<double>(i));
    EXPECT_NEAR(f->Action(i, 0), i * 0.1, 1e-6);
    EXPECT_NEAR(f->timestamp[static_cast<size_t>(i)], i / 10.0, 1e-6);
    EXPECT_EQ(f->task_index[static_cast<size_t>(i)], 1);
  }
  auto g = ds->ReadFrames(2);
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  EXPECT_EQ(g->frames, 10);
  EXPECT_EQ(g->State(9, 0), 2.0);
}

// The episode metadata is read in the files' order and sorted by index afterwards: files that
// list their episodes out of order (here episode 2 in file-000, then 1 and 0 in file-001) give
// the same episodes, ranges, video offsets and frames as the ordered original.
TEST_F(SyntheticV30, EpisodeRowsOutOfOrderAcrossFilesAreSorted) {
  TempDir tmp("lerobot-v30-unordered");
  const fs::path root = tmp.path() / "toy";
  testdata::CopyWritable(root_, root);
  const std::string meta = (root / "meta/episodes/chunk-000").string();
  auto con = sql::Connection::Open("");
  ASSERT_TRUE(con.ok());
  const std::string original = sql::Quote(meta + "/file-000.parquet");
  ASSERT_TRUE(con->Execute("CREATE TABLE e AS SELECT * FROM read_parquet(" + original + ")").ok());
  ASSERT_TRUE(con->Execute("COPY (SELECT * FROM e WHERE episode_index = 2) TO " + original + " (FORMAT parquet)").ok());
  ASSERT_TRUE(con->Execute("COPY (SELECT * FROM e WHERE episode_index < 2 ORDER BY episode_index DESC) TO " +
                           sql::Quote(meta + "/file-001.parquet") + " (FORMAT parquet)")
                  .ok());
  auto ds = MustOpen(root.string());
  ASSERT_TRUE(ds);
  const auto& eps = ds->episodes();
  ASSERT_EQ(eps.size(), 3u);
  for (int e = 0; e < 3; ++e) EXPECT_EQ(eps[e].index, e);
  EXPECT_EQ(eps[0].length, 20);
  EXPECT_EQ(eps[1].global_from, 20);
  EXPECT_EQ(eps[2].global_from, 35);
  EXPECT_EQ(eps[2].task, "open the drawer");
  auto v1 = ds->Video(1, "observation.images.front");
  ASSERT_TRUE(v1.ok()) << v1.status().ToString();
  EXPECT_EQ(v1->from_timestamp, 2.0);
  auto f = ds->ReadFrames(1);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->frames, 15);
  EXPECT_EQ(f->State(14, 0), 1.0);

  // An episode listed in two files is refused, wherever the second row comes.
  ASSERT_TRUE(con->Execute("COPY (SELECT * FROM e WHERE episode_index <= 2 ORDER BY episode_index DESC) TO " +
                           original + " (FORMAT parquet)")
                  .ok());
  auto twice = Dataset::Open(root.string());
  ASSERT_FALSE(twice.ok());
  EXPECT_EQ(twice.status().code(), StatusCode::kCorrupt);
  EXPECT_THAT(twice.status().message(), HasSubstr("is listed twice"));
}

TEST_F(SyntheticV30, VideoOffsetsOfEpisodesSharingAFile) {
  auto ds = MustOpen(root_);
  ASSERT_TRUE(ds);
  const std::string cam = "observation.images.front";
  auto v0 = ds->Video(0, cam), v1 = ds->Video(1, cam), v2 = ds->Video(2, cam);
  ASSERT_TRUE(v0.ok() && v1.ok() && v2.ok()) << v1.status().ToString();
  EXPECT_EQ(v0->path, root_ + "/videos/observation.images.front/chunk-000/file-000.mp4");
  EXPECT_EQ(v1->path, v0->path);
  EXPECT_EQ(v0->from_timestamp, 0.0);
  EXPECT_EQ(v1->from_timestamp, 2.0);
  EXPECT_EQ(v1->frames, 15);
  EXPECT_EQ(v1->fps, 10.0);
  EXPECT_EQ(v2->path, root_ + "/videos/observation.images.front/chunk-000/file-001.mp4");
  EXPECT_EQ(v2->from_timestamp, 0.0);
}

TEST_F(SyntheticV30, LabelsFromLanguagePersistentSubtasks) {
  auto ds = MustOpen(root_);
  ASSERT_TRUE(ds);
  auto l = ds->Labels(0);
  ASSERT_TRUE(l.ok()) << l.status().ToString();
  ASSERT_EQ(l->size(), 3u);  // the "plan" atom is not a subtask
  EXPECT_EQ((*l)[0].label, "reach");
  EXPECT_EQ((*l)[0].from, 0);
  EXPECT_EQ((*l)[0].to, 8);
  EXPECT_EQ((*l)[1].label, "grasp");
  EXPECT_EQ((*l)[1].to, 15);
  EXPECT_EQ((*l)[2].label, "lift");
  EXPECT_EQ((*l)[2].to, 20);
  auto none = ds->Labels(1);  // empty list in a file that has the column
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
  auto absent = ds->Labels(2);  // file without the column
  ASSERT_TRUE(absent.ok());
  EXPECT_TRUE(absent->empty());
}

TEST_F(SyntheticV30, RoboCasaEpisodeMeta) {
  auto ds = MustOpen(root_);
  ASSERT_TRUE(ds);
  auto m = ds->Metadata(0);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  ASSERT_TRUE(m->has_value());
  EXPECT_THAT((*m)->objects, ElementsAre("apple", "plate", "distr_counter"));
  EXPECT_THAT((*m)->fixtures, ElementsAre("counter_main_group", "sink_main"));
  EXPECT_EQ((*m)->scene, "layout 3, style 7");
  EXPECT_EQ((*m)->raw["lang"], "pick the cube");
  auto none = ds->Metadata(1);
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());
}

// --- broken inputs, through the API ----------------------------------------------------------

class BrokenSynthetic : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!SyntheticV30Source().empty()) return;
    GTEST_SKIP() << "synthetic dataset not built";
  }
  static std::string SyntheticV30Source() { return source_; }
  static void SetUpTestSuite() {
    dir_ = new TempDir("lerobot-broken-src");
    std::string root = (dir_->path() / "toy_v30").string();
    if (testdata::WriteSyntheticV30(root)) source_ = root;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  // A fresh writable copy of the synthetic dataset.
  fs::path Copy(TempDir& tmp) {
    fs::path p = tmp.path() / "toy_v30";
    testdata::CopyWritable(source_, p);
    return p;
  }
  static TempDir* dir_;
  static std::string source_;
};
TempDir* BrokenSynthetic::dir_ = nullptr;
std::string BrokenSynthetic::source_;

TEST_F(BrokenSynthetic, MissingVideoIsNotFoundNamingThePath) {
  TempDir tmp("lerobot-broken");
  fs::path root = Copy(tmp);
  fs::remove(root / "videos/observation.images.front/chunk-000/file-001.mp4");
  auto ds = MustOpen(root.string());
  ASSERT_TRUE(ds);
  EXPECT_TRUE(ds->info().cameras[0].present);  // episode 0's file is still there
  auto v = ds->Video(2, "observation.images.front");
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(v.status().message(), HasSubstr("chunk-000/file-001.mp4"));
}

TEST_F(BrokenSynthetic, WrongVectorLengthIsCorruptNamingTheFile) {
  TempDir tmp("lerobot-broken");
  fs::path root = Copy(tmp);
  std::string info = ::demian::testing::ReadFile((root / "meta/info.json").string());
  size_t at = info.find("\"shape\": [3]");
  ASSERT_NE(at, std::string::npos);
  info.replace(at, 12, "\"shape\": [4]");
  ::demian::testing::WriteFile((root / "meta/info.json").string(), info);
  auto ds = MustOpen(root.string());
  ASSERT_TRUE(ds);
  auto f = ds->ReadFrames(0);
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kCorrupt);
  EXPECT_THAT(f.status().message(), HasSubstr("file-000.parquet"));
  EXPECT_THAT(f.status().message(), HasSubstr("expected 4"));
}

TEST_F(BrokenSynthetic, LengthDisagreeingWithRowsIsCorrupt) {
  TempDir tmp("lerobot-broken");
  fs::path root = Copy(tmp);
  // Episode 2 keeps its metadata (10 frames) but its data file now has 5 rows.
  auto con = sql::Connection::Open("");
  ASSERT_TRUE(con.ok());
  std::string f = (root / "data/chunk-000/file-001.parquet").string();
  ASSERT_TRUE(con->Execute("COPY (SELECT * FROM read_parquet(" + sql::Quote(f) + ") WHERE frame_index < 5) TO " +
                           sql::Quote(f + ".tmp") + " (FORMAT parquet)").ok());
  fs::rename(f + ".tmp", f);
  auto ds = MustOpen(root.string());
  ASSERT_TRUE(ds);
  auto r = ds->ReadFrames(2);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kCorrupt);
  EXPECT_THAT(r.status().message(), HasSubstr("file-001.parquet"));
}

// A v3.0 file whose rows are not stored in (episode, index) order — here backwards, the two
// episodes interleaved by the reversal — reads in order: the reader checks the order of what it
// scanned and sorts only when it has to.
TEST_F(BrokenSynthetic, RowsStoredOutOfOrderReadInOrder) {
  TempDir tmp("lerobot-order");
  fs::path root = Copy(tmp);
  auto con = sql::Connection::Open("");
  ASSERT_TRUE(con.ok());
  std::string f = (root / "data/chunk-000/file-000.parquet").string();
  ASSERT_TRUE(con->Execute("COPY (SELECT * FROM read_parquet(" + sql::Quote(f) + ") ORDER BY frame_index DESC, "
                           "episode_index) TO " + sql::Quote(f + ".tmp") + " (FORMAT parquet)").ok());
  fs::rename(f + ".tmp", f);
  auto ds = MustOpen(root.string());
  ASSERT_TRUE(ds);
  for (int64_t e : {1, 0}) {
    auto r = ds->ReadFrames(e);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ASSERT_EQ(r->frames, e == 0 ? 20 : 15);
    for (int64_t i = 0; i < r->frames; ++i) {
      EXPECT_EQ(r->State(i, 0), static_cast<double>(e));
      EXPECT_EQ(r->State(i, 1), static_cast<double>(i)) << "episode " << e << " frame " << i;
      EXPECT_NEAR(r->timestamp[static_cast<size_t>(i)], i / 10.0, 1e-6);
    }
  }
}

TEST_F(BrokenSynthetic, CorruptSidecarIsCorrupt) {
  TempDir tmp("lerobot-broken");
  fs::path root = Copy(tmp);
  ::demian::testing::WriteFile((root / "extras/episode_000000/ep_meta.json").string(), "{\"object_cfgs\": [");
  auto ds = MustOpen(root.string());
  ASSERT_TRUE(ds);
  auto m = ds->Metadata(0);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), StatusCode::kCorrupt);
  EXPECT_THAT(m.status().message(), HasSubstr("ep_meta.json"));
}

// --- synthetic v2.0: one data file per episode --------------------------------------------------

// Writes a LeRobot v2.0 dataset of `n` episodes without cameras: episode e has 5 + e % 4 frames,
// each in its own file, with the values of testdata::FramesSql (state {e, frame, 0.5}).
// `episode_index_of_file` overrides the episode_index stored in an episode's file.
::testing::AssertionResult WriteSyntheticV20(const fs::path& dir, int n,
                                             const std::map<int, int>& episode_index_of_file = {}) {
  fs::create_directories(dir / "meta");
  fs::create_directories(dir / "data/chunk-000");
  // The synthetic v3.0 dataset's info.json, as v2.0 lays it out, without cameras or language.
  nlohmann::json info = nlohmann::json::parse(testdata::kSyntheticInfoJson);
  info["codebase_version"] = "v2.0";
  info["data_path"] = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet";
  for (const char* k : {"video_path", "total_episodes", "total_frames", "total_tasks"}) info.erase(k);
  info["features"].erase("observation.images.front");
  info["features"].erase("language_persistent");
  demian::testing::WriteFile((dir / "meta/info.json").string(), info.dump());
  demian::testing::WriteFile((dir / "meta/tasks.jsonl").string(), "{\"task_index\": 0, \"task\": \"pick the cube\"}\n");
  std::string episodes;
  auto con = sql::Connection::Open("");
  if (!con.ok()) return ::testing::AssertionFailure() << con.status().ToString();
  int from = 0;
  for (int e = 0; e < n; ++e) {
    const int length = 5 + e % 4;
    episodes += "{\"episode_index\": " + std::to_string(e) + ", \"tasks\": [\"pick the cube\"], \"length\": " +
                std::to_string(length) + "}\n";
    auto it = episode_index_of_file.find(e);
    char name[64];
    std::snprintf(name, sizeof name, "data/chunk-000/episode_%06d.parquet", e);
    Status s = con->Execute("COPY (" + testdata::FramesSql(it == episode_index_of_file.end() ? e : it->second, length,
                                                           from, 0, "") +
                            ") TO " + sql::Quote((dir / name).string()) + " (FORMAT parquet)");
    if (!s.ok()) return ::testing::AssertionFailure() << s.ToString();
    from += length;
  }
  demian::testing::WriteFile((dir / "meta/episodes.jsonl").string(), episodes);
  return ::testing::AssertionSuccess();
}

// Whether `f` holds exactly episode e's synthetic rows.
::testing::AssertionResult IsEpisode(const Result<FrameData>& f, int e) {
  if (!f.ok()) return ::testing::AssertionFailure() << "episode " << e << ": " << f.status().ToString();
  if (f->frames != 5 + e % 4) return ::testing::AssertionFailure() << "episode " << e << ": " << f->frames << " frames";
  for (int64_t i = 0; i < f->frames; ++i) {
    if (f->State(i, 0) != e || f->State(i, 1) != static_cast<double>(i) || f->Action(i, 1) != e ||
        std::abs(f->timestamp[static_cast<size_t>(i)] - i / 10.0) > 1e-6)
      return ::testing::AssertionFailure() << "episode " << e << " frame " << i << ": state " << f->State(i, 0)
                                           << ", " << f->State(i, 1);
  }
  return ::testing::AssertionSuccess();
}

// Consecutive v2.0 episode files are read in one query (a run); every episode still gets
// exactly its own rows, whichever order the episodes are asked for, across run boundaries.
TEST(SyntheticV20, EpisodeFilesReadTogetherGiveEachEpisodeItsOwnRows) {
  TempDir tmp("lerobot-v20-runs");
  fs::path root = tmp.path() / "toy_v20";
  ASSERT_TRUE(WriteSyntheticV20(root, 40));
  auto forward = MustOpen(root.string());
  ASSERT_TRUE(forward);
  for (int e = 0; e < 40; ++e) EXPECT_TRUE(IsEpisode(forward->ReadFrames(e), e));
  auto backward = MustOpen(root.string());
  ASSERT_TRUE(backward);
  for (int e = 39; e >= 0; --e) EXPECT_TRUE(IsEpisode(backward->ReadFrames(e), e));
  auto skipping = MustOpen(root.string());
  ASSERT_TRUE(skipping);
  for (int e : {7, 3, 30, 31, 8, 0}) EXPECT_TRUE(IsEpisode(skipping->ReadFrames(e), e));
}

// episodes.jsonl is read in line order and sorted by index: lines out of order give the ordered
// dataset; a repeated index is refused; a line without a length is named by its line number.
TEST(SyntheticV20, EpisodeLinesOutOfOrderAreSortedAndErrorsNameTheLine) {
  TempDir tmp("lerobot-v20-unordered");
  fs::path root = tmp.path() / "toy_v20";
  ASSERT_TRUE(WriteSyntheticV20(root, 6));
  const std::string jsonl = (root / "meta/episodes.jsonl").string();
  std::string text = demian::testing::ReadFile(jsonl);
  std::vector<std::string> lines;
  for (size_t at = 0, nl; (nl = text.find('\n', at)) != std::string::npos; at = nl + 1)
    lines.push_back(text.substr(at, nl - at + 1));
  ASSERT_EQ(lines.size(), 6u);
  std::string reversed;
  for (auto it = lines.rbegin(); it != lines.rend(); ++it) reversed += *it;
  demian::testing::WriteFile(jsonl, reversed);
  auto ds = MustOpen(root.string());
  ASSERT_TRUE(ds);
  ASSERT_EQ(ds->episodes().size(), 6u);
  int64_t from = 0;
  for (int e = 0; e < 6; ++e) {
    EXPECT_EQ(ds->episodes()[e].index, e);
    EXPECT_EQ(ds->episodes()[e].global_from, from);
    from += ds->episodes()[e].length;
    EXPECT_TRUE(IsEpisode(ds->ReadFrames(e), e));
  }

  demian::testing::WriteFile(jsonl, reversed + lines[2]);
  auto twice = Dataset::Open(root.string());
  ASSERT_FALSE(twice.ok());
  EXPECT_THAT(twice.status().message(), HasSubstr("episode 2 is listed twice"));

  demian::testing::WriteFile(jsonl, lines[0] + lines[1] + "{\"episode_index\": 2, \"tasks\": []}\n");
  auto no_length = Dataset::Open(root.string());
  ASSERT_FALSE(no_length.ok());
  EXPECT_EQ(no_length.status().code(), StatusCode::kCorrupt);
  EXPECT_EQ(no_length.status().message(), jsonl + ": line 3 lacks episode_index or length");
}

// A file inside a run that stores another episode's index never lends its rows to that
// episode: here episode 5's file says 6, so the run's rows are still in (episode, index) order
// and only the check of each file's episode catches it. Episode 5 is reported corrupt, naming
// its own file, and episode 6 reads its own rows.
TEST(SyntheticV20, AFileWithAnotherEpisodesIndexKeepsItsRowsToItself) {
  TempDir tmp("lerobot-v20-mislabeled");
  fs::path root = tmp.path() / "toy_v20";
  ASSERT_TRUE(WriteSyntheticV20(root, 12, {{5, 6}}));
  auto ds = MustOpen(root.string());
  ASSERT_TRUE(ds);
  for (int e = 0; e < 12; ++e) {
    auto f = ds->ReadFrames(e);
    if (e == 5) {
      ASSERT_FALSE(f.ok());
      EXPECT_EQ(f.status().code(), StatusCode::kCorrupt);
      EXPECT_THAT(f.status().message(), HasSubstr("episode_000005.parquet"));
    } else {
      EXPECT_TRUE(IsEpisode(f, e));
    }
  }
}

TEST(DatasetOpen, DetectsFormatsAndRejectsOthers) {
  TempDir tmp("lerobot-open");
  EXPECT_EQ(Dataset::Open((tmp.path() / "absent").string()).status().code(), StatusCode::kNotFound);
  ::demian::testing::WriteFile(tmp / "demo.hdf5", "not really");
  // An .hdf5 file goes to the HDF5 reader, which refuses these bytes naming the file.
  auto h5 = Dataset::Open(tmp / "demo.hdf5");
  EXPECT_FALSE(h5.ok());
  EXPECT_THAT(h5.status().message(), HasSubstr("demo.hdf5"));
  fs::create_directories(tmp.path() / "empty");
  EXPECT_EQ(Dataset::Open(tmp / "empty").status().code(), StatusCode::kInvalidArgument);
  fs::create_directories(tmp.path() / "noinfo/meta");
  auto noinfo = Dataset::Open(tmp / "noinfo");
  EXPECT_EQ(noinfo.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(noinfo.status().message(), HasSubstr("meta/info.json"));
}

TEST(DatasetOpen, HostileInfoJsonIsCorruptNotACrash) {
  TempDir tmp("lerobot-hostile");
  fs::create_directories(tmp.path() / "ds/meta");
  const std::string info = tmp / "ds/meta/info.json";
  for (const char* text : {"[]", "{\"codebase_version\": \"v3.0\"}", "{\"codebase_version\": 3, \"fps\": 10}",
                           "{\"codebase_version\": \"v2.0\", \"fps\": 10, \"features\": {\"action\": {\"shape\": [\"x\"]}}}",
                           "{\"codebase_version\": \"v2.0\", \"fps\": 10, \"features\": {\"action\": 5}}",
                           "{\"codebase_version\": \"v3.0\", \"fps\": -1, \"features\": {}}", "\xff\xfe{"}) {
    ::demian::testing::WriteFile(info, text);
    auto ds = Dataset::Open(tmp / "ds");
    EXPECT_FALSE(ds.ok()) << text;
    EXPECT_NE(ds.status().code(), StatusCode::kInternal) << text;
    EXPECT_THAT(ds.status().message(), HasSubstr(tmp.path().string())) << text;
  }
  ::demian::testing::WriteFile(info, "{\"codebase_version\": \"v1.6\", \"fps\": 10, \"features\": {}}");
  EXPECT_EQ(Dataset::Open(tmp / "ds").status().code(), StatusCode::kInvalidArgument);
}

}  // namespace lerobot_test
}  // namespace
}  // namespace demian::dataset
