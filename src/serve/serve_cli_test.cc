// Black-box tests of `demian serve`, run as a user runs it, against the fake policy server.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "serve/fake_policy_server.h"
#include "serve/openpi_client.h"
#include "testing/testing.h"

extern char** environ;

namespace demian::serve {
namespace {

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

// Runs `demian serve` in the background; reads its stdout line by line.
class Background {
 public:
  explicit Background(const std::vector<std::string>& argv) {
    int out[2];
    EXPECT_EQ(pipe(out), 0);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], 1);
    posix_spawn_file_actions_addclose(&fa, out[0]);
    posix_spawn_file_actions_addclose(&fa, out[1]);
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    EXPECT_EQ(posix_spawn(&pid_, args[0], &fa, nullptr, args.data(), environ), 0);
    posix_spawn_file_actions_destroy(&fa);
    close(out[1]);
    fd_ = out[0];
  }
  ~Background() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    if (fd_ >= 0) close(fd_);
  }
  // The next stdout line, or "" after `timeout_ms`.
  std::string ReadLine(int timeout_ms) {
    auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (true) {
      auto nl = buf_.find('\n');
      if (nl != std::string::npos) {
        std::string line = buf_.substr(0, nl);
        buf_.erase(0, nl + 1);
        return line;
      }
      int left = static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count());
      if (left <= 0) return "";
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, left) <= 0) return "";
      char chunk[4096];
      ssize_t n = read(fd_, chunk, sizeof chunk);
      if (n <= 0) return "";
      buf_.append(chunk, n);
    }
  }
  int Terminate() {
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

 private:
  pid_t pid_ = -1;
  int fd_ = -1;
  std::string buf_;
};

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
  EXPECT_EQ(serve.Terminate(), 0);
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

}  // namespace
}  // namespace demian::serve
