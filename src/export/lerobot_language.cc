#include "export/lerobot_language.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>

namespace demian::exporter {

namespace {
// The element type LeRobot's language columns share (timestamp in episode seconds).
constexpr const char* kLanguageRowType =
    "STRUCT(role VARCHAR, content VARCHAR, style VARCHAR, timestamp FLOAT, camera VARCHAR, tool_calls VARCHAR)";
}  // namespace

std::string LanguageEventsColumn(const std::set<std::string>& source_columns) {
  if (source_columns.count("language_events")) return "";
  return std::string(", CAST([] AS ") + kLanguageRowType + "[]) AS language_events";
}

Status DeclareLanguageFeatures(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return Status::NotFound(path + ": missing");
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  nlohmann::json info = nlohmann::json::parse(text.str(), nullptr, /*allow_exceptions=*/false);
  if (info.is_discarded() || !info.is_object()) return Status::Corrupt(path + ": not a JSON object");
  if (!info.contains("features") || !info["features"].is_object())
    return Status::Corrupt(path + ": `features` must be an object");
  for (const char* key : {"language_persistent", "language_events"})
    info["features"][key] = {{"dtype", "language"}, {"shape", {1}}, {"names", nullptr}};
  // Written beside and renamed over, so a crash never leaves half a file.
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << info.dump(4) << "\n";
    if (!out) return Status::Io("cannot write " + tmp);
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) return Status::Io("cannot replace " + path + ": " + ec.message());
  return Status::Ok();
}

}  // namespace demian::exporter
