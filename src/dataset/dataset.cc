// dataset.cc — what every Dataset shares (episode lookup, format names). Format detection,
// Dataset::Open, is open.cc's: it depends on every reader, and every reader on this interface.
#include "dataset/dataset.h"

#include <string>

namespace demian::dataset {

const char* FormatName(Format f) {
  switch (f) {
    case Format::kLeRobot: return "lerobot";
    case Format::kHdf5: return "hdf5";
    case Format::kMolmoBot: return "molmobot";
    case Format::kEgoVerse: return "egoverse";
  }
  return "unknown";
}

Result<size_t> Dataset::Position(int64_t episode_index) const {
  int64_t at = Find(episode_index);
  if (at < 0)
    return Status::NotFound(info().root + ": no episode " + std::to_string(episode_index) + " (the dataset has " +
                            std::to_string(episodes().size()) + ")");
  return static_cast<size_t>(at);
}

int64_t Dataset::Find(int64_t episode_index) const {
  const auto& eps = episodes();
  // Episodes are sorted by index; most datasets number them 0..n-1, so try the direct slot.
  if (episode_index >= 0 && episode_index < static_cast<int64_t>(eps.size()) &&
      eps[static_cast<size_t>(episode_index)].index == episode_index)
    return episode_index;
  size_t lo = 0, hi = eps.size();
  while (lo < hi) {
    size_t mid = lo + (hi - lo) / 2;
    if (eps[mid].index < episode_index) lo = mid + 1;
    else hi = mid;
  }
  if (lo < eps.size() && eps[lo].index == episode_index) return static_cast<int64_t>(lo);
  return -1;
}

}  // namespace demian::dataset
