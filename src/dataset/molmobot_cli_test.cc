// Black-box tests: the built `demian` on a MolmoBot file written by `demian sample --format
// molmobot` — inspect, segment (labels from policy_phase, whole clips), annotate with the
// kinematic backend, export — the way a user runs them.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "testing/testing.h"

namespace demian::dataset {
namespace {
namespace molmobot_cli_test {

namespace fs = std::filesystem;
using demian::testing::RunDemian;
using demian::testing::TempDir;
using nlohmann::json;

std::string Sample(const TempDir& tmp) {
  auto r = RunDemian({"sample", "--format", "molmobot", "--out", tmp / "molmo"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  std::string h5 = r.out.substr(0, r.out.find('\n'));
  EXPECT_TRUE(fs::is_regular_file(h5)) << r.out;
  return h5;
}

json Json(const std::vector<std::string>& args) {
  auto r = RunDemian(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  json j = json::parse(r.out, nullptr, false);
  EXPECT_FALSE(j.is_discarded()) << r.out;
  return j;
}

TEST(MolmoBotCli, InspectSegmentAnnotateExport) {
  TempDir tmp("molmocli");
  const std::string h5 = Sample(tmp);
  const std::string dir = tmp / "molmo";

  json info = Json({"inspect", h5, "--json"});
  EXPECT_EQ(info["format"], "molmobot");
  EXPECT_EQ(info["episodes"], 2);
  EXPECT_EQ(info["frames"], 82);
  EXPECT_EQ(info["fps"], 15);
  ASSERT_EQ(info["cameras"].size(), 2u) << info.dump();
  EXPECT_EQ(info["cameras"][0]["key"], "exo_camera_1");
  auto table = RunDemian({"inspect", dir});
  EXPECT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find("molmobot"), std::string::npos) << table.out;

  // The frames a VLM would see come from the camera mp4s.
  auto frames =
      RunDemian({"frames", h5, "--episode", "1", "--count", "3", "--camera", "wrist_camera", "--out", tmp / "frames"});
  EXPECT_EQ(frames.exit_code, 0) << frames.err;
  int pngs = 0;
  for (const auto& e : fs::directory_iterator(tmp / "frames")) pngs += e.path().extension() == ".png";
  EXPECT_EQ(pngs, 3);

  // Labels: one segment per run of policy_phase, named by obs_scene's phase map.
  json labels = Json({"segment", h5, "--strategy", "labels", "--json"});
  ASSERT_EQ(labels.size(), 20u) << labels.dump();  // ten phase runs per trajectory
  EXPECT_EQ(labels[0]["label"], "gripper open");
  EXPECT_EQ(labels[1]["label"], "pregrasp");
  EXPECT_EQ(labels[1]["prev_label"], "gripper open");
  EXPECT_EQ(labels[1]["next_label"], "grasp");
  EXPECT_EQ(labels[9]["label"], "go home");
  EXPECT_EQ(labels[0]["strategy"], "labels");
  EXPECT_EQ(labels[10]["episode"], 1);
  // Whole clips, as the seed annotates MolmoBot.
  json whole = Json({"segment", h5, "--strategy", "episode", "--json"});
  ASSERT_EQ(whole.size(), 2u);
  EXPECT_EQ(whole[0]["from"], 0);
  EXPECT_EQ(whole[0]["to"], labels[9]["to"]);
  EXPECT_EQ(whole[1]["label"], "pick up the mug and place it in the bowl");
  // The gripper strategy finds one grasp-and-release per trajectory: whole clips again.
  auto grip = RunDemian({"segment", h5, "--strategy", "gripper"});
  EXPECT_EQ(grip.exit_code, 0) << grip.err;
  EXPECT_NE(grip.err.find("embodiment molmobot_franka"), std::string::npos) << grip.err;

  // Annotate whole clips with the kinematic backend, then export.
  const std::string store = tmp / "ann.duckdb";
  auto ann = RunDemian({"annotate", h5, "--store", store, "--backend", "kinematic", "--strategy", "episode", "-q"});
  ASSERT_EQ(ann.exit_code, 0) << ann.err;
  const std::string out = tmp / "ann.jsonl";
  auto ex = RunDemian({"export", store, "--format", "jsonl", "--out", out});
  ASSERT_EQ(ex.exit_code, 0) << ex.err;
  std::istringstream lines(demian::testing::ReadFile(out));
  std::string line;
  int records = 0;
  while (std::getline(lines, line)) {
    json rec = json::parse(line);
    const json& a = rec["annotations"];
    const std::string object = rec["episode_index"] == 0 ? "apple" : "mug";
    ASSERT_TRUE(a.contains("scene_composition")) << line;
    EXPECT_EQ(a["scene_composition"]["status"], "ok") << line;
    const std::string scene = a["scene_composition"]["text"];
    EXPECT_NE(scene.find(object), std::string::npos) << scene;
    EXPECT_NE(scene.find("bowl"), std::string::npos) << scene;
    EXPECT_EQ(a["physical_motion"]["status"], "ok") << line;
    const std::string motion = a["physical_motion"]["text"];
    EXPECT_NE(motion.find("closes"), std::string::npos) << motion;
    EXPECT_NE(motion.find("down"), std::string::npos) << motion;
    EXPECT_EQ(a["arm_pose"]["status"], "ok") << line;
    ++records;
  }
  EXPECT_EQ(records, 2);

  // The labels strategy annotates each phase; the directory form of the dataset works too.
  auto ann2 = RunDemian({"annotate", dir, "--store", tmp / "phases.duckdb", "--strategy", "labels", "-q"});
  ASSERT_EQ(ann2.exit_code, 0) << ann2.err;
}

// The VLM path: frames sampled from the camera mp4s go to an OpenAI-compatible server (the fake
// one in tools/), one request per aspect of each phase segment.
TEST(MolmoBotCli, AnnotateWithTheOpenAiBackendSendsFramesFromTheMp4s) {
  TempDir tmp("molmocli");
  const std::string h5 = Sample(tmp);
  demian::testing::Background server({demian::testing::ToolBin("fake_vlm_server"), "--port", "0"});
  const int port = demian::testing::StartServerPort(server);
  ASSERT_GT(port, 0);
  auto r = RunDemian({"annotate", h5, "--store", tmp / "vlm.duckdb", "--backend", "openai", "--endpoint",
                      "http://127.0.0.1:" + std::to_string(port) + "/v1", "--model", "fake", "--strategy", "labels",
                      "--camera", "exo_camera_1", "--limit", "3", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json summary = json::parse(r.out, nullptr, false);
  ASSERT_TRUE(summary.is_object()) << r.out;
  EXPECT_EQ(summary["ok"], 12) << r.out;  // 3 segments x 4 aspects
  EXPECT_EQ(summary["failed"], 0);
  EXPECT_EQ(summary["prompts"], "robot");
  // The fake server counts 66 prompt tokens per (valid JPEG) image: at least one per request.
  EXPECT_GE(summary["tokens_in"].get<int64_t>(), 12 * 66);
  json stats = json::parse(demian::testing::HttpGet(port, "/stats"), nullptr, false);
  EXPECT_EQ(stats["violations"], 0) << stats.dump();
}

TEST(MolmoBotCli, ErrorsNameTheFile) {
  TempDir tmp("molmocli");
  const std::string h5 = Sample(tmp);
  // Truncate the file: inspect fails with exit 1 and a message naming it.
  std::string bytes = demian::testing::ReadFile(h5);
  demian::testing::WriteFile(h5, bytes.substr(0, bytes.size() / 3));
  auto r = RunDemian({"inspect", h5});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(h5), std::string::npos) << r.err;
  auto again = RunDemian({"sample", "--format", "molmobot", "--out", tmp / "molmo"});
  EXPECT_EQ(again.exit_code, 2) << "refuses to overwrite without --force";
  EXPECT_EQ(RunDemian({"sample", "--format", "molmobot", "--out", tmp / "molmo", "--force"}).exit_code, 0);
  EXPECT_EQ(RunDemian({"inspect", h5}).exit_code, 0);
}

}  // namespace molmobot_cli_test
}  // namespace
}  // namespace demian::dataset
