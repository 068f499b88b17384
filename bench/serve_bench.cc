// serve_bench: latency the proxy adds to an openpi round trip, on loopback.
//
// A fake policy server (zero inference time) in this process; a client sends the same
// observation (three 224x224x3 uint8 images, an 8-dim float32 state, a prompt) alternately
// straight to the server and through `demian serve`'s proxy, so both see the same machine
// load. Reports p50/p99 of each and of the difference per percentile, for the proxy in mode
// off (a pure relay) and in mode async after the annotation is in (every request re-encodes the
// prompt). Prints one JSON object per mode on stdout.
//
//   serve_bench [--requests 1000] [--warmup 50] [--threads 2]
#include <algorithm>
#include <chrono>
#include <cstdio>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/log.h"
#include "testing/fake_policy_server.h"
#include "serve/instructor_factory.h"
#include "serve/openpi_client.h"
#include "serve/proxy.h"

namespace {

using namespace demian::serve;
using Clock = std::chrono::steady_clock;

double Pct(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[static_cast<size_t>(q * (v.size() - 1) + 0.5)];
}

int Run(int requests, int warmup, int threads, InjectionMode mode) {
  auto fake = FakePolicyServer::Start({});
  if (!fake.ok()) return std::fprintf(stderr, "%s\n", fake.status().ToString().c_str()), 1;
  ProxyOptions po;
  po.upstream = (*fake)->url();
  po.listen_port = 0;
  po.threads = threads;
  po.episode.mode = mode;
  po.episode.replan_steps = 8;
  std::unique_ptr<InstructionSource> source;
  if (mode != InjectionMode::kOff) {
    source = std::move(MakeInstructionSource("text:The gripper moves down and closes on the cube.", {})).value();
  }
  auto proxy = Proxy::Start(po, std::move(source));
  if (!proxy.ok()) return std::fprintf(stderr, "%s\n", proxy.status().ToString().c_str()), 1;
  auto direct = OpenpiClient::Connect((*fake)->url());
  auto via = OpenpiClient::Connect("ws://127.0.0.1:" + std::to_string((*proxy)->port()));
  if (!direct.ok() || !via.ok()) return std::fprintf(stderr, "connect failed\n"), 1;
  std::string obs = MakeObservation("pick up the red cube and place it in the bowl", 3, 224, 8, 1);
  std::vector<double> d_ms, p_ms;
  for (int i = 0; i < warmup + requests; ++i) {
    auto t0 = Clock::now();
    if (!(*direct)->Infer(obs).ok()) return 1;
    auto t1 = Clock::now();
    if (!(*via)->Infer(obs).ok()) return 1;
    auto t2 = Clock::now();
    if (i < warmup) continue;
    d_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    p_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
  }
  (*via)->Close();
  auto summary = (*proxy)->Summary();
  (*proxy)->Stop();
  nlohmann::json j = {
      {"mode", ToString(mode)},
      {"requests", requests},
      {"request_bytes", obs.size()},
      {"direct_ms", {{"p50", Pct(d_ms, 0.5)}, {"p99", Pct(d_ms, 0.99)}}},
      {"proxy_ms", {{"p50", Pct(p_ms, 0.5)}, {"p99", Pct(p_ms, 0.99)}}},
      {"added_ms", {{"p50", Pct(p_ms, 0.5) - Pct(d_ms, 0.5)}, {"p99", Pct(p_ms, 0.99) - Pct(d_ms, 0.99)}}},
      {"proxy_internal_overhead_ms", summary["overhead_ms"]},
  };
  std::printf("%s\n", j.dump().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Latency the demian serve proxy adds over a direct openpi connection (loopback)."};
  int requests = 1000, warmup = 50, threads = 2;
  app.add_option("--requests", requests)->capture_default_str();
  app.add_option("--warmup", warmup)->capture_default_str();
  app.add_option("--threads", threads, "proxy network threads")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  demian::InitLogging();  // logs to stderr; stdout carries only the results
  if (int rc = Run(requests, warmup, threads, InjectionMode::kOff)) return rc;
  return Run(requests, warmup, threads, InjectionMode::kAsync);
}
