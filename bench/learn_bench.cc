// learn_bench: the miniature VLA's training throughput, peak memory and policy latency on this
// machine.
//
// Trains the default model (learn/config.h) for --steps steps on --dataset (a `demian mix` or
// `demian sample` output), then loads the checkpoint and times --requests inferences, direct and
// through the openpi server on loopback (128x128 camera images, as `demian eval` sends them).
// Prints one JSON object: load seconds, training samples/s and steps/s, peak RSS (MB), inference
// p50/p99 in ms (direct and over the protocol).
//
//   learn_bench --dataset DIR [--steps 100] [--batch 32] [--threads 2] [--requests 200]
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <thread>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/log.h"
#include "learn/policy.h"
#include "learn/runtime.h"
#include "learn/policy_server.h"
#include "learn/train.h"
#include "serve/openpi_client.h"
#include "serve/openpi_codec.h"

namespace {

using Clock = std::chrono::steady_clock;

double Pct(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[static_cast<size_t>(q * (v.size() - 1) + 0.5)];
}

double PeakRssMb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;
}

}  // namespace

int main(int argc, char** argv) {
  demian::learn::RelaunchWithPassiveOpenMp(argc, argv);  // as demian train/policy do
  demian::InitLogging();
  CLI::App app{"Training throughput, peak RSS and policy latency of the miniature DeMiAn VLA"};
  std::string dataset, out = "/tmp/demian-learn-bench";
  int64_t steps = 100;
  int batch = 32, threads = 2, requests = 200;
  app.add_option("--dataset", dataset, "LeRobot dataset to train on")->required();
  app.add_option("--out", out, "checkpoint directory (replaced)")->capture_default_str();
  app.add_option("--steps", steps)->capture_default_str();
  app.add_option("--batch", batch)->capture_default_str();
  app.add_option("--threads", threads)->capture_default_str();
  app.add_option("--requests", requests)->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  std::filesystem::remove_all(out);

  demian::learn::TrainOptions o;
  o.dataset = dataset;
  o.out = out;
  o.steps = steps;
  o.batch = batch;
  o.threads = threads;
  o.log_every = std::max<int64_t>(1, steps / 4);
  o.checkpoint_every = steps;
  auto t0 = Clock::now();
  auto s = demian::learn::Train(o);
  if (!s.ok()) return std::fprintf(stderr, "%s\n", s.status().ToString().c_str()), 1;
  double total_s = std::chrono::duration<double>(Clock::now() - t0).count();
  double rss_train = PeakRssMb();

  auto policy = demian::learn::Policy::Load(out, {threads, 0});
  if (!policy.ok()) return std::fprintf(stderr, "%s\n", policy.status().ToString().c_str()), 1;
  const std::string frame = demian::serve::MakeObservation("pick up the red cube and place it on the green pad", 2, 128,
                                                           4, 1);
  auto entries = demian::serve::ScanMap(frame);
  demian::learn::Observation obs;
  for (const char* key : {"observation/image", "observation/wrist_image"}) {
    int i = demian::serve::FindKey(frame, *entries, key);
    obs.images.push_back(*demian::serve::ImageFromNdArray(*demian::serve::DecodeNdArray((*entries)[i].value.In(frame))));
  }
  obs.state = {0.3f, 0.0f, 0.2f, 1.0f};
  obs.prompt = "pick up the red cube and place it on the green pad The gripper moves forward and down to the cube.";
  std::vector<double> direct_ms, thread_ms, wire_ms;
  bool ok = true;
  auto direct = [&](std::vector<double>& ms) {
    for (int i = 0; i < requests + 5 && ok; ++i) {
      auto a = Clock::now();
      ok = (*policy)->Infer(obs).ok();
      if (i >= 5) ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - a).count());
    }
  };
  direct(direct_ms);                                       // on the thread that trained
  std::thread([&] { direct(thread_ms); }).join();          // on a fresh thread, as the server does
  if (!ok) return 1;
  demian::learn::PolicyServerOptions so;
  so.port = 0;
  auto server = demian::learn::PolicyServer::Start(**policy, so);
  if (!server.ok()) return 1;
  auto client = demian::serve::OpenpiClient::Connect("ws://127.0.0.1:" + std::to_string((*server)->port()));
  if (!client.ok()) return 1;
  for (int i = 0; i < requests + 5; ++i) {
    auto a = Clock::now();
    if (!(*client)->Infer(frame).ok()) return 1;
    if (i >= 5) wire_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - a).count());
  }
  nlohmann::json j = {{"dataset", dataset},
                      {"frames", s->frames},
                      {"parameters", s->parameters},
                      {"threads", threads},
                      {"batch", batch},
                      {"steps", steps},
                      {"train_samples_per_s", s->samples_per_s},
                      {"train_steps_per_s", s->samples_per_s / batch},
                      {"load_and_train_s", total_s},
                      {"peak_rss_mb_training", rss_train},
                      {"peak_rss_mb", PeakRssMb()},
                      {"infer_ms_p50", Pct(direct_ms, 0.5)},
                      {"infer_ms_p99", Pct(direct_ms, 0.99)},
                      {"infer_fresh_thread_ms_p50", Pct(thread_ms, 0.5)},
                      {"infer_fresh_thread_ms_p99", Pct(thread_ms, 0.99)},
                      {"openpi_roundtrip_ms_p50", Pct(wire_ms, 0.5)},
                      {"openpi_roundtrip_ms_p99", Pct(wire_ms, 0.99)}};
  std::printf("%s\n", j.dump(2).c_str());
  return 0;
}
