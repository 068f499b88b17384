// kinematic_pose.cc — the arm_pose caption: the gripper's state, height and reach at the start,
// midway and at the end of the segment, from the same Analysis as the motion caption
// (kinematic_analysis.h); for joint presets, the net joint changes.

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "backend/kinematic.h"
#include "backend/kinematic_analysis.h"
#include "backend/kinematic_internal.h"

namespace demian::backend {

namespace {

using kinematic::Analyse;
using kinematic::Analysis;
using kinematic::AsSentence;
using kinematic::Channel;
using kinematic::JoinList;
using kinematic::kJointsPerPhase;

std::string GripperWord(const Analysis& an, int64_t i, bool grasped) {
  if (!an.has_gripper) return "";
  int s = an.grip[i];
  if (s > 0) return "open";
  if (s < 0) return grasped ? "closed around " : "closed";
  return "partly open";
}

}  // namespace

Result<ArmPoseSummary> DescribeArmPose(const dataset::FrameData& frames, int64_t from, int64_t to,
                                       const dataset::Embodiment& embodiment, double fps, const DescribeOptions& options) {
  if (!embodiment.hands.empty()) return kinematic::DescribeHandPose(frames, from, to, embodiment, fps, options);
  DEMIAN_ASSIGN_OR_RETURN(Analysis an, Analyse(frames, from, to, embodiment, fps, options.kinematic));
  ArmPoseSummary out;
  if (an.source == MotionSource::kNone) {
    out.unavailable_reason = an.reason;
    return out;
  }
  out.available = true;
  const int max_sentences = std::max(1, options.max_sentences);
  const std::string object = options.object.empty() ? "the object" : options.object;
  const int64_t points[3] = {0, an.n / 2, an.n - 1};
  // "closed around the cube" only when the clip shows the grasp: a close with no open after it.
  bool grasped_at_end = !an.events.empty() && an.events.back().grasped;
  bool grasped_mid = an.holding_at_start;
  for (const auto& ev : an.events) {
    if (ev.frame <= points[1]) grasped_mid = ev.grasped;
  }

  std::vector<std::string> described[3];
  if (an.source == MotionSource::kEndEffector) {
    const Channel& x = an.channels[0];
    const Channel& y = an.channels[1];
    const Channel& z = an.channels[2];
    auto level = [&](int64_t i) {  // 1 high, -1 low, 0 middle, 2 flat
      if (z.range <= z.threshold) return 2;
      double rel = (z.signal[i] - *std::min_element(z.signal.begin(), z.signal.end())) / z.range;
      return rel >= 2.0 / 3 ? 1 : rel <= 1.0 / 3 ? -1 : 0;
    };
    const std::string& surface = options.surface;
    int levels[3];
    for (int k = 0; k < 3; ++k) levels[k] = level(points[k]);
    for (int k = 0; k < 3; ++k) {
      int64_t i = points[k];
      std::vector<std::string>& parts = described[k];
      bool grasped = (k == 0 && an.holding_at_start) || (k == 1 && grasped_mid) || (k == 2 && grasped_at_end);
      std::string g = GripperWord(an, i, grasped);
      if (!g.empty()) parts.push_back(g.back() == ' ' ? g + object : g);
      std::string h;
      if (levels[k] == 1) {
        bool again = k > 0 && levels[k - 1] == -1;
        h = again ? (levels[0] == 1 && k == 2 ? "raised again" : "raised") : (surface.empty() ? "high" : "high above " + surface);
      } else if (levels[k] == -1) {
        h = k > 0 && (levels[0] == 1 || levels[k - 1] == 1) ? "lowered" : (surface.empty() ? "low" : "low, near " + surface);
        if (h == "lowered" && !surface.empty()) h += " close to " + surface;
      } else if (levels[k] == 0) {
        h = "at mid height";
      }
      if (!h.empty()) parts.push_back(h);
      if (k > 0) {
        double dx = x.signal[i] - x.signal[0];
        double dy = y.signal[i] - y.signal[0];
        if (dx > x.threshold) parts.push_back("extended " + embodiment.pos_x);
        if (dx < -x.threshold) parts.push_back(embodiment.neg_x == "backward" ? "pulled back" : "pulled " + embodiment.neg_x);
        if (std::fabs(dy) > y.threshold) {
          const std::string& w = dy > 0 ? embodiment.pos_y : embodiment.neg_y;
          bool side = w == "left" || w == "right";
          parts.push_back((side ? "to the " + w : w) + " of where it started");
        }
      }
    }
  } else {
    for (int k = 0; k < 3; ++k) {
      bool grasped = (k == 0 && an.holding_at_start) || (k == 1 && grasped_mid) || (k == 2 && grasped_at_end);
      std::string g = GripperWord(an, points[k], grasped);
      if (!g.empty()) described[k].push_back(g.back() == ' ' ? g + object : g);
    }
    if (an.source == MotionSource::kJoints) {
      // Net joint changes from start to end, largest first, at most three.
      struct Change {
        size_t channel;
        double size;
        bool positive;
      };
      std::vector<Change> changes;
      double largest = 0;
      for (size_t c = 0; c < an.channels.size(); ++c) {
        const Channel& ch = an.channels[c];
        double d = ch.signal.back() - ch.signal.front();
        if (std::fabs(d) > ch.threshold) changes.push_back({c, std::fabs(d) / std::max(ch.range, 1e-12), d > 0});
        largest = std::max(largest, std::fabs(d));
      }
      std::erase_if(changes, [&](const Change& c) {
        const Channel& ch = an.channels[c.channel];
        return std::fabs(ch.signal.back() - ch.signal.front()) < options.kinematic.minor_axis_fraction * largest;
      });
      std::sort(changes.begin(), changes.end(), [](const Change& a, const Change& b) { return a.size > b.size; });
      if (changes.size() > kJointsPerPhase) changes.resize(kJointsPerPhase);
      std::sort(changes.begin(), changes.end(), [](const Change& a, const Change& b) { return a.channel < b.channel; });
      std::vector<std::string> moved;
      for (const auto& c : changes) {
        const Channel& ch = an.channels[c.channel];
        moved.push_back("the " + ch.display + " " + kinematic::PastParticiple(c.positive ? ch.pos_verb : ch.neg_verb));
      }
      if (!moved.empty()) {
        if (described[2].empty()) {
          described[2].push_back("with " + JoinList(moved) + " relative to the start");
        } else {
          described[2].back() += ", with " + JoinList(moved);
        }
      } else if (described[2].empty()) {
        described[2].push_back("back in its starting pose");
      }
    }
  }

  auto phrase = [&](int k) { return JoinList(described[k]); };
  const bool has_start = !described[0].empty();
  const bool mid_differs = !described[1].empty() && described[1] != described[0] && described[1] != described[2];
  std::string subject = an.source == MotionSource::kJoints && !an.has_gripper ? "the arm" : "the gripper";
  std::vector<std::string> clauses;
  if (has_start) clauses.push_back("at the start " + subject + " is " + phrase(0));
  if (mid_differs) clauses.push_back(std::string(has_start ? "midway it" : "midway " + subject) + " is " + phrase(1));
  if (!described[2].empty()) {
    std::string end = phrase(2);
    bool with = end.rfind("with ", 0) == 0;
    std::string who = clauses.empty() ? subject : "it";
    clauses.push_back(with ? "by the end the arm has moved, " + end : "by the end " + who + " is " + end);
  }
  if (clauses.empty()) {
    out.text = AsSentence("The arm keeps its pose throughout");
    return out;
  }
  if (max_sentences >= 2 && clauses.size() == 3) {
    out.text = AsSentence(clauses[0]) + " " + AsSentence(clauses[1] + "; " + clauses[2]);
  } else {
    std::string joined;
    for (size_t i = 0; i < clauses.size(); ++i) joined += (i ? "; " : "") + clauses[i];
    out.text = AsSentence(joined);
  }
  return out;
}

}  // namespace demian::backend
