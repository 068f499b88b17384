// aspects.h — the four DeMiAn annotation aspects, in the paper's canonical order. The one list:
// the backends request them, the store and the viewer order by them, the reward table and the
// instructor choose among them.
// Thread-safety: constants.
#pragma once

#include <algorithm>
#include <string>
#include <string_view>
#include <vector>

namespace demian {

inline constexpr std::string_view kAspects[] = {"physical_motion", "scene_composition", "arm_pose", "reasoning"};

// kAspects as strings (for APIs that take a std::vector<std::string>).
inline const std::vector<std::string>& AllAspects() {
  static const std::vector<std::string> a(std::begin(kAspects), std::end(kAspects));
  return a;
}

// Whether `name` is one of kAspects.
inline bool IsAspect(std::string_view name) {
  return std::find(std::begin(kAspects), std::end(kAspects), name) != std::end(kAspects);
}

// An aspect's name as words, for prompts: "physical_motion" -> "physical motion".
inline std::string AspectWords(std::string_view aspect) {
  std::string s(aspect);
  std::replace(s.begin(), s.end(), '_', ' ');
  return s;
}

}  // namespace demian
