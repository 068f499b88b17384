// kinematic_hands.cc — captions for human hands (embodiment presets with `hands`, EgoVerse).
//
// Each hand is analysed like an end-effector (kinematic_analysis.h: smoothing, zig-zag strokes,
// strokes grouped into movements) on its position expressed in a frame whose axes are
// forward / left / up:
//   * with the preset's `head`: the camera frame at the segment's first frame with a finite head
//     pose (EgoVerse head frame +x right, +y down, +z forward): forward = +z, left = -x, up = -y.
//     A fixed frame, so turning the head during the segment does not look like hand motion; the
//     hand's own travel is what is described, in the directions the wearer faced.
//   * without it: the recorded frame, with the preset's axis words.
// Wording: forward = "reaches forward", backward = "moves back toward the body", up = "lifts",
// down = "lowers", sideways = "moves left/right"; the distance between the hands, when both are
// tracked, adds "as the hands move toward each other / apart". Frames whose hand pose is missing
// (the 1e9 sentinel, read as NaN) take the last tracked position; a hand with no tracked frame in
// the segment is "not tracked". Nothing here speaks of a gripper.

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "backend/kinematic.h"
#include "backend/kinematic_internal.h"

namespace demian::backend::kinematic {
namespace {

using dataset::Embodiment;
using dataset::FrameData;

constexpr size_t kClausesPerHand = 4;

double Value(const FrameData& f, const dataset::VectorRef& ref, int64_t frame, int k) {
  const bool action = ref.source == "action";
  const int dim = action ? f.action_dim : f.state_dim;
  const auto& v = action ? f.action : f.state;
  const int index = ref.indices[static_cast<size_t>(k)];
  size_t at = static_cast<size_t>(frame) * static_cast<size_t>(dim) + static_cast<size_t>(index);
  if (index < 0 || index >= dim || at >= v.size()) return std::numeric_limits<double>::quiet_NaN();
  return v[at];
}

Status CheckRef(const Embodiment& e, const FrameData& f, const dataset::VectorRef& ref, const std::string& what) {
  const bool action = ref.source == "action";
  const int dim = action ? f.action_dim : f.state_dim;
  for (int i : ref.indices) {
    if (i < 0 || i >= dim) {
      return Status::InvalidArgument("embodiment '" + e.name + "': " + what + " index " + std::to_string(i) + " is outside " +
                                     (action ? "action" : "observation.state") + " of " + std::to_string(dim) + " values");
    }
  }
  return Status::Ok();
}

// Camera-to-world rotation of a unit quaternion (x, y, z, w).
void Rotation(double x, double y, double z, double w, double r[3][3]) {
  r[0][0] = 1 - 2 * (y * y + z * z);
  r[0][1] = 2 * (x * y - z * w);
  r[0][2] = 2 * (x * z + y * w);
  r[1][0] = 2 * (x * y + z * w);
  r[1][1] = 1 - 2 * (x * x + z * z);
  r[1][2] = 2 * (y * z - x * w);
  r[2][0] = 2 * (x * z - y * w);
  r[2][1] = 2 * (y * z + x * w);
  r[2][2] = 1 - 2 * (x * x + y * y);
}

struct HandTrack {
  std::string side;
  FrameData frames;   // local: frame 0 = the segment's first frame; state = 3 values
  int64_t tracked = 0;  // frames with a finite position
};

struct Tracks {
  std::vector<HandTrack> hands;
  Embodiment axes;  // eef_pos = state 0..2 with the frame's axis words and the preset's motion values
};

Result<Tracks> BuildTracks(const FrameData& f, int64_t from, int64_t to, const Embodiment& e) {
  if (from < 0 || to > f.frames || from >= to) {
    return Status::InvalidArgument("frame range [" + std::to_string(from) + ", " + std::to_string(to) +
                                   ") is not inside the episode's " + std::to_string(f.frames) + " frames");
  }
  const int64_t n = to - from;
  Tracks t;
  t.axes.name = e.name;
  t.axes.file = e.file;
  t.axes.eef_pos = dataset::VectorRef{"state", {0, 1, 2}};
  t.axes.smoothing_seconds = e.smoothing_seconds;
  t.axes.motion_fraction = e.motion_fraction;
  t.axes.min_displacement = e.min_displacement;
  t.axes.min_segment_seconds = e.min_segment_seconds;
  t.axes.pos_x = e.pos_x;
  t.axes.neg_x = e.neg_x;
  t.axes.pos_y = e.pos_y;
  t.axes.neg_y = e.neg_y;
  t.axes.pos_z = e.pos_z;
  t.axes.neg_z = e.neg_z;

  // The reference camera frame: the first frame of the segment with a finite, non-degenerate
  // head pose.
  bool head = false;
  double r[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, h[3] = {0, 0, 0};
  if (e.head) {
    DEMIAN_RETURN_IF_ERROR(CheckRef(e, f, e.head->pos, "head pos"));
    DEMIAN_RETURN_IF_ERROR(CheckRef(e, f, e.head->quat, "head quat"));
    for (int64_t i = from; i < to && !head; ++i) {
      double q[4], p[3];
      bool finite = true;
      for (int k = 0; k < 4; ++k) finite = finite && std::isfinite(q[k] = Value(f, e.head->quat, i, k));
      for (int k = 0; k < 3; ++k) finite = finite && std::isfinite(p[k] = Value(f, e.head->pos, i, k));
      double norm = finite ? std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) : 0;
      if (!finite || norm < 1e-6) continue;
      Rotation(q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm, r);
      std::copy(p, p + 3, h);
      head = true;
    }
    if (head) {
      t.axes.pos_x = "forward";
      t.axes.neg_x = "backward";
      t.axes.pos_y = "left";
      t.axes.neg_y = "right";
      t.axes.pos_z = "up";
      t.axes.neg_z = "down";
    }
  }
  for (const auto& spec : e.hands) {
    DEMIAN_RETURN_IF_ERROR(CheckRef(e, f, spec.pos, spec.side + " hand"));
    HandTrack track;
    track.side = spec.side;
    FrameData& hf = track.frames;
    hf.frames = n;
    hf.state_dim = 3;
    hf.state.assign(static_cast<size_t>(n) * 3, std::numeric_limits<double>::quiet_NaN());
    hf.timestamp.assign(f.timestamp.begin() + std::min<int64_t>(from, static_cast<int64_t>(f.timestamp.size())),
                        f.timestamp.begin() + std::min<int64_t>(to, static_cast<int64_t>(f.timestamp.size())));
    for (int64_t i = 0; i < n; ++i) {
      double p[3];
      bool finite = true;
      for (int k = 0; k < 3; ++k) finite = finite && std::isfinite(p[k] = Value(f, spec.pos, from + i, k));
      if (!finite) continue;
      ++track.tracked;
      double* out = hf.state.data() + i * 3;
      if (!head) {
        std::copy(p, p + 3, out);
        continue;
      }
      double d[3] = {p[0] - h[0], p[1] - h[1], p[2] - h[2]};
      double c[3];  // camera coordinates: R^T d
      for (int a = 0; a < 3; ++a) c[a] = r[0][a] * d[0] + r[1][a] * d[1] + r[2][a] * d[2];
      out[0] = c[2];   // forward
      out[1] = -c[0];  // left
      out[2] = -c[1];  // up
    }
    t.hands.push_back(std::move(track));
  }
  return t;
}

bool Has(const std::vector<std::string>& words, const std::string& w) {
  return std::find(words.begin(), words.end(), w) != words.end();
}

// One movement of a hand as a verb phrase. The verbs go with the words, not the axes: in the
// camera frame the words are forward/backward/left/right/up/down; a preset's own axis words
// (no head pose) are said as "moves <word>".
std::string MovementClause(const MotionPhase& p) {
  const bool fwd = Has(p.words, "forward"), back = Has(p.words, "backward");
  const bool up = Has(p.words, "up"), down = Has(p.words, "down");
  std::vector<std::string> other;
  for (const auto& w : p.words) {
    if (w == "forward" || w == "backward" || w == "up" || w == "down") continue;
    other.push_back(w == "left" || w == "right" ? "to the " + w : w);
  }
  std::vector<std::string> extra;
  if (fwd || back) {
    if (up) extra.push_back(fwd ? "up" : "rising");
    if (down) extra.push_back(fwd ? "down" : "dropping");
    for (auto& s : other) extra.push_back(s);
    std::string head = fwd ? "reaches forward" : "moves back toward the body";
    if (extra.empty()) return head;
    return head + (fwd ? " and " : ", ") + JoinList(extra);
  }
  if (up || down) {
    std::string head = up ? "lifts" : "lowers";
    if (other.empty()) return head;
    return head + " and moves " + JoinList(other);
  }
  if (!other.empty()) return "moves " + JoinList(other);
  return "moves";
}

std::string HandName(const std::string& side) { return "the " + side + " hand"; }

struct HandMotion {
  std::string side;
  bool tracked = false;
  std::vector<std::string> clauses;  // in time order
};

std::string HandPhrase(const HandMotion& h) {
  if (!h.tracked) return HandName(h.side) + " is not tracked";
  if (h.clauses.empty()) return HandName(h.side) + " stays still";
  std::vector<std::string> c = h.clauses;
  if (c.size() > kClausesPerHand) {
    std::vector<std::string> distinct;
    for (const auto& x : c) {
      if (!Has(distinct, x)) distinct.push_back(x);
    }
    if (distinct.size() > 3) distinct.resize(3);
    return HandName(h.side) + " moves " + std::to_string(c.size()) + " times, mostly as it " + JoinList(distinct);
  }
  std::string out = HandName(h.side) + " " + c[0];
  for (size_t i = 1; i < c.size(); ++i) out += ", then " + c[i];
  return out;
}

// "as the hands move toward each other" / "apart", or "" when the distance barely changes.
std::string Between(const Tracks& t, const Embodiment& e) {
  if (t.hands.size() != 2) return "";
  const FrameData& a = t.hands[0].frames;
  const FrameData& b = t.hands[1].frames;
  auto distance = [&](int64_t i) {
    double s = 0;
    for (int k = 0; k < 3; ++k) s += (a.state[i * 3 + k] - b.state[i * 3 + k]) * (a.state[i * 3 + k] - b.state[i * 3 + k]);
    return std::sqrt(s);
  };
  // Mean distance over the first and last fifth of the segment (frames both hands are tracked).
  const int64_t n = a.frames;
  const int64_t w = std::max<int64_t>(1, n / 5);
  auto mean = [&](int64_t lo, int64_t hi) {
    double s = 0;
    int64_t k = 0;
    for (int64_t i = lo; i < hi; ++i) {
      double d = distance(i);
      if (std::isfinite(d)) {
        s += d;
        ++k;
      }
    }
    return k > 0 ? s / static_cast<double>(k) : std::numeric_limits<double>::quiet_NaN();
  };
  double d0 = mean(0, w), d1 = mean(n - w, n);
  if (!std::isfinite(d0) || !std::isfinite(d1)) return "";
  double change = d1 - d0;
  double threshold = std::max(2 * e.min_displacement, 0.25 * std::max(d0, d1));
  if (std::fabs(change) <= threshold) return "";
  return change < 0 ? "as the hands move toward each other" : "as the hands move apart";
}

}  // namespace

Result<MotionSummary> DescribeHandMotion(const FrameData& frames, int64_t from, int64_t to, const Embodiment& embodiment,
                                         double fps, const DescribeOptions& options) {
  DEMIAN_ASSIGN_OR_RETURN(Tracks t, BuildTracks(frames, from, to, embodiment));
  MotionSummary out;
  out.source = MotionSource::kHands;
  std::vector<HandMotion> hands;
  for (const auto& track : t.hands) {
    HandMotion h;
    h.side = track.side;
    h.tracked = track.tracked > 0;
    if (h.tracked) {
      DEMIAN_ASSIGN_OR_RETURN(MotionSummary m, DescribeMotion(track.frames, 0, track.frames.frames, t.axes, fps, options));
      for (auto p : m.phases) {
        if (p.gripper_event != GripperEvent::kNone || p.words.empty()) continue;
        h.clauses.push_back(MovementClause(p));
        p.from += from;
        p.to += from;
        p.words.insert(p.words.begin(), track.side + " hand");
        out.phases.push_back(std::move(p));
      }
    }
    hands.push_back(std::move(h));
  }
  std::sort(out.phases.begin(), out.phases.end(), [](const MotionPhase& a, const MotionPhase& b) { return a.from < b.from; });
  if (std::none_of(hands.begin(), hands.end(), [](const HandMotion& h) { return h.tracked; })) {
    out.unavailable_reason = hands.empty() ? "embodiment '" + embodiment.name + "' lists no hands"
                                           : "no hand is tracked in this segment (every hand pose is missing)";
    return out;
  }
  out.available = true;
  // The hand that moves more comes first.
  std::stable_sort(hands.begin(), hands.end(), [](const HandMotion& a, const HandMotion& b) {
    return (a.tracked ? a.clauses.size() : 0) > (b.tracked ? b.clauses.size() : 0);
  });
  std::vector<std::string> phrases;
  for (const auto& h : hands) phrases.push_back(HandPhrase(h));
  std::string between = Between(t, embodiment);
  const int max_sentences = std::max(1, options.max_sentences);
  std::string text;
  if (max_sentences == 1 || phrases.size() == 1) {
    std::string s = phrases[0];
    for (size_t i = 1; i < phrases.size(); ++i) s += (i == 1 ? " while " : " and ") + phrases[i];
    if (!between.empty()) s += ", " + between;
    text = AsSentence(s);
  } else {
    for (size_t i = 0; i < phrases.size(); ++i) {
      std::string s = phrases[i];
      if (i + 1 == phrases.size() && !between.empty()) s += ", " + between;
      // More hands than sentences: the rest join the last sentence.
      if (static_cast<int>(i) >= max_sentences) {
        text.pop_back();  // the period
        text += " and " + s + ".";
        continue;
      }
      text += (text.empty() ? "" : " ") + AsSentence(s);
    }
  }
  out.text = text;
  return out;
}

Result<ArmPoseSummary> DescribeHandPose(const FrameData& frames, int64_t from, int64_t to, const Embodiment& embodiment,
                                        double fps, const DescribeOptions& options) {
  DEMIAN_ASSIGN_OR_RETURN(Tracks t, BuildTracks(frames, from, to, embodiment));
  ArmPoseSummary out;
  const Embodiment& ax = t.axes;
  std::vector<std::string> phrases;
  bool any = false;
  for (const auto& track : t.hands) {
    if (track.tracked == 0) {
      phrases.push_back(HandName(track.side) + " is not tracked");
      continue;
    }
    any = true;
    // Mean position over the first and the last fifth of the tracked frames.
    std::vector<int64_t> idx;
    for (int64_t i = 0; i < track.frames.frames; ++i) {
      if (std::isfinite(track.frames.state[i * 3])) idx.push_back(i);
    }
    const size_t w = std::max<size_t>(1, idx.size() / 5);
    double start[3] = {0, 0, 0}, end[3] = {0, 0, 0};
    for (size_t k = 0; k < w; ++k) {
      for (int a = 0; a < 3; ++a) {
        start[a] += track.frames.state[idx[k] * 3 + a] / static_cast<double>(w);
        end[a] += track.frames.state[idx[idx.size() - 1 - k] * 3 + a] / static_cast<double>(w);
      }
    }
    const double th = std::max(embodiment.min_displacement, 1e-6);
    std::vector<std::string> change;
    double d[3] = {end[0] - start[0], end[1] - start[1], end[2] - start[2]};
    if (d[2] > th) change.push_back("higher");
    if (d[2] < -th) change.push_back("lower");
    if (d[0] > th) change.push_back(ax.pos_x == "forward" ? "farther forward" : "further " + ax.pos_x);
    if (d[0] < -th) change.push_back(ax.neg_x == "backward" ? "closer to the body" : "further " + ax.neg_x);
    if (d[1] > th) change.push_back(ax.pos_y == "left" ? "further to the left" : "further " + ax.pos_y);
    if (d[1] < -th) change.push_back(ax.neg_y == "right" ? "further to the right" : "further " + ax.neg_y);
    phrases.push_back(change.empty() ? HandName(track.side) + " ends about where it started"
                                     : HandName(track.side) + " ends " + JoinList(change) + " than it started");
  }
  if (!any) {
    out.unavailable_reason = t.hands.empty() ? "embodiment '" + embodiment.name + "' lists no hands"
                                             : "no hand is tracked in this segment (every hand pose is missing)";
    return out;
  }
  out.available = true;
  const int max_sentences = std::max(1, options.max_sentences);
  if (max_sentences == 1 || phrases.size() == 1) {
    std::string s = phrases[0];
    for (size_t i = 1; i < phrases.size(); ++i) s += "; " + phrases[i];
    out.text = AsSentence(s);
  } else {
    std::string text;
    for (size_t i = 0; i < phrases.size(); ++i) {
      if (static_cast<int>(i) >= max_sentences) {
        text.pop_back();
        text += "; " + phrases[i] + ".";
        continue;
      }
      text += (text.empty() ? "" : " ") + AsSentence(phrases[i]);
    }
    out.text = text;
  }
  (void)fps;
  return out;
}

}  // namespace demian::backend::kinematic
