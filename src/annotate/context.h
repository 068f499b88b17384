// context.h — the text block sent with a segment's frames: task, scene, objects, neighbours.
//
// SharedContext() is identical for every aspect of a segment (it sits before the aspect
// instruction in each request, so prefix-caching servers reuse the image prefix). AspectContext()
// is the aspect-specific part placed right before the instruction: for `reasoning`, the episode's
// primitive sequence with this segment marked.
// Pure functions; thread-safe.
#pragma once

#include <string>
#include <vector>

#include "dataset/dataset.h"
#include "segment/segment.h"

namespace demian::annotate {

std::string SharedContext(const segment::Segment& seg, const dataset::Episode& ep, double fps,
                          const dataset::EpisodeMeta* meta);

std::string AspectContext(const std::string& aspect, const segment::Segment& seg,
                          const std::vector<std::string>& episode_labels);

}  // namespace demian::annotate
