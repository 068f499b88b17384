// file.h — writing a whole file so that readers never see half of it.
// Thread-safety: reentrant; two writers of one path race (the last rename wins, each file whole).
#pragma once

#include <filesystem>
#include <string_view>

#include "common/status.h"

namespace demian {

// Writes `bytes` to a temporary file beside `path` (same directory, a name unique to this
// process and call) and renames it over `path`, so `path` holds either its old content or all of
// `bytes`, never a prefix. The directory must exist. Errors: kIo naming the file; the temporary
// file is removed on failure.
Status WriteFileAtomically(const std::filesystem::path& path, std::string_view bytes);

}  // namespace demian
