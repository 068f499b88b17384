// text.h — small ASCII text helpers shared by every stage (names, keys, model ids).
// Thread-safety: pure functions.
#pragma once

#include <string>
#include <string_view>

namespace demian {

// `s` with ASCII letters lowered; other bytes (UTF-8 included) unchanged.
std::string Lower(std::string_view s);

// `v` in scientific notation with one decimal ("1.2e+09"), as plots and tables print FLOPs.
std::string Sci(double v);

}  // namespace demian
