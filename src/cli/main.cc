// The `demian` binary: dispatches to the subcommand registered under argv[1].
#include <malloc.h>
#include <pthread.h>
#include <signal.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "cli/command.h"
#include "common/log.h"

namespace demian::cli {

std::vector<Command>& Commands() {
  static std::vector<Command> commands;
  return commands;
}

int Fail(const std::string& command, const Status& status) {
  std::fprintf(stderr, "demian %s: %s\n", command.c_str(), status.ToString().c_str());
  return ExitCodeFor(status);
}

namespace {
sigset_t TerminationSignals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  return signals;
}
}  // namespace

void BlockTerminationSignals() {
  sigset_t signals = TerminationSignals();
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
}

int WaitForTerminationSignal() {
  sigset_t signals = TerminationSignals();
  int sig = 0;
  sigwait(&signals, &sig);
  return sig;
}

}  // namespace demian::cli

namespace {
void Usage(FILE* out) {
  auto cmds = demian::cli::Commands();
  std::sort(cmds.begin(), cmds.end(), [](auto& a, auto& b) { return a.name < b.name; });
  std::fprintf(out,
               "DeMiAn — dense multi-aspect language for robot demonstrations\n\n"
               "usage: demian <command> [options]   (demian <command> --help for its options)\n\n"
               "commands:\n");
  for (const auto& c : cmds) std::fprintf(out, "  %-10s %s\n", c.name.c_str(), c.summary.c_str());
}
}  // namespace

int main(int argc, char** argv) {
  // glibc serves blocks over 128 KB with a fresh mmap and returns freed heap tops to the kernel;
  // video frames, decoded parquet runs and DuckDB results are such blocks, allocated and freed
  // per episode, so every one was page-faulted in again (on this VM a fault is expensive: a
  // third of `demian segment`'s CPU was the kernel). Keeping blocks up to 4 MB in the heap and
  // up to 32 MB of freed top cost 2 MB of RSS and saved 16% of the decode CPU per openai call
  // (client_cpu_bench; docs/performance.md). GLIBC_TUNABLES still overrides for an experiment.
  if (std::getenv("GLIBC_TUNABLES") == nullptr) {
    mallopt(M_MMAP_THRESHOLD, 4 << 20);
    mallopt(M_TRIM_THRESHOLD, 32 << 20);
  }
  demian::InitLogging();
  if (argc < 2) {
    Usage(stderr);
    return 2;
  }
  std::string name = argv[1];
  if (name == "--help" || name == "-h" || name == "help") {
    Usage(stdout);
    return 0;
  }
  if (name == "--version") {
    std::printf("demian 0.1.0\n");
    return 0;
  }
  for (const auto& c : demian::cli::Commands()) {
    if (c.name == name) return c.run(argc - 1, argv + 1);
  }
  std::fprintf(stderr, "demian: unknown command '%s'\n\n", name.c_str());
  Usage(stderr);
  return 2;
}
