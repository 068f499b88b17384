// `demian inspect DATASET [--json]`: what a dataset holds, as Dataset::Open reads it.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <optional>
#include <set>
#include <string>

#include "cli/command.h"
#include "dataset/dataset.h"

namespace demian::cli {
namespace {

constexpr size_t kTaskSample = 5;

std::string Join(const std::vector<std::string>& v, size_t max) {
  std::string s;
  for (size_t i = 0; i < v.size() && i < max; ++i) s += (i ? ", " : "") + v[i];
  if (v.size() > max) s += ", ... (" + std::to_string(v.size()) + ")";
  return s;
}

// The frame count info.json declares, when it disagrees with the episode rows.
std::optional<int64_t> DeclaredFramesIfDifferent(const dataset::Info& info) {
  const auto& raw = info.raw_info;
  if (raw.is_object() && raw.contains("total_frames") && raw["total_frames"].is_number_integer() &&
      raw["total_frames"].get<int64_t>() != info.total_frames)
    return raw["total_frames"].get<int64_t>();
  return std::nullopt;
}

std::vector<std::string> TaskSample(const dataset::Dataset& ds) {
  std::vector<std::string> out;
  std::set<std::string> seen;
  for (const auto& e : ds.episodes()) {
    if (e.task.empty() || !seen.insert(e.task).second) continue;
    out.push_back(e.task);
    if (out.size() == kTaskSample) break;
  }
  return out;
}

nlohmann::json ToJson(const dataset::Dataset& ds) {
  const auto& info = ds.info();
  nlohmann::json j;
  j["format"] = dataset::FormatName(info.format);
  j["codebase_version"] = info.codebase_version;
  j["root"] = info.root;
  j["id"] = ds.id();
  j["robot_type"] = info.robot_type;
  j["fps"] = info.fps;
  j["episodes"] = info.total_episodes;
  j["frames"] = info.total_frames;
  if (auto declared = DeclaredFramesIfDifferent(info)) j["info_total_frames"] = *declared;
  j["tasks"] = info.total_tasks;
  j["task_sample"] = TaskSample(ds);
  j["cameras"] = nlohmann::json::array();
  for (const auto& c : info.cameras)
    j["cameras"].push_back({{"key", c.key}, {"codec", c.codec}, {"width", c.width}, {"height", c.height},
                            {"present", c.present}, {"missing_hint", c.missing_hint}});
  j["state_key"] = info.state_key;
  j["action_key"] = info.action_key;
  j["state_dim"] = info.state_dim;
  j["action_dim"] = info.action_dim;
  j["state_names"] = info.state_names;
  j["action_names"] = info.action_names;
  if (!ds.episodes().empty()) {
    int64_t lo = ds.episodes().front().length, hi = lo;
    for (const auto& e : ds.episodes()) {
      lo = std::min(lo, e.length);
      hi = std::max(hi, e.length);
    }
    j["episode_length"] = {{"min", lo}, {"max", hi}};
  }
  return j;
}

void PrintHuman(const dataset::Dataset& ds) {
  const auto& info = ds.info();
  std::printf("dataset   %s\n", info.root.c_str());
  std::printf("format    %s %s", dataset::FormatName(info.format), info.codebase_version.c_str());
  if (!info.robot_type.empty()) std::printf("  robot %s", info.robot_type.c_str());
  std::printf("  id %s\n", ds.id().c_str());
  std::printf("episodes  %lld   frames %lld   fps %g   tasks %lld\n", static_cast<long long>(info.total_episodes),
              static_cast<long long>(info.total_frames), info.fps, static_cast<long long>(info.total_tasks));
  if (auto declared = DeclaredFramesIfDifferent(info))
    std::printf("          (info.json declares total_frames %lld; the count above sums the episode lengths)\n",
                static_cast<long long>(*declared));
  // Which column each vector comes from, when the format has columns (LeRobot).
  auto column = [&](const std::string& key) {
    if (info.format != dataset::Format::kLeRobot) return std::string();
    return key.empty() ? std::string("  (no usable column)") : "  (column " + key + ")";
  };
  std::printf("state     %d%s%s%s\n", info.state_dim, column(info.state_key).c_str(),
              info.state_names.empty() ? "" : "  ", Join(info.state_names, 8).c_str());
  std::printf("action    %d%s%s%s\n", info.action_dim, column(info.action_key).c_str(),
              info.action_names.empty() ? "" : "  ", Join(info.action_names, 8).c_str());
  if (info.cameras.empty()) {
    std::printf("cameras   none\n");
  } else {
    std::printf("cameras\n");
    for (const auto& c : info.cameras)
      std::printf("  %-40s %-6s %dx%d  %s\n", c.key.c_str(), c.codec.empty() ? "?" : c.codec.c_str(), c.width,
                  c.height, c.present ? "present" : "NOT PRESENT (no files)");
    for (const auto& c : info.cameras)
      if (!c.present && !c.missing_hint.empty()) std::printf("    %s: %s\n", c.key.c_str(), c.missing_hint.c_str());
  }
  auto tasks = TaskSample(ds);
  if (!tasks.empty()) {
    std::printf("tasks (sample)\n");
    for (const auto& t : tasks) std::printf("  %s\n", t.c_str());
  }
}

int RunInspect(int argc, char** argv) {
  CLI::App app{"Show what a dataset holds: format, episodes, frames, fps, tasks, cameras, state/action"};
  std::string path;
  bool json = false;
  dataset::OpenOptions open;
  app.add_option("DATASET", path, "dataset directory (LeRobot) or file")->required();
  app.add_option("--state-key", open.state_key, "LeRobot feature to read as the state (default: detected)");
  app.add_option("--action-key", open.action_key, "LeRobot feature to read as the action (default: detected)");
  app.add_flag("--json", json, "print one JSON object instead of the summary");
  DEMIAN_PARSE(app, argc, argv);

  auto ds = dataset::Dataset::Open(path, open);
  if (!ds.ok()) return Fail("inspect", ds.status());
  if (json) {
    std::printf("%s\n", ToJson(**ds).dump(2, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
  } else {
    PrintHuman(**ds);
  }
  return 0;
}

}  // namespace

DEMIAN_COMMAND("inspect", "show a dataset's episodes, frames, fps, tasks and cameras", RunInspect);

}  // namespace demian::cli
