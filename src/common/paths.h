// paths.h — where DeMiAn finds its data files (prompts, presets, price tables).
// DEMIAN_DATA_DIR overrides; otherwise the source tree the binary was built from.
#pragma once

#include <string>

namespace demian {

// Root holding prompts/, presets/, suites/ (DEMIAN_DATA_DIR, else the source directory).
std::string DataDir();

}  // namespace demian
