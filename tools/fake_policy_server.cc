// fake_policy_server: an openpi-protocol policy server with scripted replies, for trying
// `demian serve` and for benchmarks. Prints {"port": N} on stdout once listening; runs until
// SIGINT/SIGTERM, then prints {"requests": N, "connections": N}.
#include <signal.h>

#include <cstdio>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/log.h"
#include "testing/fake_policy_server.h"

int main(int argc, char** argv) {
  demian::serve::FakePolicyOptions o;
  CLI::App app{"Fake openpi policy server (metadata frame, msgpack-numpy replies with \"actions\")."};
  int port = 0;
  double latency_ms = 0;
  app.add_option("--host", o.host, "address to bind")->capture_default_str();
  app.add_option("--port", port, "port (0 = any free port, printed on stdout)")->capture_default_str();
  app.add_option("--latency-ms", latency_ms, "simulated inference time per request")->capture_default_str();
  app.add_option("--horizon", o.horizon, "action horizon (rows of \"actions\")")->capture_default_str();
  app.add_option("--action-dim", o.action_dim, "action dimension")->capture_default_str();
  app.add_option("--metadata", o.metadata_json, "metadata sent first, as a JSON object")->capture_default_str();
  app.add_option("--done-key", o.done_key, "add a done-flag under this reply key");
  app.add_option("--done-every", o.done_every, "the done-flag is 1.0 on every Nth request of a connection");
  app.add_option("--prompts-log", o.prompts_log, "append each received request's prompt to this JSONL file");
  bool no_echo = false;
  app.add_flag("--no-echo", no_echo, "do not echo the received prompt in replies (\"demian_fake/prompt\")");
  CLI11_PARSE(app, argc, argv);
  demian::InitLogging();
  o.port = static_cast<uint16_t>(port);
  o.latency = std::chrono::microseconds(static_cast<int64_t>(latency_ms * 1000));
  o.echo_prompt = !no_echo;

  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  auto server = demian::serve::FakePolicyServer::Start(o);
  if (!server.ok()) {
    std::fprintf(stderr, "fake_policy_server: %s\n", server.status().ToString().c_str());
    return 1;
  }
  std::printf("%s\n", nlohmann::json({{"port", (*server)->port()}}).dump().c_str());
  std::fflush(stdout);
  int sig = 0;
  sigwait(&signals, &sig);
  (*server)->Stop();
  std::printf("%s\n", nlohmann::json({{"requests", (*server)->Requests().size()}, {"connections", (*server)->connections()}})
                          .dump()
                          .c_str());
  return 0;
}
