#include "segment/segment.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "common/hash.h"
#include "common/log.h"

namespace demian::segment {
namespace {

// One clip under construction: [from, to) and its label.
struct Piece {
  int64_t from = 0;
  int64_t to = 0;
  std::string label;
};

std::string EpisodeLabel(const dataset::Episode& ep) {
  return ep.task.empty() ? "episode " + std::to_string(ep.index) : ep.task;
}

std::vector<Segment> Finish(const dataset::Dataset& ds, const dataset::Episode& ep, Strategy strategy,
                            std::vector<Piece> pieces) {
  std::vector<Segment> out;
  out.reserve(pieces.size());
  const int n = static_cast<int>(pieces.size());
  for (int k = 0; k < n; ++k) {
    Segment s;
    s.episode = ep.index;
    s.from = pieces[k].from;
    s.to = pieces[k].to;
    s.id = SegmentId(ds.id(), ep.index, s.from, s.to);
    s.task = ep.task;
    s.label = pieces[k].label;
    s.prev_label = k > 0 ? pieces[k - 1].label : "";
    s.next_label = k + 1 < n ? pieces[k + 1].label : "";
    s.primitive_index = k;
    s.primitive_count = n;
    s.strategy = strategy;
    out.push_back(std::move(s));
  }
  return out;
}

std::vector<Piece> WholeEpisode(const dataset::Episode& ep) {
  return {Piece{0, ep.length, EpisodeLabel(ep)}};
}

// Dataset spans -> contiguous pieces covering the episode. Each span's piece runs from its start
// to the next span's start: a gap after a span is the tail of that phase (robots keep moving
// between recorded phases), and the first span is extended back to frame 0 so the approach
// belongs to the first phase. Overlaps are cut at the later start.
std::vector<Piece> FromLabels(const dataset::Episode& ep, std::vector<dataset::LabelSpan> spans) {
  std::vector<dataset::LabelSpan> valid;
  for (auto& s : spans) {
    int64_t from = std::max<int64_t>(0, s.from);
    int64_t to = std::min<int64_t>(ep.length, s.to);
    if (to <= from) continue;
    valid.push_back({from, to, s.label.empty() ? EpisodeLabel(ep) : std::move(s.label)});
  }
  if (valid.empty()) return WholeEpisode(ep);
  std::stable_sort(valid.begin(), valid.end(), [](const auto& a, const auto& b) {
    return a.from != b.from ? a.from < b.from : a.to < b.to;
  });
  std::vector<Piece> pieces;
  for (auto& s : valid) {
    if (!pieces.empty() && pieces.back().from == s.from) continue;  // same start: first one wins
    pieces.push_back({s.from, 0, std::move(s.label)});
  }
  pieces.front().from = 0;
  for (size_t i = 0; i + 1 < pieces.size(); ++i) pieces[i].to = pieces[i + 1].from;
  pieces.back().to = ep.length;
  return pieces;
}

// Frames per second of an episode: the dataset's, else what its timestamps say.
double Fps(const dataset::Dataset& ds, const dataset::FrameData& f) {
  if (ds.info().fps > 0) return ds.info().fps;
  if (f.timestamp.size() >= 2) {
    double span = f.timestamp.back() - f.timestamp.front();
    if (span > 0) return static_cast<double>(f.timestamp.size() - 1) / span;
  }
  return 0;
}

struct Primitive {
  int64_t grasp = 0;    // frame the gripper was seen closed
  int64_t release = 0;  // frame it was seen open again (the episode length if never)
};

// Grasp-release primitives from per-frame openings, with hysteresis: the gripper counts as
// closed once the opening falls below close_below and as open once it rises above open_above;
// values in between keep the previous state, so noise around one threshold does not flicker.
// A release with no grasp before it in the episode (a robot that starts with a closed gripper
// and opens it to approach) prepares the first grasp and is not a primitive of its own.
std::vector<Primitive> FindPrimitives(const std::vector<double>& opening, const dataset::GripperSpec& g) {
  std::vector<Primitive> out;
  if (opening.empty()) return out;
  bool closed;
  if (opening[0] <= g.close_below) {
    closed = true;
  } else if (opening[0] >= g.open_above) {
    closed = false;
  } else {
    closed = opening[0] < 0.5 * (g.close_below + g.open_above);
  }
  int64_t grasp = -1;  // frame of the grasp not yet released, -1 for none
  const int64_t n = static_cast<int64_t>(opening.size());
  for (int64_t t = 1; t < n; ++t) {
    double o = opening[t];
    if (!closed && o < g.close_below) {
      closed = true;
      grasp = t;
    } else if (closed && o > g.open_above) {
      closed = false;
      if (grasp >= 0) out.push_back({grasp, t});
      grasp = -1;
    }
  }
  if (grasp >= 0) out.push_back({grasp, n});
  return out;
}

// Merges pieces shorter than `min_frames` into a neighbour, shortest first, so the result does
// not depend on scan order; the shorter neighbour absorbs it (the previous one on ties).
void MergeShort(std::vector<Piece>* pieces, int64_t min_frames) {
  auto len = [](const Piece& p) { return p.to - p.from; };
  while (pieces->size() > 1) {
    size_t shortest = 0;
    for (size_t i = 1; i < pieces->size(); ++i) {
      if (len((*pieces)[i]) < len((*pieces)[shortest])) shortest = i;
    }
    if (len((*pieces)[shortest]) >= min_frames) break;
    size_t other;
    if (shortest == 0) {
      other = 1;
    } else if (shortest + 1 == pieces->size()) {
      other = shortest - 1;
    } else {
      other = len((*pieces)[shortest + 1]) < len((*pieces)[shortest - 1]) ? shortest + 1 : shortest - 1;
    }
    size_t keep = std::min(shortest, other), drop = std::max(shortest, other);
    (*pieces)[keep].to = (*pieces)[drop].to;
    pieces->erase(pieces->begin() + static_cast<std::ptrdiff_t>(drop));
  }
}

Result<std::vector<Piece>> FromGripper(const dataset::Dataset& ds, const dataset::Episode& ep,
                                       const dataset::Embodiment& embodiment) {
  if (!embodiment.gripper) return WholeEpisode(ep);
  DEMIAN_ASSIGN_OR_RETURN(dataset::FrameData frames, ds.ReadFrames(ep.index));
  std::vector<double> opening = embodiment.GripperOpenings(frames);
  if (opening.empty()) {
    spdlog::debug("episode {}: no usable gripper values: one segment", ep.index);
    return WholeEpisode(ep);
  }
  if (static_cast<int64_t>(opening.size()) > ep.length) opening.resize(static_cast<size_t>(ep.length));
  std::vector<Primitive> prims = FindPrimitives(opening, *embodiment.gripper);
  if (prims.size() <= 1) return WholeEpisode(ep);

  // Cut midway between a release and the next grasp: each clip keeps its whole release and the
  // retreat from it, and the next clip its whole approach, so neither starts mid-motion.
  std::vector<Piece> pieces;
  int64_t from = 0;
  for (size_t k = 0; k + 1 < prims.size(); ++k) {
    int64_t cut = prims[k].release + (prims[k + 1].grasp - prims[k].release) / 2;
    if (cut <= from || cut >= ep.length) continue;
    pieces.push_back({from, cut, ""});
    from = cut;
  }
  pieces.push_back({from, ep.length, ""});

  double fps = Fps(ds, frames);
  int64_t min_frames = fps > 0 ? static_cast<int64_t>(std::ceil(embodiment.min_segment_seconds * fps)) : 0;
  MergeShort(&pieces, min_frames);
  if (pieces.size() == 1) return WholeEpisode(ep);

  // Gripper events say how many primitives there are, not what they do: label them as the
  // numbered parts of the task, which a VLM or the kinematic annotator then describes.
  const std::string base = ep.task.empty() ? "primitive" : ep.task;
  const int n = static_cast<int>(pieces.size());
  for (int k = 0; k < n; ++k) {
    pieces[k].label = base + " (part " + std::to_string(k + 1) + " of " + std::to_string(n) + ")";
  }
  return pieces;
}

}  // namespace

Result<Strategy> ParseStrategy(const std::string& name) {
  if (name == "episode") return Strategy::kEpisode;
  if (name == "labels") return Strategy::kLabels;
  if (name == "gripper") return Strategy::kGripper;
  return Status::InvalidArgument("unknown segmentation strategy '" + name + "' (episode, labels, gripper)");
}

const char* StrategyName(Strategy s) {
  switch (s) {
    case Strategy::kEpisode:
      return "episode";
    case Strategy::kLabels:
      return "labels";
    case Strategy::kGripper:
      return "gripper";
  }
  return "episode";
}

std::string SegmentId(const std::string& dataset_id, int64_t episode, int64_t from, int64_t to) {
  std::string key = dataset_id + "|" + std::to_string(episode) + "|" + std::to_string(from) + "|" + std::to_string(to);
  return Hex64(Fnv1a64(key));
}

Result<std::vector<Segment>> SegmentEpisode(const dataset::Dataset& ds, const dataset::Episode& ep,
                                            Strategy strategy, const dataset::Embodiment& embodiment) {
  if (ep.length <= 0) return std::vector<Segment>{};
  std::vector<Piece> pieces;
  switch (strategy) {
    case Strategy::kEpisode:
      pieces = WholeEpisode(ep);
      break;
    case Strategy::kLabels: {
      DEMIAN_ASSIGN_OR_RETURN(auto spans, ds.Labels(ep.index));
      pieces = FromLabels(ep, std::move(spans));
      break;
    }
    case Strategy::kGripper: {
      DEMIAN_ASSIGN_OR_RETURN(pieces, FromGripper(ds, ep, embodiment));
      break;
    }
  }
  return Finish(ds, ep, strategy, std::move(pieces));
}

Result<std::vector<Segment>> SegmentDataset(const dataset::Dataset& ds, Strategy strategy,
                                            const dataset::Embodiment& embodiment) {
  std::vector<Segment> all;
  for (const auto& ep : ds.episodes()) {
    DEMIAN_ASSIGN_OR_RETURN(auto segs, SegmentEpisode(ds, ep, strategy, embodiment));
    all.insert(all.end(), std::make_move_iterator(segs.begin()), std::make_move_iterator(segs.end()));
  }
  return all;
}

}  // namespace demian::segment
