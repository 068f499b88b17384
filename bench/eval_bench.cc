// eval_bench: throughput of `demian eval` and where a control step's time goes.
//
// The scripted expert (rollout/reference_policy.h) is served in this process over loopback, so
// the policy's own inference time is nearly zero and "policy" is the protocol round trip
// (msgpack encode of both cameras + websocket + decode). For each camera size the harness runs
// the same episodes (the first --tasks of the sample suite, --episodes each) and the benchmark
// prints one JSON object: episodes per second, control steps per second, and milliseconds per
// control step spent rendering (both cameras, OSMesa), in physics (25 MuJoCo steps of 2 ms plus
// the kinematic assists) and waiting for the policy (per step: one request covers 8 steps).
//
//   eval_bench [--sizes 64,128,224] [--episodes 2] [--jobs 1] [--policy expert|random]
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/log.h"
#include "rollout/harness.h"
#include "rollout/reference_policy.h"
#include "sample/tasks.h"

int main(int argc, char** argv) {
  using namespace demian;
  CLI::App app{"Episodes per second of demian eval; rendering vs physics vs policy time per control step."};
  std::vector<int> sizes = {64, 128};
  int episodes = 2, jobs = 1;
  std::string policy = "expert";
  std::vector<std::string> tasks = {"pick_red_green", "open_drawer", "press_button"};
  app.add_option("--sizes", sizes, "square camera sizes, comma-separated")->delimiter(',')->capture_default_str();
  app.add_option("--episodes", episodes, "episodes per task")->capture_default_str();
  app.add_option("--jobs", jobs, "parallel episodes")->capture_default_str();
  app.add_option("--policy", policy, "expert | random")->check(CLI::IsMember({"expert", "random"}))->capture_default_str();
  app.add_option("--tasks", tasks, "task names")->delimiter(',');
  CLI11_PARSE(app, argc, argv);
  InitLogging();

  auto suite = sample::LoadTaskSuite("sample");
  if (!suite.ok()) return std::fprintf(stderr, "%s\n", suite.status().ToString().c_str()), 1;
  auto server = serve::OpenpiServer::Start(rollout::ReferenceServerOptions("demian-" + policy),
                                           [&](int64_t connection) -> std::unique_ptr<rollout::PolicySession> {
    if (policy == "expert") return rollout::MakeExpertSession(*suite, rollout::ExpertOptions{});
    return rollout::MakeRandomSession(static_cast<uint64_t>(connection), 10);
  });
  if (!server.ok()) return std::fprintf(stderr, "%s\n", server.status().ToString().c_str()), 1;
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("demian_eval_bench_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  for (int size : sizes) {
    rollout::EvalOptions o;
    o.policy = (*server)->url();
    o.out = (dir / ("results_" + std::to_string(size) + ".csv")).string();
    o.tasks = tasks;
    o.seeds = 1;
    o.episodes = episodes;
    o.jobs = jobs;
    o.privileged = true;
    o.width = o.height = size;
    if (policy == "random") o.step_limit = 200;
    auto summary = rollout::RunEvaluation(o);
    if (!summary.ok()) return std::fprintf(stderr, "%s\n", summary.status().ToString().c_str()), 1;
    const auto& t = summary->timing;
    const double steps = std::max<int64_t>(1, t.steps);
    int successes = 0;
    for (const auto& [task, s] : summary->per_task.items()) successes += s["successes"].get<int>();
    nlohmann::ordered_json j = {
        {"policy", policy},
        {"camera", std::to_string(size) + "x" + std::to_string(size)},
        {"jobs", jobs},
        {"episodes", summary->episodes},
        {"successes", successes},
        {"steps", t.steps},
        {"requests", t.requests},
        {"wall_s", summary->wall_s},
        {"episodes_per_s", summary->episodes / summary->wall_s},
        {"steps_per_s", t.steps / summary->wall_s},
        {"ms_per_step", {{"render", 1e3 * t.render_s / steps}, {"physics", 1e3 * t.physics_s / steps},
                         {"policy", 1e3 * t.policy_s / steps}}},
        {"ms_per_request", 1e3 * t.policy_s / std::max<int64_t>(1, t.requests)},
    };
    std::printf("%s\n", j.dump().c_str());
    std::fflush(stdout);
  }
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  return 0;
}
