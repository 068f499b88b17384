// merge_bench — `demian merge` of N shard stores holding --rows annotation rows in total
// (four aspects per segment, so rows/4 segments), as a sharded run leaves them.
//
// Generates the shard stores in a temporary directory (bulk SQL, not timed), then runs the built
// `demian merge OUT shard-*.duckdb` as a child process and reports its wall time and peak RSS
// (wait4's ru_maxrss), and checks the merged counts. Output: a table on stdout and one JSON line
// (prefix "json: ").
//
// Usage: merge_bench [--rows 1000000] [--stores 8] [--demian build/demian] [--keep DIR]
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "sql/duck.h"
#include "store/store.h"

namespace {

namespace fs = std::filesystem;

// One shard's segments and annotations: segment k of the run goes to shard k % stores.
bool WriteShard(const std::string& path, int shard, int stores, int64_t segments) {
  auto st = demian::store::Store::Open(path);
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.status().ToString().c_str());
    return false;
  }
  auto& con = st->connection();
  const std::string range = "FROM range(" + std::to_string(segments) + ") t(k)";
  const std::string filter = " WHERE k % " + std::to_string(stores) + " = " + std::to_string(shard);
  const std::string where = range + filter;
  std::string sql =
      "INSERT INTO segments SELECT 'seg' || k, 'bench-dataset', '/data/bench', k // 10, (k % 10) * 30, "
      "(k % 10) * 30 + 30, 'pick the cube', 'pick the cube', '', '', 0, 1, 'gripper' " + where + ";"
      "INSERT INTO annotations SELECT 'seg' || k, a.aspect, 'ok', "
      "'The gripper moves forward and closes on the cube.', 'openai', 'bench-vl', 'h-' || a.aspect, 700, 40, 0, "
      "120.0, 1, NULL, NULL, current_timestamp " + range +
      ", (VALUES ('physical_motion'), ('scene_composition'), ('arm_pose'), ('reasoning')) a(aspect)" + filter + ";";
  auto s = con.Execute(sql);
  if (!s.ok()) {
    std::fprintf(stderr, "%s: %s\n", path.c_str(), s.ToString().c_str());
    return false;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Benchmark `demian merge` of N shard stores"};
  int64_t rows = 1'000'000;
  int stores = 8;
  std::string demian = "build/demian", keep;
  app.add_option("--rows", rows, "Annotation rows in all stores together")->check(CLI::Range(int64_t{4}, int64_t{1} << 34));
  app.add_option("--stores", stores, "Shard stores")->check(CLI::Range(1, 4096));
  app.add_option("--demian", demian, "The demian binary");
  app.add_option("--keep", keep, "Work directory to use and keep (default: a temporary one, removed)");
  CLI11_PARSE(app, argc, argv);

  fs::path work = keep.empty() ? fs::temp_directory_path() / ("merge_bench-" + std::to_string(getpid())) : fs::path(keep);
  fs::create_directories(work);
  const int64_t segments = rows / 4;
  std::vector<std::string> args = {demian, "merge", (work / "merged.duckdb").string()};
  auto g0 = std::chrono::steady_clock::now();
  for (int i = 0; i < stores; ++i) {
    std::string path = (work / ("shard-" + std::to_string(i) + ".duckdb")).string();
    if (!WriteShard(path, i, stores, segments)) return 1;
    args.push_back(path);
  }
  double gen_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - g0).count();
  std::fprintf(stderr, "generated %d stores, %lld segments, %lld annotation rows in %.1f s\n", stores,
               static_cast<long long>(segments), static_cast<long long>(segments * 4), gen_s);

  std::vector<char*> cargs;
  for (auto& a : args) cargs.push_back(a.data());
  cargs.push_back(nullptr);
  auto t0 = std::chrono::steady_clock::now();
  pid_t pid = fork();
  if (pid == 0) {
    execv(cargs[0], cargs.data());
    _exit(127);
  }
  int status = 0;
  rusage ru{};
  wait4(pid, &status, 0, &ru);
  double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::fprintf(stderr, "demian merge failed (status %d)\n", status);
    return 1;
  }
  int64_t merged_segments = -1, merged_annotations = -1;
  {
    auto con = demian::sql::Connection::Open(":memory:");
    if (con.ok() && con->Execute("ATTACH " + demian::sql::Quote((work / "merged.duckdb").string()) + " AS m (READ_ONLY)").ok()) {
      auto t = con->Query("SELECT (SELECT count(*) FROM m.segments), (SELECT count(*) FROM m.annotations)");
      if (t.ok()) {
        merged_segments = t->Int(0, 0);
        merged_annotations = t->Int(1, 0);
      }
    }
  }
  const double rss_mib = static_cast<double>(ru.ru_maxrss) / 1024.0;
  const double cpu_s = static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
                       static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec) / 1e6;
  std::printf("%-8s %-12s %-12s %-10s %-10s %-12s\n", "stores", "rows", "merged", "wall s", "cpu s", "peak RSS MiB");
  std::printf("%-8d %-12lld %-12lld %-10.2f %-10.2f %-12.1f\n", stores, static_cast<long long>(segments * 4),
              static_cast<long long>(merged_annotations), wall, cpu_s, rss_mib);
  nlohmann::json j = {{"stores", stores},           {"rows", segments * 4},
                      {"segments", segments},       {"merged_segments", merged_segments},
                      {"merged_annotations", merged_annotations}, {"wall_s", wall},
                      {"cpu_s", cpu_s},             {"peak_rss_mib", rss_mib},
                      {"rows_per_s", wall > 0 ? static_cast<double>(segments * 4) / wall : 0}};
  std::printf("json: %s\n", j.dump().c_str());
  if (keep.empty()) fs::remove_all(work);
  return merged_annotations == segments * 4 && merged_segments == segments ? 0 : 1;
}
