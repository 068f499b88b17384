// paths.h — where DeMiAn finds its data files (prompts, presets, price tables).
// DEMIAN_DATA_DIR overrides; otherwise the source tree the binary was built from.
// Thread-safety: DataDir() reads the environment on each call and returns an owned string; safe
// from any thread as long as nobody changes the environment meanwhile.
#pragma once

#include <string>

namespace demian {

// Root holding prompts/, presets/, suites/ (DEMIAN_DATA_DIR, else the source directory).
std::string DataDir();

// The demian-learn binary (the LibTorch commands: train, policy, train-instructor, ...): beside the
// running executable, else "demian-learn" (looked up on PATH). DEMIAN_LEARN_BIN overrides.
std::string LearnBinary();

}  // namespace demian
