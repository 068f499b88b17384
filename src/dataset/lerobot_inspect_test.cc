// Black-box tests of `demian inspect` on the fixtures and on broken copies of them: the
// acceptance figures of issue 2 and the bad-input contract (one line naming the file, exit 1).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "testing/lerobot_test_dataset.h"
#include "testing/testing.h"

namespace demian::dataset {
namespace {
namespace lerobot_inspect_test {

namespace fs = std::filesystem;
using ::demian::testing::RunDemian;
using ::demian::testing::RunResult;
using ::demian::testing::TempDir;
using ::testing::HasSubstr;

nlohmann::json InspectJson(const std::string& path) {
  RunResult r = RunDemian({"inspect", path, "--json"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out, nullptr, false);
  EXPECT_FALSE(j.is_discarded()) << r.out;
  return j;
}

const nlohmann::json* Camera(const nlohmann::json& j, const std::string& key) {
  for (const auto& c : j["cameras"])
    if (c["key"] == key) return &c;
  return nullptr;
}

// The last stderr line, which must be the whole error: one line naming the file.
void ExpectOneLineError(const RunResult& r, const std::string& names) {
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_EQ(r.signal, 0);
  ASSERT_FALSE(r.err.empty());
  std::string last = r.err.substr(0, r.err.size() - 1);
  last = last.substr(last.rfind('\n') == std::string::npos ? 0 : last.rfind('\n') + 1);
  EXPECT_THAT(last, HasSubstr("demian inspect: "));
  EXPECT_THAT(last, HasSubstr(names)) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
}

TEST(Inspect, Gr00tAcceptanceFigures) {
  DEMIAN_FIXTURE_OR_SKIP(root, "lerobot/gr00t_pick_v20");
  auto j = InspectJson(root);
  EXPECT_EQ(j["format"], "lerobot");
  EXPECT_EQ(j["codebase_version"], "v2.0");
  EXPECT_EQ(j["episodes"], 5);
  EXPECT_EQ(j["frames"], 2096);
  EXPECT_EQ(j["fps"], 20.0);
  EXPECT_EQ(j["tasks"], 6);
  EXPECT_EQ(j["state_dim"], 44);
  EXPECT_EQ(j["action_dim"], 44);
  EXPECT_FALSE(j.contains("info_total_frames"));
  const auto* ego = Camera(j, "observation.images.ego_view");
  ASSERT_NE(ego, nullptr);
  EXPECT_EQ((*ego)["codec"], "h264");
  EXPECT_EQ((*ego)["width"], 256);
  EXPECT_EQ((*ego)["height"], 256);
  EXPECT_EQ((*ego)["present"], true);
  const auto* declared = Camera(j, "observation.images.egoview");
  ASSERT_NE(declared, nullptr);
  EXPECT_EQ((*declared)["present"], false);
  ASSERT_FALSE(j["task_sample"].empty());
  EXPECT_EQ(j["task_sample"][0], "pick the pear from the counter and place it in the plate");
}

TEST(Inspect, RebotAcceptanceFigures) {
  DEMIAN_FIXTURE_OR_SKIP(root, "lerobot/rebot_devarm_v30");
  auto j = InspectJson(root);
  EXPECT_EQ(j["codebase_version"], "v3.0");
  EXPECT_EQ(j["episodes"], 1);
  EXPECT_EQ(j["frames"], 871);
  EXPECT_EQ(j["fps"], 30.0);
  EXPECT_TRUE(j["cameras"].empty());
  EXPECT_EQ(j["robot_type"], "seeed_b601_dm_follower");
}

TEST(Inspect, HumanSummary) {
  DEMIAN_FIXTURE_OR_SKIP(root, "lerobot/gr00t_pick_v20");
  RunResult r = RunDemian({"inspect", root});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("episodes  5   frames 2096   fps 20"));
  EXPECT_THAT(r.out, HasSubstr("observation.images.egoview"));
  EXPECT_THAT(r.out, HasSubstr("NOT PRESENT"));
}

TEST(Inspect, FramesAreCountedAndADisagreeingTotalIsReported) {
  DEMIAN_FIXTURE_OR_SKIP(fixture, "lerobot/rebot_devarm_v30");
  TempDir tmp("inspect-total");
  fs::path root = tmp.path() / "rebot";
  testdata::CopyWritable(fixture, root);
  std::string info = ::demian::testing::ReadFile((root / "meta/info.json").string());
  size_t at = info.find("\"total_frames\": 871");
  ASSERT_NE(at, std::string::npos);
  info.replace(at, 19, "\"total_frames\": 900");
  ::demian::testing::WriteFile((root / "meta/info.json").string(), info);
  auto j = InspectJson(root.string());
  EXPECT_EQ(j["frames"], 871);
  EXPECT_EQ(j["info_total_frames"], 900);
}

TEST(Inspect, UsageErrors) {
  EXPECT_EQ(RunDemian({"inspect"}).exit_code, 2);
  EXPECT_EQ(RunDemian({"inspect", "--bogus", "x"}).exit_code, 2);
}

// --- bad input ---------------------------------------------------------------------------------

class InspectBroken : public ::testing::Test {
 protected:
  // A writable copy of a fixture in a temp dir (never in the repository).
  std::string CopyOf(const std::string& rel) {
    std::string src = ::demian::testing::FixturePath(rel);
    if (src.empty()) return "";
    fs::path p = tmp_.path() / fs::path(rel).filename();
    testdata::CopyWritable(src, p);
    return p.string();
  }
  TempDir tmp_{"inspect-broken"};
};

#define COPY_OR_SKIP(var, rel)       \
  std::string var = CopyOf(rel);     \
  if (var.empty()) GTEST_SKIP() << "fixture ../shared/fixtures/" << (rel) << " not present"

TEST_F(InspectBroken, MissingInfoJson) {
  COPY_OR_SKIP(root, "lerobot/rebot_devarm_v30");
  fs::remove(root + "/meta/info.json");
  ExpectOneLineError(RunDemian({"inspect", root}), root + "/meta/info.json");
}

TEST_F(InspectBroken, CorruptInfoJson) {
  COPY_OR_SKIP(root, "lerobot/gr00t_pick_v20");
  ::demian::testing::WriteFile(root + "/meta/info.json", "{\"codebase_version\": \"v2.0\", \"fps\": ");
  ExpectOneLineError(RunDemian({"inspect", root, "--json"}), root + "/meta/info.json");
}

TEST_F(InspectBroken, TruncatedDataParquet) {
  COPY_OR_SKIP(root, "lerobot/rebot_devarm_v30");
  fs::resize_file(root + "/data/chunk-000/file-000.parquet", 1000);
  ExpectOneLineError(RunDemian({"inspect", root}), root + "/data/chunk-000/file-000.parquet");
}

TEST_F(InspectBroken, TruncatedEpisodesParquet) {
  COPY_OR_SKIP(root, "lerobot/rebot_devarm_v30");
  fs::resize_file(root + "/meta/episodes/chunk-000/file-000.parquet", 100);
  ExpectOneLineError(RunDemian({"inspect", root}), root + "/meta/episodes/chunk-000/file-000.parquet");
}

TEST_F(InspectBroken, GarbageV2DataParquet) {
  COPY_OR_SKIP(root, "lerobot/gr00t_pick_v20");
  ::demian::testing::WriteFile(root + "/data/chunk-000/episode_000000.parquet", "PAR1 this is not parquet");
  ExpectOneLineError(RunDemian({"inspect", root}), root + "/data/chunk-000/episode_000000.parquet");
}

TEST_F(InspectBroken, CorruptEpisodesJsonl) {
  COPY_OR_SKIP(root, "lerobot/gr00t_pick_v20");
  ::demian::testing::WriteFile(root + "/meta/episodes.jsonl", "{\"episode_index\": 0, \"length\": 4\n");
  ExpectOneLineError(RunDemian({"inspect", root}), root + "/meta/episodes.jsonl");
}

TEST_F(InspectBroken, DataTemplatePointingNowhere) {
  COPY_OR_SKIP(root, "lerobot/gr00t_pick_v20");
  std::string info = ::demian::testing::ReadFile(root + "/meta/info.json");
  const std::string from = "data/chunk-{episode_index:03d}/episode_{episode_index:06d}.parquet";
  size_t at = info.find(from);
  ASSERT_NE(at, std::string::npos);
  info.replace(at, from.size(), "data/nowhere/ep_{episode_index}.parquet");
  ::demian::testing::WriteFile(root + "/meta/info.json", info);
  ExpectOneLineError(RunDemian({"inspect", root}), root + "/data/nowhere/ep_0.parquet");
}

TEST_F(InspectBroken, TemplateWithUnknownField) {
  COPY_OR_SKIP(root, "lerobot/rebot_devarm_v30");
  std::string info = ::demian::testing::ReadFile(root + "/meta/info.json");
  const std::string from = "{file_index:03d}.parquet";
  size_t at = info.find(from);
  ASSERT_NE(at, std::string::npos);
  info.replace(at, from.size(), "{shard:03d}.parquet");
  ::demian::testing::WriteFile(root + "/meta/info.json", info);
  ExpectOneLineError(RunDemian({"inspect", root}), root + "/meta/info.json");
}

TEST_F(InspectBroken, MissingMp4IsReportedNotPresent) {
  COPY_OR_SKIP(root, "lerobot/gr00t_pick_v20");
  for (int e = 0; e < 5; ++e)
    fs::remove(root + "/videos/chunk-000/observation.images.ego_view/episode_00000" + std::to_string(e) + ".mp4");
  auto j = InspectJson(root);
  const auto* ego = Camera(j, "observation.images.ego_view");
  ASSERT_NE(ego, nullptr);
  EXPECT_EQ((*ego)["present"], false);
}

TEST_F(InspectBroken, TruncatedMp4DoesNotCrashInspect) {
  COPY_OR_SKIP(root, "lerobot/gr00t_pick_v20");
  fs::resize_file(root + "/videos/chunk-000/observation.images.ego_view/episode_000000.mp4", 4096);
  RunResult r = RunDemian({"inspect", root, "--json"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.signal, 0);
}

}  // namespace lerobot_inspect_test
}  // namespace
}  // namespace demian::dataset
