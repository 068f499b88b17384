// demian eval — closed-loop evaluation of an openpi policy on the sample suite (rollout/harness.h).
#include <signal.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>

#include "cli/command.h"
#include "rollout/harness.h"
#include "sample/tasks.h"

namespace {

using namespace demian;

std::atomic<bool> g_stop{false};  // lock-free: safe to set from a signal handler
extern "C" void OnStopSignal(int) { g_stop = true; }

int RunEval(int argc, char** argv) {
  CLI::App app{"Closed-loop evaluation on the sample world: render, send openpi observations to --policy,\n"
               "execute the returned action chunks, score each episode with the task's success predicate.\n"
               "Writes per-episode results (CSV for demian rewards/report) and a JSONL log; prints a summary.",
               "demian eval"};
  rollout::EvalOptions o;
  std::string size = "128x128", phases_out;
  double timeout_s = 60;
  app.add_option("--policy", o.policy, "openpi policy server (or demian serve), ws://HOST:PORT");
  app.add_option("--suite", o.suite, "task suite: built-in name or file")->capture_default_str();
  app.add_option("--tasks", o.tasks, "task names or texts, comma-separated (default: every task of the condition's kind)")
      ->delimiter(',');
  app.add_option("--seeds", o.seeds, "layout seeds per task (default: the suite's, 5)");
  app.add_option("--first-seed", o.first_seed,
                 "first layout seed (seeds FIRST .. FIRST+SEEDS-1; e.g. held-out seeds for a reward table)")
      ->check(CLI::Range(0, 1 << 30));
  app.add_option("--episodes", o.episodes, "episodes per seed (default: the suite's, 20)");
  app.add_flag("--training-layouts", o.training_layouts,
               "diagnostic: lay out seed S episode e of the k-th of K --tasks as episode e*K+k of\n"
               "`demian sample --seed S --tasks (same list)` (the demonstrations' layouts, not the test layouts)");
  app.add_option("--condition", o.condition,
                 "baseline | fixed:ASPECT | random | instructor | fix | dynamic | dynamic-instructor (composite);\n"
                 "several comma-separated run in one go (e.g. baseline,fixed:physical_motion,...)")
      ->capture_default_str();
  app.add_option("--label", o.label, "policy label of composite conditions (results condition LABEL-MODE)")
      ->capture_default_str();
  app.add_option("--out", o.out, "results CSV (the JSONL log goes beside it)");
  app.add_flag("--append", o.append, "keep the rows already in --out (other conditions, e.g. an instructor run)");
  app.add_option("--record", o.record_dir, "write an mp4 + sidecar per episode and index.html into this directory");
  app.add_option("--jobs", o.jobs, "parallel episodes (default: the core count)");
  app.add_flag("--privileged", o.privileged, "send observation/privileged (object positions; the scripted expert needs it)");
  app.add_option("--size", size, "camera image size WxH (both cameras)")->capture_default_str();
  app.add_option("--replan-steps", o.replan_steps, "actions executed per reply")->capture_default_str();
  app.add_option("--step-limit", o.step_limit, "control steps per episode (default: each task's, 400)");
  app.add_option("--timeout", timeout_s, "seconds to wait for one reply before failing the attempt")->capture_default_str();
  app.add_option("--attention-at", o.attention_at,
                 "ask the policy for the action expert's attention over the prefix tokens at the first request at "
                 "or after this control step of each episode (demian policy answers; written to OUT.attention.json)")
      ->check(CLI::Range(0, 100000));
  app.add_option("--retries", o.retries, "retries of an episode whose policy connection failed")->capture_default_str();
  app.add_option("--write-phases", phases_out, "write the suite's composite phases (for demian serve --phases) and exit");
  DEMIAN_PARSE(app, argc, argv);

  if (!phases_out.empty()) {
    auto suite = sample::LoadTaskSuite(o.suite);
    if (!suite.ok()) return cli::Fail("eval", suite.status());
    std::ofstream f(phases_out, std::ios::trunc);
    f << suite->PhasesJson().dump(2) << "\n";
    if (!f) return cli::Fail("eval", Status::Io(phases_out + ": cannot write"));
    std::printf("%s\n", phases_out.c_str());
    return 0;
  }
  int w = 0, h = 0;
  char tail = 0;
  if (std::sscanf(size.c_str(), "%dx%d%c", &w, &h, &tail) != 2)
    return cli::Fail("eval", Status::InvalidArgument("--size '" + size + "' is not WxH"));
  o.width = w;
  o.height = h;
  if (timeout_s <= 0) return cli::Fail("eval", Status::InvalidArgument("--timeout must be positive"));
  o.timeout = std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));
  if (o.policy.empty() || o.out.empty())
    return cli::Fail("eval", Status::InvalidArgument("--policy and --out are required"));

  // Ctrl-C / SIGTERM: a handler raises the stop flag (whichever thread the signal lands on:
  // libraries may start threads before main, so blocking the signal is not enough); a watcher
  // thread says so once, and the harness then writes what is done.
  struct sigaction action {};
  action.sa_handler = OnStopSignal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  std::atomic<bool>& stop = g_stop;
  std::atomic<bool> finished{false};
  std::thread waiter([&] {
    while (!finished) {
      if (stop) {
        std::fprintf(stderr, "demian eval: interrupted; writing the finished episodes\n");
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  });
  o.stop = &stop;
  auto summary = rollout::RunEvaluation(o);
  finished = true;
  waiter.join();
  if (!summary.ok()) return cli::Fail("eval", summary.status());
  std::printf("%s\n", summary->ToJson().dump(2).c_str());
  for (const auto& [condition, tasks] : summary->per_condition.items())
    for (const auto& [task, t] : tasks.items())
      std::fprintf(stderr, "demian eval: %-20s %5.1f%%  %d/%d  %s\n", condition.c_str(), 100.0 * t["sr"].get<double>(),
                   t["successes"].get<int>(), t["trials"].get<int>(), task.c_str());
  return summary->interrupted ? 1 : 0;
}

}  // namespace

DEMIAN_COMMAND("eval", "closed-loop evaluation of an openpi policy on the sample suite", RunEval);
