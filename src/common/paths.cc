#include "common/paths.h"

#include <cstdlib>
#include <filesystem>

namespace demian {

std::string DataDir() {
  const char* env = std::getenv("DEMIAN_DATA_DIR");
  if (env && *env) return env;
  return DEMIAN_SOURCE_DIR;
}

std::string LearnBinary() {
  const char* env = std::getenv("DEMIAN_LEARN_BIN");
  if (env && *env) return env;
  std::error_code ec;
  auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) return "demian-learn";
  return (self.parent_path() / "demian-learn").string();
}

}  // namespace demian
