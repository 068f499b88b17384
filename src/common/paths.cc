#include "common/paths.h"

#include <cstdlib>

namespace demian {

std::string DataDir() {
  const char* env = std::getenv("DEMIAN_DATA_DIR");
  if (env && *env) return env;
  return DEMIAN_SOURCE_DIR;
}

}  // namespace demian
