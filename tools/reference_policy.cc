// reference_policy — the scripted expert or the random policy of `demian eval`, served over
// openpi's websocket protocol (rollout/reference_policy.h).
//
//   build/reference_policy --policy expert --port 8000     (needs demian eval --privileged)
//   build/reference_policy --policy random --port 0        (prints the chosen port)
//   build/reference_policy --policy replay --dataset DS     (recorded actions of a demian sample dataset;
//                                                            demian eval --training-layouts)
#include <signal.h>

#include <atomic>
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "rollout/reference_policy.h"
#include "sample/tasks.h"

int main(int argc, char** argv) {
  using namespace demian;
  CLI::App app{"Reference policies for demian eval, over openpi's websocket protocol"};
  std::string policy = "expert", host = "127.0.0.1", suite_name = "sample", dataset;
  int port = 8000, horizon = 10, replan = 8, latency_ms = 0;
  uint64_t seed = 0;
  app.add_option("--policy", policy, "expert | random | replay")
      ->check(CLI::IsMember({"expert", "random", "replay"}))
      ->capture_default_str();
  app.add_option("--dataset", dataset, "replay: the demian sample dataset whose recorded actions to serve");
  app.add_option("--host", host, "address to bind")->capture_default_str();
  app.add_option("--port", port, "port (0 = a free one, printed on stdout)")->capture_default_str();
  app.add_option("--suite", suite_name, "task suite the expert knows")->capture_default_str();
  app.add_option("--horizon", horizon, "action rows per reply")->capture_default_str();
  app.add_option("--replan-steps", replan, "rows the client executes per reply (expert's clock)")->capture_default_str();
  app.add_option("--latency-ms", latency_ms, "added delay per reply")->capture_default_str();
  app.add_option("--seed", seed, "random policy seed")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (horizon < 1 || replan < 1 || port < 0 || port > 65535) {
    std::fprintf(stderr, "reference_policy: --horizon, --replan-steps must be positive and --port a port\n");
    return 2;
  }
  auto suite = sample::LoadTaskSuite(suite_name);
  if (!suite.ok()) {
    std::fprintf(stderr, "reference_policy: %s\n", suite.status().ToString().c_str());
    return 1;
  }
  std::vector<rollout::ReplayEpisode> replay;
  if (policy == "replay") {
    if (dataset.empty()) {
      std::fprintf(stderr, "reference_policy: --policy replay needs --dataset\n");
      return 2;
    }
    auto loaded = rollout::LoadReplayEpisodes(*suite, dataset);
    if (!loaded.ok()) {
      std::fprintf(stderr, "reference_policy: %s\n", loaded.status().ToString().c_str());
      return 1;
    }
    replay = std::move(*loaded);
  }
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  auto so = rollout::ReferenceServerOptions("demian-" + policy);
  so.host = host;
  so.port = static_cast<uint16_t>(port);
  so.latency = std::chrono::milliseconds(latency_ms);
  rollout::ExpertOptions eo;
  eo.horizon = horizon;
  eo.replan_steps = replan;
  const sample::TaskSuite& s = *suite;
  auto server = serve::OpenpiServer::Start(so, [&](int64_t connection) -> std::unique_ptr<rollout::PolicySession> {
    if (policy == "expert") return rollout::MakeExpertSession(s, eo);
    if (policy == "replay") return rollout::MakeReplaySession(s, replay, eo);
    return rollout::MakeRandomSession(seed * 1000003 + static_cast<uint64_t>(connection - 1), horizon);
  });
  if (!server.ok()) {
    std::fprintf(stderr, "reference_policy: %s\n", server.status().ToString().c_str());
    return 1;
  }
  std::printf("{\"event\":\"listening\",\"policy\":\"%s\",\"port\":%u}\n", policy.c_str(), (*server)->port());
  std::fflush(stdout);
  int sig = 0;
  sigwait(&signals, &sig);
  (*server)->Stop();
  return 0;
}
