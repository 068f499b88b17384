// path_template.h — LeRobot's Python-style path templates (info.json's data_path and video_path,
// e.g. "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"), formatted the way
// Python's str.format formats them, for the fields and specs LeRobot writes.
//
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <string_view>
#include <variant>

#include "common/status.h"

namespace demian::dataset {

// Values for a Python-style path template.
using TemplateVars = std::map<std::string, std::variant<int64_t, std::string>, std::less<>>;

// Formats a LeRobot path template: `{name}`, `{name:03d}` / `{name:06d}` (zero-padded width),
// `{name:d}`, and `{{` / `}}` for literal braces. kInvalidArgument names the template when it
// uses a field not in `vars`, a format spec other than [0][width]d, or has unbalanced braces.
Result<std::string> FormatPathTemplate(std::string_view tmpl, const TemplateVars& vars);

// The template with every `chunk-{...}` field replaced by the standard `chunk-{episode_chunk:03d}`
// (used when a v2 template's own chunk field points nowhere).
std::string StandardChunkTemplate(std::string_view tmpl);

}  // namespace demian::dataset
