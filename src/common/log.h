// log.h — logging to stderr (spdlog). Machine-readable output goes to stdout; logs and
// progress never do. DEMIAN_LOG_LEVEL=debug|info|warn|error sets the level (default info).
// Thread-safety: the logger is thread-safe.
#pragma once

#include <spdlog/spdlog.h>

namespace demian {

// Sets up the stderr logger once; later calls do nothing.
void InitLogging();

}  // namespace demian
