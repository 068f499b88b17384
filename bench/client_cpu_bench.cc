// client_cpu_bench — where the CPU of `demian annotate --backend openai` goes, per call, and how
// it compares with the Python reference client (bench/reference_client.py: PyAV + PIL + threads).
//
// Part 1 (per-stage breakdown): makes a 60-episode copy of the gr00t fixture (LeRobot v2.0, 256x256
// H.264 videos; the 5 episodes repeated with fresh episode indices, videos hard- or sym-linked),
// starts tools/fake_vlm_server (answers at once, 2 threads) and runs `demian annotate --backend
// openai --concurrency 64` on it: 240 per-aspect calls of 10 frames each. The job's summary
// (cpu_seconds, common/cpu_stages.h) gives user+sys CPU per stage; printed in us per call:
// dataset, decode (with loading FFmpeg's libraries, also printed on its own), encode, request
// (prompt, base64, body), http (libcurl's I/O thread), validate, record (reply -> rows), store,
// other (start-up, DuckDB's threads, the rest). The target of issue #11 is client CPU per call
// excluding decode and encode <= 2 ms. A second run of the first segment only (--limit 1, 4
// calls) gives each stage's fixed cost per process, and the difference the marginal cost per
// call; both are printed beside the per-call average.
//
// Part 2 (reference comparison): the 20 calls of the gr00t fixture itself, demian vs the
// reference client, against the same fake server, each run --repeat times; the CPU of each
// whole process (wait4 rusage, start-up included) is reported as the median. The target is
// demian <= reference / 1.2. Skipped with a note when /usr/bin/python3 lacks av or PIL.
//
// Usage: client_cpu_bench [--fixture DIR] [--copies 12] [--repeat 3] [--demian PATH]
//                         [--server PATH] [--reference bench/reference_client.py] [--work DIR]
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "common/paths.h"
#include "measured_run.h"
#include "sql/duck.h"

