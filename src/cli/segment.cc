// `demian segment DATASET [--strategy episode|labels|gripper] [--embodiment NAME|FILE]
// [--episode E] [--json]`: the single-primitive clips the annotator would work on.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <string>

#include "cli/command.h"
#include "common/log.h"
#include "dataset/dataset.h"
#include "dataset/embodiment.h"
#include "segment/segment.h"

namespace demian::cli {
namespace {

nlohmann::json ToJson(const segment::Segment& s) {
  return {{"id", s.id},
          {"episode", s.episode},
          {"from", s.from},
          {"to", s.to},
          {"task", s.task},
          {"label", s.label},
          {"prev_label", s.prev_label},
          {"next_label", s.next_label},
          {"primitive_index", s.primitive_index},
          {"primitive_count", s.primitive_count},
          {"strategy", segment::StrategyName(s.strategy)}};
}

int RunSegment(int argc, char** argv) {
  CLI::App app{"Split a dataset's episodes into single-primitive segments"};
  std::string path, strategy_name = "gripper", embodiment_name;
  std::optional<int64_t> episode;
  bool json = false;
  dataset::OpenOptions open;
  app.add_option("DATASET", path, "dataset directory (LeRobot) or file (HDF5)")->required();
  app.add_option("--state-key", open.state_key, "LeRobot feature to read as the state (default: detected)");
  app.add_option("--action-key", open.action_key, "LeRobot feature to read as the action (default: detected)");
  app.add_option("--strategy", strategy_name,
                 "episode (whole episodes), labels (the dataset's subtask spans) or gripper (split at "
                 "gripper releases)")
      ->capture_default_str();
  app.add_option("--embodiment", embodiment_name,
                 "embodiment preset name (presets/embodiments/NAME.json) or a JSON file; default: "
                 "chosen from the dataset's robot type and state names");
  app.add_option("--episode", episode, "only this episode index");
  app.add_flag("--json", json, "print a JSON list of segments instead of a table");
  DEMIAN_PARSE(app, argc, argv);

  auto strategy = segment::ParseStrategy(strategy_name);
  if (!strategy.ok()) return Fail("segment", strategy.status());
  auto ds = dataset::Dataset::Open(path, open);
  if (!ds.ok()) return Fail("segment", ds.status());
  auto embodiment = dataset::ResolveEmbodiment((*ds)->info(), embodiment_name);
  if (!embodiment.ok()) return Fail("segment", embodiment.status());
  spdlog::info("embodiment {}{}{}", embodiment->name, embodiment->file.empty() ? "" : " from ",
               embodiment->file);

  std::vector<segment::Segment> segments;
  if (episode) {
    int64_t at = (*ds)->Find(*episode);
    if (at < 0) {
      return Fail("segment", Status::NotFound(path + ": no episode " + std::to_string(*episode)));
    }
    auto segs = segment::SegmentEpisode(**ds, (*ds)->episodes()[static_cast<size_t>(at)], *strategy, *embodiment);
    if (!segs.ok()) return Fail("segment", segs.status());
    segments = std::move(segs).value();
  } else {
    auto segs = segment::SegmentDataset(**ds, *strategy, *embodiment);
    if (!segs.ok()) return Fail("segment", segs.status());
    segments = std::move(segs).value();
  }

  if (json) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& s : segments) out.push_back(ToJson(s));
    std::printf("%s\n", out.dump(2, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
    return 0;
  }
  std::printf("%-8s %7s %7s  %-16s  %s\n", "episode", "from", "to", "id", "label");
  for (const auto& s : segments) {
    std::printf("%-8lld %7lld %7lld  %-16s  %s\n", static_cast<long long>(s.episode), static_cast<long long>(s.from),
                static_cast<long long>(s.to), s.id.c_str(), s.label.c_str());
  }
  std::fprintf(stderr, "%zu segments in %zu episodes (strategy %s, embodiment %s)\n", segments.size(),
               episode ? size_t{1} : (*ds)->episodes().size(), segment::StrategyName(*strategy),
               embodiment->name.c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("segment", "split episodes into single-primitive segments (episode, labels, gripper)", RunSegment);

}  // namespace demian::cli
