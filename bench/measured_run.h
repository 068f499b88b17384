// measured_run.h — for the benchmarks in bench/: run a child process to completion and report
// its wall time, its CPU (user + sys, from wait4) and its peak RSS. Header-only.
// Thread-safety: call from one thread at a time (fork + wait4 on the child it started).
#pragma once

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace demian::bench {

struct MeasuredRun {
  int exit_code = -1;  // -1 when the child did not exit normally
  double wall = 0;     // seconds
  double cpu = 0;      // user + sys seconds of the child
  long max_rss_kb = 0;
  std::string out;  // its stdout
};

// Runs argv (argv[0] is a path) with stdout written to `out_file` and read back into `out`;
// stderr is discarded when `quiet`.
inline MeasuredRun RunMeasured(const std::vector<std::string>& argv, const std::filesystem::path& out_file,
                               bool quiet = false) {
  MeasuredRun r;
  auto t0 = std::chrono::steady_clock::now();
  pid_t pid = fork();
  if (pid == 0) {
    if (FILE* f = std::fopen(out_file.c_str(), "w")) dup2(fileno(f), 1);
    if (quiet)
      if (FILE* null = std::fopen("/dev/null", "w")) dup2(fileno(null), 2);
    std::vector<char*> c;
    for (const auto& a : argv) c.push_back(const_cast<char*>(a.c_str()));
    c.push_back(nullptr);
    execv(c[0], c.data());
    _exit(127);
  }
  if (pid < 0) return r;
  int status = 0;
  rusage ru{};
  wait4(pid, &status, 0, &ru);
  r.wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.cpu = ru.ru_utime.tv_sec + ru.ru_utime.tv_usec * 1e-6 + ru.ru_stime.tv_sec + ru.ru_stime.tv_usec * 1e-6;
  r.max_rss_kb = ru.ru_maxrss;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(out_file);
  std::stringstream ss;
  ss << in.rdbuf();
  r.out = ss.str();
  return r;
}

}  // namespace demian::bench
