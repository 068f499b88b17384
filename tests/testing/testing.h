// testing.h — helpers shared by DeMiAn's tests: temporary directories, running the built
// `demian` binary the way a user does, and locating the shared fixtures.
//
// Paths default to the build and source trees this test was built from; environment variables
// override them: DEMIAN_BIN (the binary), DEMIAN_SOURCE_DIR, DEMIAN_FIXTURES (default
// <source>/../shared/fixtures; may be absent in a clone without ../shared), DEMIAN_TEST_TMP.
//
// Ownership: a TempDir owns its directory (removed on destruction unless the test failed); a
// Background owns its child process (killed and reaped on destruction) and the pipe of its
// stdout. Thread-safety: helpers may be called from any test thread; one Background or TempDir
// object is used by one thread at a time. SampleDataset is safe across threads and processes.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

namespace demian::testing {

// A fresh directory under DEMIAN_TEST_TMP (or /tmp), removed when the object dies unless the
// test failed (kept for inspection; its path is printed).
class TempDir {
 public:
  explicit TempDir(const std::string& tag = "t");
  ~TempDir();
  const std::filesystem::path& path() const { return path_; }
  std::string operator/(const std::string& rel) const { return (path_ / rel).string(); }

 private:
  std::filesystem::path path_;
};

struct RunResult {
  int exit_code = -1;  // -1 if killed by a signal
  int signal = 0;
  std::string out;     // stdout
  std::string err;     // stderr
};

// Runs the demian binary with `args` (no shell), capturing stdout and stderr.
RunResult RunDemian(const std::vector<std::string>& args, const std::string& stdin_text = "");
// Runs any program (argv[0] looked up on PATH when it has no slash).
RunResult Run(const std::vector<std::string>& argv, const std::string& stdin_text = "");

// A program running in the background (a fake server, a job to be killed). Its stdout is
// readable line by line; the destructor kills it (SIGKILL) and reaps it.
class Background {
 public:
  explicit Background(const std::vector<std::string>& argv);
  ~Background();
  Background(const Background&) = delete;
  Background& operator=(const Background&) = delete;

  bool running() const { return pid_ > 0; }
  int pid() const { return pid_; }
  // Next line of stdout (without the newline); "" on EOF or after `timeout_ms`.
  std::string ReadLine(int timeout_ms = 10000);
  // Sends `sig` and waits; returns the exit code (or -signal).
  int Stop(int sig = 15);

 private:
  int pid_ = -1;
  int out_fd_ = -1;
  std::string buffer_;
};

// Starts a tools/ server that prints its port as the first stdout line; 0 when it did not.
int StartServerPort(Background& server);

// Minimal HTTP GET on 127.0.0.1:port, returning the body ("" on failure).
std::string HttpGet(int port, const std::string& path);

std::string DemianBin();
std::string SourceDir();
// Path of a built helper executable (tools/*.cc), e.g. ToolBin("fake_vlm_server").
std::string ToolBin(const std::string& name);
// Absolute path of ../shared/fixtures/<rel>, or "" when the fixtures are not present.
std::string FixturePath(const std::string& rel);

// The dataset `demian sample --out DIR <options...>` writes, generated once and shared: by every
// test asking for the same options and `name`, in this process and in every other (ctest runs
// each test case as its own process, often in parallel). The first caller generates it under
// <DEMIAN_TEST_TMP>/fixtures/sample-<key>/<name> — under an flock, into a temporary directory
// renamed into place, so others wait for it and never see half of it; later callers reuse it.
// The key covers `options`, `name` and the demian binary's size and mtime, so a rebuilt binary
// generates afresh. Its files are read-only: copy the dataset before changing it. Returns the
// dataset's path, or "" with the reason in `*error`.
std::string SampleDataset(const std::vector<std::string>& options, const std::string& name = "ds",
                          std::string* error = nullptr);

// The shared sample of 3 episodes at 32x32 (SampleDataset) annotated with the kinematic backend
// (--strategy gripper) and mixed (`demian mix --seed 1`): a small LeRobot dataset to train on.
// Made once per test process under a TempDir; returns its path ("" with a failed expectation when
// a step fails). Thread-compatible: call it from the test thread.
const std::string& MixedSampleDataset();

std::string ReadFile(const std::string& path);
void WriteFile(const std::string& path, const std::string& content);

}  // namespace demian::testing

// Skips the current test with a one-line reason when a shared fixture is missing.
#define DEMIAN_FIXTURE_OR_SKIP(var, rel)                                           \
  std::string var = ::demian::testing::FixturePath(rel);                           \
  if (var.empty()) GTEST_SKIP() << "fixture ../shared/fixtures/" << (rel) << " not present"
