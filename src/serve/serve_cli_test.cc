// Black-box tests of `demian serve`, run as a user runs it, against the fake policy server.
#include <signal.h>

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "testing/fake_policy_server.h"
#include "serve/openpi_client.h"
#include "testing/testing.h"

namespace demian::serve {
namespace {
namespace serve_cli_test {

using testing::RunDemian;

TEST(ServeCli, UsageErrors) {
  EXPECT_EQ(RunDemian({"serve", "--help"}).exit_code, 0);
  EXPECT_EQ(RunDemian({"serve"}).exit_code, 2);  // --upstream is required
  auto no_instructor = RunDemian({"serve", "--upstream", "ws://127.0.0.1:1"});
  EXPECT_EQ(no_instructor.exit_code, 2);
  EXPECT_NE(no_instructor.err.find("--instructor is required unless --mode off"), std::string::npos) << no_instructor.err;
  EXPECT_EQ(RunDemian({"serve", "--upstream", "wss://x:1", "--mode", "off"}).exit_code, 2);
  EXPECT_EQ(RunDemian({"serve", "--upstream", "ws://x:1", "--mode", "fast"}).exit_code, 2);
  EXPECT_EQ(RunDemian({"serve", "--upstream", "ws://x:1", "--mode", "off", "--composite", "dynamic"}).exit_code, 2);
  auto embedded = RunDemian({"serve", "--upstream", "ws://127.0.0.1:1", "--instructor", "embedded"});
  EXPECT_EQ(embedded.exit_code, 2);  // the embedded instructor is built from a store
  EXPECT_NE(embedded.err.find("--instructor embedded needs --store"), std::string::npos) << embedded.err;
}

using testing::Background;

TEST(ServeCli, ServesARobotClientAndPrintsTheSummaryOnSigterm) {
  auto fake = FakePolicyServer::Start({});
  ASSERT_TRUE(fake.ok());
  testing::TempDir dir("serve-cli");
  Background serve({testing::DemianBin(), "serve", "--upstream", (*fake)->url(), "--listen", "127.0.0.1:0",
                    "--instructor", "text:Reach for the cube.", "--instructor-delay-ms", "300", "--replan-steps", "2",
                    "--metrics", dir / "m.jsonl"});
  std::string line = serve.ReadLine(20000);
  ASSERT_FALSE(line.empty()) << "demian serve did not report listening";
  auto ready = nlohmann::json::parse(line);
  ASSERT_EQ(ready["event"], "listening");
  RobotLoopOptions ro;
  ro.url = "ws://127.0.0.1:" + std::to_string(ready["port"].get<int>());
  ro.rate_hz = 20;
  ro.replan_steps = 2;
  ro.steps = 20;  // 1 s: the 0.3 s answer arrives mid-episode
  ro.cameras = 1;
  ro.image_size = 32;
  auto report = RunRobotLoop(ro);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_EQ(report->prompts.front(), ro.prompt);
  EXPECT_EQ(report->prompts.back(), ro.prompt + " Reach for the cube.");
  EXPECT_EQ(serve.Stop(SIGTERM), 0);
  std::string summary_line = serve.ReadLine(5000);
  ASSERT_FALSE(summary_line.empty());
  auto summary = nlohmann::json::parse(summary_line);
  EXPECT_EQ(summary["event"], "summary");
  EXPECT_EQ(summary["episodes"], 1);
  EXPECT_EQ(summary["instructor"]["ok"], 1);
  auto metrics = nlohmann::json::parse(testing::ReadFile(dir / "m.jsonl"));
  EXPECT_GT(metrics["injected_step"].get<int>(), 0);
  EXPECT_EQ(metrics["injected_step"].get<int>() % 2, 0);
}

}  // namespace serve_cli_test
}  // namespace
}  // namespace demian::serve
