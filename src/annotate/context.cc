#include "annotate/context.h"

#include <cstdio>

namespace demian::annotate {

namespace {
std::string Join(const std::vector<std::string>& v, const char* sep) {
  std::string out;
  for (size_t i = 0; i < v.size(); ++i) {
    if (i) out += sep;
    out += v[i];
  }
  return out;
}
}  // namespace

std::string SharedContext(const segment::Segment& seg, const dataset::Episode& ep, double fps,
                          const dataset::EpisodeMeta* meta) {
  std::string c = "Context:\n";
  c += "- Task description: " + (seg.task.empty() ? ep.task : seg.task) + "\n";
  std::vector<std::string> others;
  for (const auto& t : ep.tasks)
    if (t != seg.task && t != "valid") others.push_back(t);
  if (!others.empty()) c += "- Other task descriptions of this episode: " + Join(others, "; ") + "\n";
  char span[160];
  double seconds = fps > 0 ? static_cast<double>(seg.to - seg.from) / fps : 0;
  std::snprintf(span, sizeof span, "- This clip: segment %d of %d, frames %lld to %lld (%.1f s)\n",
                seg.primitive_index + 1, seg.primitive_count, static_cast<long long>(seg.from),
                static_cast<long long>(seg.to), seconds);
  c += span;
  if (!seg.label.empty() && seg.label != seg.task) c += "- Clip label: " + seg.label + "\n";
  c += "- Previous clip: " + (seg.prev_label.empty() ? std::string("none (this is the first)") : seg.prev_label) + "\n";
  c += "- Next clip: " + (seg.next_label.empty() ? std::string("none (this is the last)") : seg.next_label) + "\n";
  if (meta) {
    if (!meta->scene.empty()) c += "- Scene: " + meta->scene + "\n";
    if (!meta->objects.empty()) c += "- Objects: " + Join(meta->objects, ", ") + "\n";
    if (!meta->fixtures.empty()) c += "- Fixtures: " + Join(meta->fixtures, ", ") + "\n";
  }
  return c;
}

std::string AspectContext(const std::string& aspect, const segment::Segment& seg,
                          const std::vector<std::string>& episode_labels) {
  if (aspect != "reasoning" || episode_labels.size() < 2) return "";
  std::string c = "Primitive sequence of the episode:\n";
  for (size_t i = 0; i < episode_labels.size(); ++i) {
    c += "  " + std::to_string(i + 1) + ". " + episode_labels[i];
    if (static_cast<int>(i) == seg.primitive_index) c += "   <- this clip";
    c += "\n";
  }
  return c;
}

}  // namespace demian::annotate