namespace {

namespace fs = std::filesystem;
using demian::bench::MeasuredRun;
using demian::bench::RunMeasured;
using nlohmann::json;

json LastJson(const std::string& out) {
  json j;
  std::stringstream lines(out);
  for (std::string l; std::getline(lines, l);)
    if (!l.empty() && l[0] == '{') j = json::parse(l, nullptr, false);
  return j;
}

struct Server {
  pid_t pid = -1;
  int port = 0;
  ~Server() {
    if (pid > 0) {
      kill(pid, SIGTERM);
      waitpid(pid, nullptr, 0);
    }
  }
  bool Start(const std::string& path) {
    int out[2];
    if (pipe(out) != 0) return false;
    pid = fork();
    if (pid == 0) {
      dup2(out[1], 1);
      close(out[0]);
      close(out[1]);
      execl(path.c_str(), path.c_str(), "--port", "0", "--threads", "2", "--report-cached",
            static_cast<char*>(nullptr));
      _exit(127);
    }
    close(out[1]);
    std::string line;
    char ch;
    while (read(out[0], &ch, 1) == 1 && ch != '\n') line += ch;
    close(out[0]);
    port = std::atoi(line.c_str());
    return port > 0;
  }
  std::string endpoint() const { return "http://127.0.0.1:" + std::to_string(port) + "/v1"; }
};

// A LeRobot v2.0 dataset of `copies` x the fixture's episodes (episode k is the fixture's k % n).
bool MakeCopies(const fs::path& fixture, const fs::path& out, int copies) {
  std::vector<json> eps;
  std::ifstream in(fixture / "meta/episodes.jsonl");
  for (std::string l; std::getline(in, l);)
    if (!l.empty()) eps.push_back(json::parse(l));
  if (eps.empty()) return false;
  json info = json::parse(std::ifstream(fixture / "meta/info.json"));
  const std::string cam_dir = "videos/chunk-000/observation.images.ego_view";
  fs::create_directories(out / "meta");
  fs::create_directories(out / "data/chunk-000");
  fs::create_directories(out / cam_dir);
  for (const char* f : {"tasks.jsonl", "modality.json", "stats.json"})
    if (fs::exists(fixture / "meta" / f))
      fs::copy_file(fixture / "meta" / f, out / "meta" / f, fs::copy_options::overwrite_existing);
  const int n = static_cast<int>(eps.size()) * copies;
  info["total_episodes"] = n;
  info["total_videos"] = n;
  int64_t frames = 0;
  std::ofstream episodes(out / "meta/episodes.jsonl");
  auto con = demian::sql::Connection::Open("");
  if (!con.ok()) return false;
  char name[64];
  for (int k = 0; k < n; ++k) {
    json e = eps[static_cast<size_t>(k) % eps.size()];
    const int src = e["episode_index"].get<int>();
    e["episode_index"] = k;
    frames += e["length"].get<int64_t>();
    episodes << e.dump() << "\n";
    std::snprintf(name, sizeof name, "episode_%06d", src);
    const std::string from = name;
    std::snprintf(name, sizeof name, "episode_%06d", k);
    const std::string to = name;
    auto s =
        con->Execute("COPY (SELECT * REPLACE (" + std::to_string(k) + "::BIGINT AS episode_index) FROM read_parquet(" +
                     demian::sql::Quote((fixture / "data/chunk-000" / (from + ".parquet")).string()) + ")) TO " +
                     demian::sql::Quote((out / "data/chunk-000" / (to + ".parquet")).string()) + " (FORMAT parquet)");
    if (!s.ok()) {
      std::cerr << s.ToString() << "\n";
      return false;
    }
    std::error_code ec;
    fs::create_symlink(fs::absolute(fixture / cam_dir / (from + ".mp4")), out / cam_dir / (to + ".mp4"), ec);
    if (ec) return false;
  }
  info["total_frames"] = frames;
  std::ofstream(out / "meta/info.json") << info.dump(2);
  return true;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  const fs::path here = fs::path(argv[0]).parent_path();
  const fs::path source = demian::DataDir();  // the source tree (DEMIAN_DATA_DIR overrides)
  std::string fixture = (source / "../shared/fixtures/lerobot/gr00t_pick_v20").lexically_normal().string();
  std::string demian = (here / "demian").string(), server_path = (here / "fake_vlm_server").string();
  std::string reference = (source / "bench/reference_client.py").string();
  std::string work;
  int copies = 12, repeat = 3, concurrency = 64;
  CLI::App app{"client CPU per openai call by stage, and demian vs the Python reference client"};
  app.add_option("--fixture", fixture, "the gr00t fixture (LeRobot v2.0 with 256x256 videos)");
  app.add_option("--copies", copies, "copies of the fixture's 5 episodes in part 1 (12 -> 240 calls)");
  app.add_option("--repeat", repeat, "runs per client in part 2 (the median CPU is reported)");
  app.add_option("--concurrency", concurrency, "requests in flight");
  app.add_option("--demian", demian, "demian binary");
  app.add_option("--server", server_path, "fake_vlm_server binary");
  app.add_option("--reference", reference, "the reference client script");
  app.add_option("--work", work, "work directory (default: a temporary one, removed)");
  CLI11_PARSE(app, argc, argv);
  if (!fs::exists(fs::path(fixture) / "meta/info.json")) {
    std::cout << "client_cpu_bench: skipped, no fixture at " << fixture << "\n";
    return 0;
  }
  const bool temp = work.empty();
  if (temp) {
    char tmpl[] = "/tmp/client_cpu_bench.XXXXXX";
    if (!mkdtemp(tmpl)) return 1;
    work = tmpl;
  }
  const fs::path w = work;
  const fs::path copy = w / "gr00t_x";
  if (!fs::exists(copy / "meta/info.json") && !MakeCopies(fixture, copy, copies)) {
    std::cerr << "client_cpu_bench: could not make the copied dataset in " << copy << "\n";
    return 1;
  }

  auto annotate = [&](const std::string& ds, const Server& server, const std::string& label,
                      std::vector<std::string> extra = {}) {
    fs::path store = w / (label + ".duckdb");
    fs::remove(store);
    fs::remove(store.string() + ".wal");
    std::vector<std::string> argv = {demian, "annotate", ds, "--store", store.string(), "--backend", "openai",
                                     "--endpoint", server.endpoint(), "--model", "bench", "--concurrency",
                                     std::to_string(concurrency), "-q"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    return RunMeasured(argv, w / (label + ".out"), /*quiet=*/true);
  };

  // --- part 1 ---
  // The whole run (240 calls) and a run of its first segment only (4 calls), each --repeat
  // times (medians per stage): the one-segment run is the process's fixed cost (loading the
  // shared libraries, opening and closing DuckDB twice, the decoder's first use), and
  // (whole - one segment) / (calls - 4) the marginal cost of a call.
  {
    Server server;
    if (!server.Start(server_path)) {
      std::cerr << "client_cpu_bench: could not start " << server_path << "\n";
      return 1;
    }
    const std::vector<const char*> stages = {"dataset", "decode", "encode", "request", "http",
                                             "validate", "record", "store", "other"};
    struct Runs {
      double calls = 0;
      std::vector<double> cpu, wall;
      std::map<std::string, std::vector<double>> stage;  // seconds per run
      std::vector<double> ffmpeg_load;                    // seconds per run (inside decode)
      double Stage(const std::string& k) const { return Median(stage.at(k)); }
    };
    auto measure = [&](const std::string& label, std::vector<std::string> extra) -> std::optional<Runs> {
      Runs runs;
      for (int i = 0; i < repeat; ++i) {
        MeasuredRun p = annotate(copy.string(), server, label, extra);
        json s = LastJson(p.out);
        if (p.exit_code != 0 || !s.is_object() || !s.contains("cpu_seconds")) {
          std::cerr << "client_cpu_bench: demian annotate failed (exit " << p.exit_code << ")\n" << p.out << "\n";
          return std::nullopt;
        }
        runs.calls = static_cast<double>(std::max<int64_t>(1, s.value("calls", int64_t{0})));
        runs.cpu.push_back(p.cpu);
        runs.wall.push_back(p.wall);
        for (const char* k : stages) runs.stage[k].push_back(s["cpu_seconds"].value(k, 0.0));
        runs.ffmpeg_load.push_back(s.value("ffmpeg_load_cpu_seconds", 0.0));
      }
      return runs;
    };
    auto whole = measure("part1", {});
    auto one = measure("part1-one", {"--limit", "1"});
    if (!whole || !one) return 1;
    const double calls = whole->calls, extra_calls = std::max(1.0, whole->calls - one->calls);
    std::printf("part 1: %s, %.0f calls, concurrency %d, fake server at 0 ms, median of %d runs; process CPU "
                "%.2f s (wall %.2f s)\n",
                copy.c_str(), calls, concurrency, repeat, Median(whole->cpu), Median(whole->wall));
    std::printf("%-10s %14s %16s %18s\n", "stage", "us/call (all)", "fixed ms/process", "marginal us/call");
    json line = {{"calls", calls}, {"process_cpu_s", Median(whole->cpu)}, {"wall_s", Median(whole->wall)},
                 {"one_segment_calls", one->calls}};
    double excl = 0, excl_fixed = 0, excl_marginal = 0;
    for (const char* k : stages) {
      const double all_us = whole->Stage(k) / calls * 1e6;
      const double fixed_ms = one->Stage(k) * 1e3;
      const double marginal_us = (whole->Stage(k) - one->Stage(k)) / extra_calls * 1e6;
      std::printf("%-10s %14.0f %16.1f %18.0f\n", k, all_us, fixed_ms, marginal_us);
      line[std::string(k) + "_us_per_call"] = all_us;
      line[std::string(k) + "_fixed_ms"] = fixed_ms;
      line[std::string(k) + "_marginal_us_per_call"] = marginal_us;
      if (std::string(k) != "decode" && std::string(k) != "encode") {
        excl += all_us;
        excl_fixed += fixed_ms;
        excl_marginal += marginal_us;
      }
    }
    // The job's totals are measured inside the process just before it returns; the process
    // total (wait4) also covers exit. Excluding decode and encode:
    std::printf("%-10s %14.0f %16.1f %18.0f   (all stages but decode and encode; target <= 2000 us/call)\n",
                "client", excl, excl_fixed, excl_marginal);
    line["client_excl_decode_encode_us_per_call"] = excl;
    line["client_excl_decode_encode_fixed_ms"] = excl_fixed;
    line["client_excl_decode_encode_marginal_us_per_call"] = excl_marginal;
    // Loading FFmpeg's libraries is charged to decode (only decoding needs them); before the
    // sixth session it was start-up (`other`). Both readings, so the tables stay comparable.
    const double load_ms = Median(whole->ffmpeg_load) * 1e3;
    std::printf("%-10s %14.0f %16.1f %18s   (client with FFmpeg's load, %.1f ms of decode, counted as start-up)\n",
                "client+ld", excl + load_ms * 1e3 / calls, excl_fixed + load_ms, "", load_ms);
    line["ffmpeg_load_ms"] = load_ms;
    line["client_with_ffmpeg_load_us_per_call"] = excl + load_ms * 1e3 / calls;
    std::cout << "json: " << line.dump() << std::endl;
  }

  // --- part 2 ---
  MeasuredRun probe = RunMeasured({"/usr/bin/python3", "-c", "import av, PIL"}, w / "probe.out", /*quiet=*/true);
  if (probe.exit_code != 0) {
    std::cout << "part 2: skipped (/usr/bin/python3 lacks av or PIL: apt-get install python3-av python3-pil)\n";
  } else {
    Server server;
    if (!server.Start(server_path)) return 1;
    std::vector<double> d_cpu, r_cpu;
    int d_calls = 0, r_calls = 0, r_ok = 0;
    for (int i = 0; i < repeat; ++i) {
      MeasuredRun d = annotate(fixture, server, "part2");
      json ds = LastJson(d.out);
      if (d.exit_code != 0 || !ds.is_object()) {
        std::cerr << "client_cpu_bench: demian annotate on the fixture failed\n";
        return 1;
      }
      d_calls = ds.value("calls", 0);
      d_cpu.push_back(d.cpu);
      MeasuredRun r = RunMeasured({"/usr/bin/python3", reference, fixture, "--endpoint", server.endpoint(),
                                   "--concurrency", std::to_string(concurrency)},
                                  w / "reference.out", /*quiet=*/true);
      json rs = LastJson(r.out);
      if (r.exit_code != 0 || !rs.is_object()) {
        std::cerr << "client_cpu_bench: the reference client failed\n" << r.out << "\n";
        return 1;
      }
      r_calls = rs.value("calls", 0);
      r_ok = rs.value("ok", 0);
      r_cpu.push_back(r.cpu);
    }
    const double d = Median(d_cpu), r = Median(r_cpu);
    std::printf("part 2: %s, same fake server, median of %d runs (whole processes)\n", fixture.c_str(), repeat);
    std::printf("  demian     %d calls  %.3f s CPU  %.1f ms/call\n", d_calls, d, d / std::max(1, d_calls) * 1e3);
    std::printf("  reference  %d calls (%d ok)  %.3f s CPU  %.1f ms/call\n", r_calls, r_ok, r,
                r / std::max(1, r_calls) * 1e3);
    std::printf("  demian / reference = %.2f (target <= %.2f)\n", d / r, 1 / 1.2);
    json line = {{"demian_cpu_s", d},       {"reference_cpu_s", r},       {"ratio", d / r},
                 {"demian_calls", d_calls}, {"reference_calls", r_calls}, {"demian_runs", d_cpu},
                 {"reference_runs", r_cpu}};
    std::cout << "json: " << line.dump() << std::endl;
  }
  if (temp) fs::remove_all(w);
  return 0;
}
