// demian sample — writes DeMiAn's own small LeRobot v3.0 dataset (see sample/sample.h).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <string>

#include "cli/command.h"
#include "sample/molmobot.h"
#include "sample/sample.h"

namespace {

int RunSample(int argc, char** argv) {
  CLI::App app{"Write a small LeRobot v3.0 dataset of scripted gripper episodes of the sample suite's tasks\n"
               "(pick and place a red or blue cube on a green or yellow pad, open or close a drawer, press a\n"
               "button), rendered with MuJoCo from two cameras.\n"
               "Prints the dataset path on stdout.",
               "demian sample"};
  demian::sample::SampleOptions o;
  std::string size = "128x128";
  app.add_option("--out", o.out, "Directory to write the dataset into")->required();
  app.add_option("--episodes", o.episodes, "Number of episodes (episode i does task i mod the number of tasks)")
      ->check(CLI::Range(1, 5000));
  app.add_option("--suite", o.suite, "Task suite: built-in name or suite file (default sample: suites/sample.json)");
  app.add_option("--tasks", o.tasks, "Atomic tasks to demonstrate, by name or text (default: every atomic task)")
      ->delimiter(',');
  app.add_option("--seed", o.seed, "Layout seed; the same seed gives the same numbers");
  app.add_option("--size", size, "Camera image size WxH (even numbers)");
  app.add_option("--fps", o.fps, "Frames per second")->check(CLI::Range(5, 60));
  app.add_option("--noise", o.noise,
                 "Noise-injected demonstrations (DART): perturb the executed target by this many metres (std)\n"
                 "while recording the expert's command; default 0");
  app.add_flag("--force", o.force, "Replace a dataset already in --out");
  std::string format = "lerobot";
  app.add_option("--format", format,
                 "lerobot (default) or molmobot: a MolmoBot trajectories .h5 + mp4s as the authors lay them out "
                 "(--episodes trajectories, default 2; --size default 64x48; see docs/molmobot.md)")
      ->check(CLI::IsMember({"lerobot", "molmobot"}));
  DEMIAN_PARSE(app, argc, argv);

  int w = 0, h = 0;
  char tail = 0;
  if (std::sscanf(size.c_str(), "%dx%d%c", &w, &h, &tail) != 2) {
    return demian::cli::Fail("sample", demian::Status::InvalidArgument("--size '" + size + "' is not WxH"));
  }
  if (format == "molmobot") {
    demian::sample::MolmoBotSampleOptions m;
    m.out = o.out;
    m.force = o.force;
    if (app.count("--episodes")) m.trajectories = o.episodes;
    if (app.count("--size")) {
      m.width = w;
      m.height = h;
    }
    if (app.count("--fps")) m.policy_dt_ms = 1000.0 / o.fps;
    auto written = demian::sample::WriteMolmoBotSample(m);
    if (!written.ok()) return demian::cli::Fail("sample", written.status());
    std::fprintf(stderr, "demian sample: %lld MolmoBot trajectories, %zu mp4 files\n",
                 static_cast<long long>(written->trajectories), written->mp4s.size());
    std::printf("%s\n", written->h5.c_str());
    return 0;
  }
  o.width = w;
  o.height = h;
  auto summary = demian::sample::WriteSampleDataset(o);
  if (!summary.ok()) return demian::cli::Fail("sample", summary.status());
  std::fprintf(stderr, "demian sample: %lld episodes, %lld frames, %zu tasks, cameras %s (%s)\n",
               static_cast<long long>(summary->episodes), static_cast<long long>(summary->frames),
               summary->tasks.size(), (summary->cameras[0] + ", " + summary->cameras[1]).c_str(),
               summary->codec.c_str());
  std::printf("%s\n", summary->root.c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("sample", "write a small scripted LeRobot v3.0 dataset (MuJoCo-rendered)", RunSample);
