#include "annotate/grounding.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <regex>

namespace demian::annotate {

const char* GroundingName(Grounding g) {
  switch (g) {
    case Grounding::kConsistent: return "consistent";
    case Grounding::kContradicted: return "contradicted";
    case Grounding::kUnknown: return "unknown";
  }
  return "unknown";
}

Proprioception Summarise(const dataset::FrameData& f, int64_t from, int64_t to, const dataset::Embodiment& e) {
  Proprioception p;
  from = std::max<int64_t>(0, from);
  to = std::min<int64_t>(to, f.frames);
  if (to - from < 2) return p;
  if (e.gripper) {
    auto first = e.GripperOpening(f, from);
    if (first) {
      p.has_gripper = true;
      // Hysteresis: the state changes only when the opening crosses the far threshold.
      bool closed = *first < e.gripper->close_below;
      p.closed_at_start = closed;
      for (int64_t i = from + 1; i < to; ++i) {
        auto o = e.GripperOpening(f, i);
        if (!o) continue;
        if (!closed && *o < e.gripper->close_below) { closed = true; p.closes = true; }
        else if (closed && *o > e.gripper->open_above) { closed = false; p.opens = true; }
      }
      p.closed_at_end = closed;
    }
  }
  if (e.eef_pos && e.eef_pos->indices.size() == 3) {
    const bool from_state = e.eef_pos->source != "action";
    const int dim = from_state ? f.state_dim : f.action_dim;
    bool ok = true;
    for (int idx : e.eef_pos->indices) ok = ok && idx >= 0 && idx < dim;
    if (ok) {
      p.has_eef = true;
      auto at = [&](int64_t i, int k) {
        int idx = e.eef_pos->indices[k];
        return from_state ? f.State(i, idx) : f.Action(i, idx);
      };
      for (int k = 0; k < 3; ++k) {
        double s = at(from, k);
        p.net[k] = at(to - 1, k) - s;
        for (int64_t i = from; i < to; ++i) {
          double d = at(i, k) - s;
          p.max_pos[k] = std::max(p.max_pos[k], d);
          p.max_neg[k] = std::min(p.max_neg[k], d);
        }
      }
    }
  }
  return p;
}

namespace {

bool Mentions(const std::string& lower, const char* pattern) {
  return std::regex_search(lower, std::regex(pattern));
}

}  // namespace

Grounding CheckGrounding(const std::string& aspect, const std::string& text, const Proprioception& p,
                         const dataset::Embodiment& e) {
  if (aspect != "physical_motion" && aspect != "arm_pose") return Grounding::kUnknown;
  std::string t = text;
  std::transform(t.begin(), t.end(), t.begin(), [](unsigned char c) { return std::tolower(c); });
  int supported = 0, contradicted = 0;

  if (p.has_gripper) {
    bool ever_closed = p.closed_at_start || p.closes || p.closed_at_end;
    bool ever_open = !p.closed_at_start || p.opens || !p.closed_at_end;
    bool claims_close = Mentions(t, R"(\b(grasp\w*|grips?|gripp(ed|ing)|clos\w*|pick\w*|hold\w*|clamp\w*)\b)");
    bool claims_open = Mentions(t, R"(\b(releas\w*|open\w*|let\w* go|drop\w*)\b)");
    if (aspect == "physical_motion") {
      // Motion captions claim events: a grasp needs a closing (or a closed gripper carrying).
      if (claims_close) (p.closes || ever_closed ? supported : contradicted)++;
      if (claims_open) (p.opens || ever_open ? supported : contradicted)++;
    } else {
      if (claims_close) (ever_closed ? supported : contradicted)++;
      if (claims_open) (ever_open ? supported : contradicted)++;
    }
  }
  if (p.has_eef && aspect == "physical_motion") {
    // A direction claim is contradicted when the segment never moved that way by more than the
    // preset's minimum displacement, while it did move the other way.
    std::vector<std::pair<std::string, std::pair<int, int>>> owned = {
        {R"(\b(lift\w*|rais\w*|up|upward\w*)\b)", {2, +1}},
        {R"(\b(lower\w*|down|downward\w*|descend\w*)\b)", {2, -1}},
        {R"(\b()" + e.pos_x + R"()\b)", {0, +1}},
        {R"(\b()" + e.neg_x + R"(|back)\b)", {0, -1}},
        {R"(\b()" + e.pos_y + R"()\b)", {1, +1}},
        {R"(\b()" + e.neg_y + R"()\b)", {1, -1}},
    };
    const double eps = std::max(e.min_displacement, 1e-9);
    for (const auto& [pattern, axis_sign] : owned) {
      if (!std::regex_search(t, std::regex(pattern))) continue;
      auto [axis, sign] = axis_sign;
      double toward = sign > 0 ? p.max_pos[axis] : -p.max_neg[axis];
      double away = sign > 0 ? -p.max_neg[axis] : p.max_pos[axis];
      if (toward > eps) supported++;
      else if (away > eps) contradicted++;
    }
  }
  if (contradicted > 0) return Grounding::kContradicted;
  if (supported > 0) return Grounding::kConsistent;
  return Grounding::kUnknown;
}

}  // namespace demian::annotate
