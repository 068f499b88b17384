// record.h — `demian eval --record DIR`: what a person needs to watch an evaluation's failures.
//
// EpisodeRecorder writes DIR/<id>.mp4 (the front camera at every control step, encoded by
// video::Mp4Writer) and, on Close, DIR/<id>.json: {"id", "success", "phases_reached", "steps",
// "prompts": [{"step", "prompt"}]} — the prompt the policy saw from each step on (a sidecar
// rather than an overlay, so the frames stay what the policy saw). WriteRecordIndex writes
// DIR/index.html: one row per episode (task, condition, seed, episode, outcome, steps, prompts)
// with its video inline, failures first, and a filter for failures only. Static, no scripts
// from elsewhere.
//
// Ownership: an EpisodeRecorder owns its writer and file. Thread-safety: one recorder per
// thread; WriteRecordIndex is reentrant.
// Errors: Io when files cannot be written; InvalidArgument for a bad frame size (from the writer).
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/image.h"
#include "common/status.h"
#include "video/encoder.h"

namespace demian::rollout {

class EpisodeRecorder {
 public:
  static Result<EpisodeRecorder> Open(const std::string& dir, const std::string& id, int width, int height, int fps);
  Status Frame(const Image& front, int step);
  void Prompt(int step, const std::string& prompt);
  Status Close(bool success, int phases_reached, int steps);
  std::string video_name() const { return id_ + ".mp4"; }

 private:
  EpisodeRecorder(std::string dir, std::string id, video::Mp4Writer writer)
      : dir_(std::move(dir)), id_(std::move(id)), writer_(std::move(writer)) {}
  std::string dir_, id_;
  std::optional<video::Mp4Writer> writer_;
  std::vector<std::pair<int, std::string>> prompts_;
};

// `episodes`: the per-episode log objects (harness.h's JSONL lines), in display order.
Status WriteRecordIndex(const std::string& dir, const std::vector<nlohmann::ordered_json>& episodes);

}  // namespace demian::rollout
