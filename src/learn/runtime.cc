#include "learn/runtime.h"

#include <malloc.h>

#include <limits>

#include <unistd.h>

#include <cstdlib>
#include <thread>
#include <vector>

namespace demian::learn {

int ResolveThreads(int threads) {
  if (threads > 0) return threads;
  unsigned hc = std::thread::hardware_concurrency();
  return hc > 0 ? static_cast<int>(hc) : 1;
}

void RelaunchWithPassiveOpenMp(int argc, char** argv, const char* prefix) {
  if (std::getenv("OMP_WAIT_POLICY") != nullptr) return;
  if (setenv("OMP_WAIT_POLICY", "PASSIVE", 1) != 0) return;
  std::vector<char*> args;
  if (prefix) args.push_back(const_cast<char*>(prefix));
  for (int i = 0; i < argc; ++i) args.push_back(argv[i]);
  args.push_back(nullptr);
  execv("/proc/self/exe", args.data());
  // exec failed: carry on with the default wait policy.
}

void KeepFreedMemory() {
  if (std::getenv("GLIBC_TUNABLES") != nullptr) return;
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, std::numeric_limits<int>::max());
}

}  // namespace demian::learn
