// `demian policy`: serve a `demian train` checkpoint over the openpi websocket protocol. See
// learn/policy_server.h.
#include <CLI/CLI.hpp>

#include <cstdio>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "cli/command.h"
#include "learn/runtime.h"
#include "learn/policy.h"
#include "learn/policy_server.h"
#include "serve/setup.h"

namespace demian::cli {
namespace {

int RunPolicy(int argc, char** argv) {
  CLI::App app{"Serve a trained DeMiAn VLA checkpoint as an openpi policy server (websocket + msgpack, /healthz)"};
  std::string checkpoint, listen = "127.0.0.1:8000";
  learn::PolicyOptions po;
  app.add_option("--checkpoint", checkpoint, "checkpoint directory (demian train --out)")->required();
  app.add_option("--listen", listen, "address to listen on, HOST:PORT (port 0 = any free port)")->capture_default_str();
  app.add_option("--threads", po.threads, "LibTorch threads (0 = all cores)")->capture_default_str();
  app.add_option("--seed", po.seed, "seed of the flow's initial noise (the same for every request)")->capture_default_str();
  DEMIAN_PARSE(app, argc, argv);
  learn::RelaunchWithPassiveOpenMp(argc, argv, "demian");  // see learn/runtime.h
  learn::PolicyServerOptions so;
  auto addr = serve::ParseListenAddress(listen);
  if (!addr.ok()) return Fail("policy", addr.status());
  so.host = addr->first;
  so.port = addr->second;
  auto policy = learn::Policy::Load(checkpoint, po);
  if (!policy.ok()) return Fail("policy", policy.status());

  BlockTerminationSignals();
  auto server = learn::PolicyServer::Start(**policy, so);
  if (!server.ok()) return Fail("policy", server.status());
  const auto& meta = (*policy)->meta();
  nlohmann::json ready = {{"event", "listening"}, {"host", so.host}, {"port", (*server)->port()},
                          {"checkpoint", (*policy)->step_dir()}, {"step", (*policy)->step()},
                          {"image_keys", meta.observation_keys}, {"state_key", meta.state_key},
                          {"action_horizon", meta.model.horizon}, {"action_dim", meta.model.action_dim}};
  std::printf("%s\n", ready.dump().c_str());
  std::fflush(stdout);
  spdlog::info("policy {} (step {}) listening on {}:{}", (*policy)->step_dir(), (*policy)->step(), so.host,
               (*server)->port());
  const int sig = WaitForTerminationSignal();
  spdlog::info("signal {}: shutting down after {} requests", sig, (*server)->requests());
  (*server)->Stop();
  return 0;
}

}  // namespace

DEMIAN_COMMAND("policy", "serve a trained policy checkpoint over the openpi websocket protocol", RunPolicy);

}  // namespace demian::cli
