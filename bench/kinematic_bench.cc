// kinematic_bench — `demian annotate --backend kinematic` end to end at corpus scale.
//
// Generates, for each --segments level, a LeRobot v3.0 dataset with no video (state/action only,
// robot_type so100: 5 joints + a gripper at state index 5), one segment per episode
// (--strategy episode), --frames frames per episode, --episodes-per-file episodes per data file
// (v3.0 packs many episodes into one parquet file). Then runs the demian binary on it as a user
// would (a fresh store) and reports, from wait4()'s rusage of that process:
//   annotations/s   annotation rows written (ok, or unavailable: the kinematic backend cannot
//                   describe a scene without frames) / wall seconds of the whole run (open,
//                   segment, annotate, store)
//   CPU             user+sys seconds of the run, and CPU per annotation
//   peak RSS        ru_maxrss of the run
// Output: a table on stdout and one JSON line per level (prefix "json: "). The datasets are
// generated with DuckDB in --work (default: a temporary directory, removed at the end).
//
// Usage: kinematic_bench [--segments 1000,10000,50000,100000] [--frames 60]
//                        [--episodes-per-file 10000] [--demian PATH] [--work DIR] [--keep]
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "measured_run.h"
#include "sql/duck.h"

namespace {

namespace fs = std::filesystem;
using demian::bench::MeasuredRun;
using demian::bench::RunMeasured;
using nlohmann::json;

const char* kTasks[] = {"pick up the red cube", "push the button", "open the drawer", "stack the blocks"};

// Writes a v3.0 dataset of `episodes` episodes of `frames` frames at 30 fps into `root`.
bool WriteDataset(const fs::path& root, int64_t episodes, int64_t frames, int64_t per_file) {
  fs::create_directories(root / "meta/episodes/chunk-000");
  fs::create_directories(root / "data/chunk-000");
  const int64_t files = (episodes + per_file - 1) / per_file;
  json info = {{"codebase_version", "v3.0"},
               {"robot_type", "so100"},
               {"total_episodes", episodes},
               {"total_frames", episodes * frames},
               {"total_tasks", 4},
               {"chunks_size", 1000},
               {"data_files_size_in_mb", 100},
               {"fps", 30},
               {"data_path", "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"},
               {"video_path", nullptr},
               {"features",
                {{"observation.state",
                  {{"dtype", "float32"},
                   {"shape", {6}},
                   {"names", {"shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"}}}},
                 {"action",
                  {{"dtype", "float32"},
                   {"shape", {6}},
                   {"names", {"shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"}}}},
                 {"timestamp", {{"dtype", "float32"}, {"shape", {1}}, {"names", nullptr}}},
                 {"frame_index", {{"dtype", "int64"}, {"shape", {1}}, {"names", nullptr}}},
                 {"episode_index", {{"dtype", "int64"}, {"shape", {1}}, {"names", nullptr}}},
                 {"index", {{"dtype", "int64"}, {"shape", {1}}, {"names", nullptr}}},
                 {"task_index", {{"dtype", "int64"}, {"shape", {1}}, {"names", nullptr}}}}}};
  std::ofstream(root / "meta/info.json") << info.dump(2);
  auto con = demian::sql::Connection::Open("");
  if (!con.ok()) return false;
  auto q = [](const fs::path& p) { return demian::sql::Quote(p.string()); };
  std::string tasks = "SELECT * FROM (VALUES ";
  for (int i = 0; i < 4; ++i)
    tasks += std::string(i ? ", " : "") + "(" + std::to_string(i) + "::BIGINT, '" + kTasks[i] + "')";
  tasks += ") t(task_index, task)";
  std::string fr = std::to_string(frames);
  // Episode e, frame i: a reach (joints sweep), the gripper closes half way, a lift.
  for (int64_t f = 0; f < files; ++f) {
    int64_t e0 = f * per_file, e1 = std::min(episodes, e0 + per_file);
    std::string s = "COPY (SELECT [ (0.3 * sin(e * 0.7) + 0.5 * i / " + fr + ")::FLOAT, (-0.4 + 0.6 * i / " + fr +
                    ")::FLOAT, (0.8 - 0.5 * i / " + fr +
                    ")::FLOAT, (0.1 * cos(i * 0.2))::FLOAT, (0.05 * e % 3)::FLOAT, "
                    "(CASE WHEN i < " +
                    fr +
                    " / 2 THEN 90 ELSE 10 END)::FLOAT] AS \"observation.state\", "
                    "[ (0.5 / " +
                    fr + ")::FLOAT, (0.6 / " + fr + ")::FLOAT, (-0.5 / " + fr +
                    ")::FLOAT, 0::FLOAT, 0::FLOAT, "
                    "(CASE WHEN i < " +
                    fr +
                    " / 2 THEN 90 ELSE 10 END)::FLOAT] AS action, "
                    "(i / 30.0)::FLOAT AS timestamp, i AS frame_index, e AS episode_index, e * " +
                    fr +
                    " + i AS \"index\", "
                    "e % 4 AS task_index FROM range(" +
                    std::to_string(e0) + ", " + std::to_string(e1) + ") a(e), range(" + fr +
                    ") b(i) ORDER BY e, i) TO " +
                    q(root / "data/chunk-000" /
                      ("file-" + std::string(3 - std::min<size_t>(3, std::to_string(f).size()), '0') +
                       std::to_string(f) + ".parquet")) +
                    " (FORMAT parquet)";
    if (auto st = con->Execute(s); !st.ok()) {
      std::cerr << st.ToString() << "\n";
      return false;
    }
  }
  std::string eps = "COPY (SELECT e AS episode_index, [CASE e % 4 WHEN 0 THEN '" + std::string(kTasks[0]) +
                    "' WHEN 1 THEN '" + kTasks[1] + "' WHEN 2 THEN '" + kTasks[2] + "' ELSE '" + kTasks[3] +
                    "' END] AS tasks, " + fr + "::BIGINT AS length, e * " + fr + " AS dataset_from_index, (e + 1) * " +
                    fr + " AS dataset_to_index, 0::BIGINT AS \"data/chunk_index\", (e // " + std::to_string(per_file) +
                    ")::BIGINT AS \"data/file_index\" FROM range(" + std::to_string(episodes) + ") a(e)) TO " +
                    q(root / "meta/episodes/chunk-000/file-000.parquet") + " (FORMAT parquet); COPY (" + tasks +
                    ") TO " + q(root / "meta/tasks.parquet") + " (FORMAT parquet)";
  if (auto st = con->Execute(eps); !st.ok()) {
    std::cerr << st.ToString() << "\n";
    return false;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  std::string levels = "1000,10000,50000,100000";
  int64_t frames = 60, per_file = 10000;
  std::string demian = (fs::path(argv[0]).parent_path() / "demian").string();
  std::string work;
  bool keep = false;
  CLI::App app{"demian annotate --backend kinematic on generated v3.0 datasets of growing size"};
  app.add_option("--segments", levels, "comma-separated dataset sizes (episodes = segments)");
  app.add_option("--frames", frames, "frames per episode");
  app.add_option("--episodes-per-file", per_file, "episodes per data parquet file");
  app.add_option("--demian", demian, "demian binary");
  app.add_option("--work", work, "directory for the datasets and stores (default: a temporary one)");
  app.add_flag("--keep", keep, "keep the work directory");
  CLI11_PARSE(app, argc, argv);

  bool temp = work.empty();
  if (temp) {
    char tmpl[] = "/tmp/kinematic_bench.XXXXXX";
    if (!mkdtemp(tmpl)) return 1;
    work = tmpl;
  }
  std::vector<int64_t> sizes;
  std::stringstream ss(levels);
  for (std::string t; std::getline(ss, t, ',');) sizes.push_back(std::atoll(t.c_str()));

  std::printf("%-10s %12s %10s %10s %14s %12s %10s\n", "segments", "annotations", "wall s", "CPU s", "annotations/s",
              "CPU us/ann", "peak RSS");
  int rc = 0;
  for (int64_t n : sizes) {
    fs::path ds = fs::path(work) / ("ds-" + std::to_string(n));
    if (!fs::exists(ds / "meta/info.json") && !WriteDataset(ds, n, frames, per_file)) {
      std::cerr << "kinematic_bench: could not write " << ds << "\n";
      return 1;
    }
    fs::path store = fs::path(work) / ("store-" + std::to_string(n) + ".duckdb");
    fs::remove(store);
    fs::remove(store.string() + ".wal");
    auto r = RunMeasured({demian, "annotate", ds.string(), "--store", store.string(), "--backend", "kinematic",
                          "--strategy", "episode", "-q"},
                         fs::path(work) / "summary.json");
    if (r.exit_code != 0) {
      std::cerr << "kinematic_bench: demian exited with " << r.exit_code << "\n" << r.out << "\n";
      rc = 1;
      continue;
    }
    json summary;  // the summary is the last line of stdout that is a JSON object
    std::stringstream lines(r.out);
    for (std::string l; std::getline(lines, l);)
      if (!l.empty() && l[0] == '{') summary = json::parse(l, nullptr, false);
    // Every decided annotation is a row (ok, or unavailable: the kinematic backend has no scene).
    int64_t ok = summary.is_object() ? summary.value("calls", int64_t{0}) : 0;
    int64_t ok_only = summary.is_object() ? summary.value("ok", int64_t{0}) : 0;
    std::printf("%-10lld %12lld %10.2f %10.2f %14.0f %12.1f %7.1f MB\n", static_cast<long long>(n),
                static_cast<long long>(ok), r.wall, r.cpu, ok / r.wall, r.cpu / std::max<int64_t>(ok, 1) * 1e6,
                r.max_rss_kb / 1024.0);
    json line = {{"segments", n},
                 {"annotations", ok},
                 {"wall_s", r.wall},
                 {"cpu_s", r.cpu},
                 {"annotations_per_s", ok / r.wall},
                 {"cpu_us_per_annotation", r.cpu / std::max<int64_t>(ok, 1) * 1e6},
                 {"peak_rss_mb", r.max_rss_kb / 1024.0},
                 {"frames_per_episode", frames},
                 {"ok", ok_only}};
    std::cout << "json: " << line.dump() << std::endl;
    fs::remove(store);
    fs::remove(store.string() + ".wal");
  }
  if (temp && !keep) fs::remove_all(work);
  return rc;
}
