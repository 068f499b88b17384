#include "serve/learned_source.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/paths.h"
#include "serve/openai_source.h"

extern char** environ;

namespace demian::serve {

namespace {

class LearnedSource : public InstructionSource {
 public:
  LearnedSource(pid_t pid, std::string checkpoint, std::unique_ptr<InstructionSource> client)
      : pid_(pid), checkpoint_(std::move(checkpoint)), client_(std::move(client)) {}
  ~LearnedSource() override {
    client_.reset();  // no question in flight any more
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
  }
  void Ask(InstructorInput input, InstructorCallback done) override { client_->Ask(std::move(input), std::move(done)); }
  std::string Describe() const override { return "learned(" + checkpoint_ + " via " + client_->Describe() + ")"; }

 private:
  pid_t pid_;
  std::string checkpoint_;
  std::unique_ptr<InstructionSource> client_;
};

void Reap(pid_t pid) {
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
}

}  // namespace

Result<std::unique_ptr<InstructionSource>> MakeLearnedSource(const InstructionSourceOptions& options) {
  if (options.checkpoint.empty())
    return Status::InvalidArgument(
        "--instructor learned needs --checkpoint (a demian train-instructor --out directory)");
  const std::string bin = LearnBinary();
  std::vector<std::string> args = {
      bin,        "instructor-server", "--checkpoint", options.checkpoint,
      "--listen", "127.0.0.1:0",       "--threads",    std::to_string(options.learned_threads)};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) return Status::Unavailable("learned instructor: pipe failed");
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, fds[1], STDOUT_FILENO);
  setenv("OMP_WAIT_POLICY", "PASSIVE", /*overwrite=*/0);  // learn/runtime.h
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, bin.c_str(), &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  close(fds[1]);
  if (rc != 0) {
    close(fds[0]);
    return Status::Unavailable("learned instructor: cannot run " + bin + ": " + std::strerror(rc));
  }
  // The first stdout line: {"event":"listening","port":N,...}.
  std::string line;
  const auto deadline = std::chrono::steady_clock::now() + options.learned_startup;
  bool eof = false;
  while (line.find('\n') == std::string::npos && !eof) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd p{fds[0], POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    char buf[512];
    const ssize_t n = read(fds[0], buf, sizeof buf);
    if (n <= 0)
      eof = true;
    else
      line.append(buf, static_cast<size_t>(n));
  }
  close(fds[0]);  // later output goes nowhere (the server prints nothing else on stdout)
  auto j = nlohmann::json::parse(line.substr(0, line.find('\n')), nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("port") || !j["port"].is_number_integer()) {
    Reap(pid);
    return Status::Unavailable("learned instructor: " + bin + " instructor-server --checkpoint " + options.checkpoint +
                               (eof ? " exited" : " did not report a port") + " (its stderr says why)");
  }
  InstructionSourceOptions client = options;
  client.endpoint = "http://127.0.0.1:" + std::to_string(j["port"].get<int>()) + "/v1";
  client.model = "demian-learned-instructor";
  client.api_key.clear();
  auto source = MakeOpenAiSource(client);
  if (!source.ok()) {
    Reap(pid);
    return source.status();
  }
  spdlog::info("learned instructor {} (step {}) served by pid {} at {}", options.checkpoint, j.value("step", 0), pid,
               client.endpoint);
  return std::unique_ptr<InstructionSource>(
      std::make_unique<LearnedSource>(pid, options.checkpoint, std::move(*source)));
}

}  // namespace demian::serve
