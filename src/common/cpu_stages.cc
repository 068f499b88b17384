// cpu_stages.cc — see cpu_stages.h.
#include "common/cpu_stages.h"

#include <sys/resource.h>
#include <time.h>

#include <atomic>
#include <cstdint>

namespace demian {
namespace {

// Nanoseconds per stage.
std::array<std::atomic<int64_t>, kCpuStageCount> g_ns{};

struct ThreadState {
  int stage = -1;     // the innermost open scope's stage, -1 = none
  int64_t since = 0;  // thread CPU ns when it was entered or last resumed
};
thread_local ThreadState t_state;

int64_t ThreadNs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

void Charge(int stage, int64_t ns) {
  if (stage >= 0 && ns > 0) g_ns[static_cast<size_t>(stage)].fetch_add(ns, std::memory_order_relaxed);
}

}  // namespace

const char* CpuStageName(CpuStage stage) {
  static const char* kNames[] = {"dataset", "decode", "encode", "request", "http", "validate", "record", "store"};
  int i = static_cast<int>(stage);
  return i >= 0 && i < kCpuStageCount ? kNames[i] : "?";
}

double ThreadCpuSeconds() { return ThreadNs() * 1e-9; }

double ProcessCpuSeconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_utime.tv_sec + ru.ru_utime.tv_usec * 1e-6 + ru.ru_stime.tv_sec + ru.ru_stime.tv_usec * 1e-6;
}

std::array<double, kCpuStageCount> CpuStageSeconds() {
  std::array<double, kCpuStageCount> out{};
  for (int i = 0; i < kCpuStageCount; ++i) out[static_cast<size_t>(i)] = g_ns[static_cast<size_t>(i)].load() * 1e-9;
  return out;
}

ScopedCpu::ScopedCpu(CpuStage stage) : previous_(t_state.stage) {
  const int64_t now = ThreadNs();
  Charge(t_state.stage, now - t_state.since);
  t_state.stage = static_cast<int>(stage);
  t_state.since = now;
}

ScopedCpu::~ScopedCpu() {
  const int64_t now = ThreadNs();
  Charge(t_state.stage, now - t_state.since);
  t_state.stage = previous_;
  t_state.since = now;
}

}  // namespace demian
