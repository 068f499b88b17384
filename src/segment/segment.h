// segment.h — splitting episodes into single-primitive clips.
//
// Strategies:
//   episode  the whole episode is one segment
//   labels   spans recorded in the dataset (Dataset::Labels); an episode without labels falls
//            back to one whole-episode segment labelled with its task
//   gripper  split at gripper release events (from the embodiment preset), so each clip holds
//            one grasp-manipulate-release primitive
//
// The gripper strategy in detail (segment.cc):
//   * Per frame, the normalised opening (Embodiment::GripperOpenings) passes through hysteresis:
//     "closed" once below close_below, "open" once above open_above, unchanged in between.
//   * A primitive is a grasp (open -> closed) and the release that follows (closed -> open), or
//     the episode's end if none does. A release with no grasp before it (a gripper that starts
//     closed and opens to approach) is preparation, not a primitive.
//   * With two or more primitives, the cut between primitive k and k+1 is midway between k's
//     release and k+1's grasp: each clip keeps its whole release and retreat, the next its whole
//     approach. Clips shorter than min_segment_seconds are merged, shortest first, into their
//     shorter neighbour.
//   * One primitive, none, or no usable gripper data: the whole episode, labelled with the task.
//     Several: "<task> (part k of n)" (gripper events count primitives; they do not name them).
// The labels strategy makes each span run from its start to the next span's start (the first
// from frame 0, the last to the episode's end), so segments always cover the episode.
//
// A segment id is deterministic: a hash of (dataset id, episode index, from, to), printed as 16
// hex digits, so reruns and shards agree on it.
//
// Thread-safety: free functions over const inputs; safe to call concurrently.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"
#include "dataset/dataset.h"
#include "dataset/embodiment.h"

namespace demian::segment {

enum class Strategy { kEpisode, kLabels, kGripper };
Result<Strategy> ParseStrategy(const std::string& name);  // "episode" | "labels" | "gripper"
const char* StrategyName(Strategy s);

struct Segment {
  std::string id;            // SegmentId(dataset_id, episode, from, to)
  int64_t episode = 0;       // episode index
  int64_t from = 0;          // episode-relative frame range [from, to)
  int64_t to = 0;
  std::string task;          // the episode's task description
  std::string label;         // this segment's one-line label
  std::string prev_label;    // "" for the first segment of an episode
  std::string next_label;    // "" for the last
  int primitive_index = 0;   // 0-based position in the episode
  int primitive_count = 1;
  Strategy strategy = Strategy::kEpisode;
};

std::string SegmentId(const std::string& dataset_id, int64_t episode, int64_t from, int64_t to);

// Segments of one episode, in order, contiguous and covering [0, length) (none when the episode
// is empty). Errors are those of Dataset::ReadFrames (gripper) or Dataset::Labels (labels).
Result<std::vector<Segment>> SegmentEpisode(const dataset::Dataset& ds, const dataset::Episode& ep,
                                            Strategy strategy, const dataset::Embodiment& embodiment);

// Segments of every episode.
Result<std::vector<Segment>> SegmentDataset(const dataset::Dataset& ds, Strategy strategy,
                                            const dataset::Embodiment& embodiment);

}  // namespace demian::segment
