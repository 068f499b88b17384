// kinematic_analysis.cc — from proprioception to motion phases (see kinematic_analysis.h).

#include "backend/kinematic_analysis.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "backend/kinematic_internal.h"

namespace demian::backend {

double EstimateFps(const dataset::FrameData& frames, int64_t from, int64_t to) {
  from = std::max<int64_t>(from, 0);
  to = std::min<int64_t>(to, static_cast<int64_t>(frames.timestamp.size()));
  std::vector<double> steps;
  for (int64_t i = from + 1; i < to; ++i) {
    double d = frames.timestamp[i] - frames.timestamp[i - 1];
    if (std::isfinite(d) && d > 0) steps.push_back(d);
  }
  if (steps.empty()) return 0;
  std::nth_element(steps.begin(), steps.begin() + steps.size() / 2, steps.end());
  double median = steps[steps.size() / 2];
  return median > 0 ? 1.0 / median : 0;
}

namespace {

using dataset::Embodiment;
using dataset::FrameData;
using kinematic::Analysis;
using kinematic::Channel;

constexpr double kActiveTrim = 0.1;     // a stroke is active between 10% and 90% of its travel
constexpr double kGroupOverlap = 0.3;   // strokes overlapping this much of the shorter one move together
using kinematic::kJointsPerPhase;

struct Stroke {
  int channel = 0;
  int sign = 0;      // +1 / -1
  int64_t a = 0;     // local frames, active part [a, b]
  int64_t b = 0;
  double amplitude = 0;
};

std::string PresetName(const Embodiment& e) {
  std::string s = "embodiment '" + e.name + "'";
  if (!e.file.empty()) s += " (" + e.file + ")";
  return s;
}

Status CheckIndex(const Embodiment& e, const FrameData& f, const std::string& what, const std::string& source,
                  int index) {
  if (source != "state" && source != "action") {
    return Status::InvalidArgument(PresetName(e) + ": " + what + " source '" + source + "' is neither state nor action");
  }
  const bool action = source == "action";
  const int dim = action ? f.action_dim : f.state_dim;
  const size_t have = action ? f.action.size() : f.state.size();
  const char* column = action ? "action" : "observation.state";
  if (dim <= 0 || have < static_cast<size_t>(f.frames) * static_cast<size_t>(dim)) {
    return Status::InvalidArgument(PresetName(e) + ": " + what + " reads " + column + ", which this episode does not have");
  }
  if (index < 0 || index >= dim) {
    return Status::InvalidArgument(PresetName(e) + ": " + what + " index " + std::to_string(index) + " is outside " +
                                   column + " of " + std::to_string(dim) + " values");
  }
  return Status::Ok();
}

// The column over [from, from + n). Non-finite samples take the last finite value before them
// (or the first one after), so one bad sample does not poison the smoothing. Empty when the
// column has no finite value at all.
std::vector<double> Column(const FrameData& f, const std::string& source, int index, int64_t from, int64_t n) {
  const bool action = source == "action";
  std::vector<double> v(static_cast<size_t>(n));
  double last = std::numeric_limits<double>::quiet_NaN();
  for (int64_t i = 0; i < n; ++i) {
    double x = action ? f.Action(from + i, index) : f.State(from + i, index);
    if (std::isfinite(x)) last = x;
    v[i] = last;
  }
  if (!std::isfinite(last)) return {};
  double first = std::numeric_limits<double>::quiet_NaN();
  for (double x : v) {
    if (std::isfinite(x)) {
      first = x;
      break;
    }
  }
  for (double& x : v) {
    if (!std::isfinite(x)) x = first;
  }
  return v;
}

// Centred moving average; the window shrinks at the ends instead of padding.
std::vector<double> Smooth(const std::vector<double>& v, int window) {
  const int64_t n = static_cast<int64_t>(v.size());
  if (window <= 1 || n < 3) return v;
  std::vector<double> prefix(n + 1, 0.0);
  for (int64_t i = 0; i < n; ++i) prefix[i + 1] = prefix[i] + v[i];
  const int64_t half = window / 2;
  std::vector<double> out(n);
  for (int64_t i = 0; i < n; ++i) {
    int64_t lo = std::max<int64_t>(0, i - half), hi = std::min<int64_t>(n, i + half + 1);
    out[i] = (prefix[hi] - prefix[lo]) / static_cast<double>(hi - lo);
  }
  return out;
}

double Range(const std::vector<double>& v) {
  if (v.empty()) return 0;
  auto [lo, hi] = std::minmax_element(v.begin(), v.end());
  return *hi - *lo;
}

Stroke MakeStroke(const std::vector<double>& s, int64_t pivot, int64_t extreme, int channel) {
  Stroke st;
  st.channel = channel;
  st.sign = s[extreme] > s[pivot] ? 1 : -1;
  st.amplitude = std::fabs(s[extreme] - s[pivot]);
  const double trim = kActiveTrim * st.amplitude;
  st.a = pivot;
  while (st.a < extreme && std::fabs(s[st.a] - s[pivot]) <= trim) ++st.a;
  st.b = st.a;
  while (st.b < extreme && std::fabs(s[extreme] - s[st.b]) > trim) ++st.b;
  return st;
}

// Zig-zag filter: monotone runs whose travel exceeds `threshold`, turning points confirmed by a
// retrace of at least `threshold`.
std::vector<Stroke> FindStrokes(const std::vector<double>& s, double threshold, int channel) {
  std::vector<Stroke> out;
  const int64_t n = static_cast<int64_t>(s.size());
  if (n < 2) return out;
  int dir = 0;
  int64_t lo = 0, hi = 0, pivot = 0, extreme = 0;
  for (int64_t i = 1; i < n; ++i) {
    if (dir == 0) {
      if (s[i] > s[hi]) hi = i;
      if (s[i] < s[lo]) lo = i;
      if (s[hi] - s[lo] > threshold) {
        dir = hi > lo ? 1 : -1;
        pivot = hi > lo ? lo : hi;
        extreme = i;
      }
    } else if ((dir > 0 && s[i] >= s[extreme]) || (dir < 0 && s[i] <= s[extreme])) {
      extreme = i;
    } else if (std::fabs(s[extreme] - s[i]) > threshold) {
      out.push_back(MakeStroke(s, pivot, extreme, channel));
      pivot = extreme;
      extreme = i;
      dir = -dir;
    }
  }
  if (dir != 0 && std::fabs(s[extreme] - s[pivot]) > threshold) out.push_back(MakeStroke(s, pivot, extreme, channel));
  return out;
}

// Angle in degrees between two unit quaternions (either sign represents the same rotation).
double AngleDegrees(const double q[4], const double r[4]) {
  double dot = std::fabs(q[0] * r[0] + q[1] * r[1] + q[2] * r[2] + q[3] * r[3]);
  return 2.0 * std::acos(std::min(1.0, dot)) * 180.0 / M_PI;
}

// Motion thresholds of one segment: a fraction of a channel's range, never below a floor.
struct Thresholds {
  double fraction = 0;
  double min_displacement = 0;
  // Never zero: a flat channel must not produce strokes from rounding noise.
  double For(double range, double floor) const { return std::max({fraction * range, floor, 1e-9}); }
};

// --- Analyse, step 1: the channels (end-effector axes and rotation, or joints) --------------

Status AddEndEffectorChannels(const FrameData& f, int64_t from, const Embodiment& e, const KinematicOptions& opt,
                              const Thresholds& th, Analysis& an) {
  const auto& ref = *e.eef_pos;
  if (ref.indices.size() != 3) {
    return Status::InvalidArgument(PresetName(e) + ": eef_pos needs 3 indices, has " + std::to_string(ref.indices.size()));
  }
  const std::string words[3][2] = {{e.pos_x, e.neg_x}, {e.pos_y, e.neg_y}, {e.pos_z, e.neg_z}};
  for (int axis = 0; axis < 3; ++axis) {
    DEMIAN_RETURN_IF_ERROR(CheckIndex(e, f, "eef_pos", ref.source, ref.indices[axis]));
    Channel c;
    c.pos_word = words[axis][0];
    c.neg_word = words[axis][1];
    std::vector<double> raw = Column(f, ref.source, ref.indices[axis], from, an.n);
    if (raw.empty()) raw.assign(an.n, 0.0);  // no finite sample: the axis does not move
    c.signal = Smooth(raw, an.window);
    c.range = Range(c.signal);
    c.threshold = th.For(c.range, th.min_displacement);
    an.channels.push_back(std::move(c));
  }
  if (e.eef_quat) {
    const auto& q = *e.eef_quat;
    if (q.indices.size() != 4) {
      return Status::InvalidArgument(PresetName(e) + ": eef_quat needs 4 indices, has " + std::to_string(q.indices.size()));
    }
    std::vector<double> comp[4];
    bool usable = true;
    for (int k = 0; k < 4; ++k) {
      DEMIAN_RETURN_IF_ERROR(CheckIndex(e, f, "eef_quat", q.source, q.indices[k]));
      comp[k] = Column(f, q.source, q.indices[k], from, an.n);
      usable = usable && !comp[k].empty();
    }
    if (usable) {
      // Smooth the components, then measure the angle from the segment's first orientation.
      // Sign flips (q and -q) are folded onto the first sample's hemisphere before smoothing.
      for (int64_t i = 1; i < an.n; ++i) {
        double dot = 0;
        for (int k = 0; k < 4; ++k) dot += comp[k][i] * comp[k][0];
        if (dot < 0) {
          for (int k = 0; k < 4; ++k) comp[k][i] = -comp[k][i];
        }
      }
      for (auto& c : comp) c = Smooth(c, an.window);
      std::vector<double> angle(an.n, 0.0);
      double q0[4] = {comp[0][0], comp[1][0], comp[2][0], comp[3][0]};
      double norm0 = std::sqrt(q0[0] * q0[0] + q0[1] * q0[1] + q0[2] * q0[2] + q0[3] * q0[3]);
      if (norm0 > 1e-9) {
        for (double& x : q0) x /= norm0;
        for (int64_t i = 0; i < an.n; ++i) {
          double qi[4] = {comp[0][i], comp[1][i], comp[2][i], comp[3][i]};
          double norm = std::sqrt(qi[0] * qi[0] + qi[1] * qi[1] + qi[2] * qi[2] + qi[3] * qi[3]);
          if (norm <= 1e-9) {
            angle[i] = i > 0 ? angle[i - 1] : 0;
            continue;
          }
          for (double& x : qi) x /= norm;
          angle[i] = AngleDegrees(q0, qi);
        }
        Channel c;
        c.pos_word = c.neg_word = "rotates";
        c.rotation = true;
        c.signal = std::move(angle);
        c.range = Range(c.signal);
        c.threshold = th.For(c.range, std::max(opt.rotation_degrees, 1e-6));
        an.channels.push_back(std::move(c));
      }
    }
  }
  an.source = MotionSource::kEndEffector;
  return Status::Ok();
}

Status AddJointChannels(const FrameData& f, int64_t from, const Embodiment& e, const Thresholds& th, Analysis& an) {
  for (const auto& j : e.joints) {
    if (e.gripper && e.gripper->source == "state" && e.gripper->index == j.index) continue;  // said as the gripper
    DEMIAN_RETURN_IF_ERROR(CheckIndex(e, f, "joint '" + j.name + "'", "state", j.index));
    std::string pos = j.positive_word.empty() ? "moves" : kinematic::CleanPhrase(j.positive_word, 40);
    std::string neg = j.negative_word.empty() ? "moves back" : kinematic::CleanPhrase(j.negative_word, 40);
    std::string display = kinematic::JointDisplayName(j.name, pos);
    std::string display_neg = kinematic::JointDisplayName(j.name, neg);
    if (display_neg.size() < display.size()) display = display_neg;
    Channel c;
    c.display = display;
    c.pos_verb = pos;
    c.neg_verb = neg;
    c.pos_word = display + " " + pos;
    c.neg_word = display + " " + neg;
    std::vector<double> raw = Column(f, "state", j.index, from, an.n);
    if (raw.empty()) raw.assign(an.n, 0.0);
    c.signal = Smooth(raw, an.window);
    c.range = Range(c.signal);
    c.threshold = th.For(c.range, th.min_displacement);
    an.channels.push_back(std::move(c));
  }
  an.source = MotionSource::kJoints;
  return Status::Ok();
}

// --- Analyse, step 2: the gripper's opening, state and events -------------------------------

// index < 0: a by-name gripper (generic preset) that this dataset's names did not resolve.
Status AnalyseGripper(const FrameData& f, int64_t from, int64_t to, const Embodiment& e, const KinematicOptions& opt,
                      Analysis& an) {
  if (!e.gripper || e.gripper->index < 0) return Status::Ok();
  const auto& g = *e.gripper;
  DEMIAN_RETURN_IF_ERROR(CheckIndex(e, f, "gripper", g.source, g.index));
  if (!(g.close_below < g.open_above)) {
    return Status::InvalidArgument(PresetName(e) + ": gripper close_below (" + std::to_string(g.close_below) +
                                   ") must be below open_above (" + std::to_string(g.open_above) + ")");
  }
  // One pass over the episode: with episode-range normalisation a per-frame call would rescan
  // it for every frame. Empty means the preset cannot read this episode's gripper at all.
  std::vector<double> all = e.GripperOpenings(f);
  if (all.empty() && !g.normalise_episode_range) {
    // Fixed normalisation fails as a whole on one non-finite sample; per frame it does not.
    all.assign(static_cast<size_t>(f.frames), std::numeric_limits<double>::quiet_NaN());
    for (int64_t i = from; i < to; ++i) {
      if (auto o = e.GripperOpening(f, i)) all[static_cast<size_t>(i)] = *o;
    }
  }
  std::vector<double> raw(an.n, std::numeric_limits<double>::quiet_NaN());
  double last = std::numeric_limits<double>::quiet_NaN();
  for (int64_t i = 0; i < an.n && static_cast<size_t>(from + i) < all.size(); ++i) {
    double o = all[static_cast<size_t>(from + i)];
    if (std::isfinite(o)) last = std::clamp(o, 0.0, 1.0);
    raw[i] = last;
  }
  double first = std::numeric_limits<double>::quiet_NaN();
  for (double x : raw) {
    if (std::isfinite(x)) {
      first = x;
      break;
    }
  }
  if (std::isfinite(first)) {
    for (double& x : raw) {
      if (!std::isfinite(x)) x = first;
    }
    an.has_gripper = true;
    an.opening = Smooth(raw, an.window);
    an.grip.resize(an.n);
    int state = an.opening[0] > g.open_above ? 1 : an.opening[0] < g.close_below ? -1 : 0;
    an.grip[0] = state;
    for (int64_t i = 1; i < an.n; ++i) {
      if (state != -1 && an.opening[i] < g.close_below) {
        state = -1;
        an.events.push_back({i, GripperEvent::kCloses, false});
      } else if (state != 1 && an.opening[i] > g.open_above) {
        state = 1;
        an.events.push_back({i, GripperEvent::kOpens, false});
      }
      an.grip[i] = state;
    }
    // Did a close stop on something? A measured opening that keeps the fingers apart (a cube
    // reads ~0.3) says so; one that reaches empty_grip_below closed on nothing (a gripper
    // closed to press a button). A commanded opening (source "action") cannot tell, so there
    // a close counts as a grasp.
    for (size_t k = 0; k < an.events.size(); ++k) {
      if (an.events[k].event != GripperEvent::kCloses) continue;
      if (g.source == "action") {
        an.events[k].grasped = true;
        continue;
      }
      int64_t end = k + 1 < an.events.size() ? an.events[k + 1].frame : an.n;
      double lowest = 1.0;
      for (int64_t i = an.events[k].frame; i < end; ++i) lowest = std::min(lowest, an.opening[i]);
      an.events[k].grasped = lowest >= opt.empty_grip_below;
    }
    auto first_open = std::find_if(an.events.begin(), an.events.end(),
                                   [](const Analysis::Event& ev) { return ev.event == GripperEvent::kOpens; });
    // Closed at the start, the first change can only be an opening.
    if (an.grip[0] < 0 && first_open == an.events.begin() && first_open != an.events.end()) {
      double lowest = *std::min_element(an.opening.begin(), an.opening.begin() + first_open->frame);
      an.holding_at_start = g.source == "action" || lowest >= opt.empty_grip_below;
    }
  }
  return Status::Ok();
}

// --- Analyse, step 3: strokes per channel, grouped into movements ---------------------------

std::vector<Stroke> ChannelStrokes(const Analysis& an, const KinematicOptions& opt) {
  std::vector<Stroke> strokes;
  for (size_t c = 0; c < an.channels.size(); ++c) {
    auto s = FindStrokes(an.channels[c].signal, an.channels[c].threshold, static_cast<int>(c));
    strokes.insert(strokes.end(), s.begin(), s.end());
  }
  if (an.source == MotionSource::kJoints && !strokes.empty()) {
    // Joint units differ between robots, so a joint's twitch is judged against the largest
    // joint movement of the segment rather than against an absolute floor alone.
    double largest = 0;
    for (const auto& s : strokes) largest = std::max(largest, s.amplitude);
    std::erase_if(strokes, [&](const Stroke& s) { return s.amplitude < opt.minor_axis_fraction * largest; });
  }
  std::sort(strokes.begin(), strokes.end(), [](const Stroke& x, const Stroke& y) {
    return x.a != y.a ? x.a < y.a : x.channel < y.channel;
  });
  return strokes;
}

std::vector<std::vector<Stroke>> GroupStrokes(const std::vector<Stroke>& strokes, const Analysis& an) {
  std::vector<std::vector<Stroke>> groups;
  int64_t group_a = 0, group_b = 0;
  for (const Stroke& s : strokes) {
    bool join = false;
    if (!groups.empty()) {
      const auto& g = groups.back();
      bool same_channel = std::any_of(g.begin(), g.end(), [&](const Stroke& x) { return x.channel == s.channel; });
      bool event_between = std::any_of(an.events.begin(), an.events.end(),
                                       [&](const auto& ev) { return ev.frame > group_a && ev.frame <= s.a; });
      int64_t overlap = std::min(group_b, s.b) - s.a;
      int64_t shorter = std::max<int64_t>(1, std::min(s.b - s.a, group_b - group_a));
      join = !same_channel && !event_between && overlap > 0 &&
             static_cast<double>(overlap) >= kGroupOverlap * static_cast<double>(shorter);
    }
    if (join) {
      groups.back().push_back(s);
      group_b = std::max(group_b, s.b);
    } else {
      groups.push_back({s});
      group_a = s.a;
      group_b = s.b;
    }
  }
  return groups;
}

// --- Analyse, step 4: movements and gripper events in time order, as phases -----------------

void OrderPhases(const std::vector<std::vector<Stroke>>& groups, int64_t from, const KinematicOptions& opt,
                 Analysis& an) {
  struct Timed {
    int64_t key;
    int order;  // movements before gripper events at the same frame
    MotionPhase phase;
  };
  std::vector<Timed> timed;
  for (const auto& g : groups) {
    double largest = 0;
    for (const auto& s : g) {
      if (!an.channels[s.channel].rotation) largest = std::max(largest, s.amplitude / (an.source == MotionSource::kJoints ? std::max(an.channels[s.channel].range, 1e-12) : 1.0));
    }
    std::vector<Stroke> kept;
    for (const auto& s : g) {
      const Channel& c = an.channels[s.channel];
      double size = an.source == MotionSource::kJoints ? s.amplitude / std::max(c.range, 1e-12) : s.amplitude;
      if (c.rotation || size >= opt.minor_axis_fraction * largest) kept.push_back(s);
    }
    if (an.source == MotionSource::kJoints && kept.size() > kJointsPerPhase) {
      std::sort(kept.begin(), kept.end(), [&](const Stroke& x, const Stroke& y) {
        return x.amplitude / std::max(an.channels[x.channel].range, 1e-12) >
               y.amplitude / std::max(an.channels[y.channel].range, 1e-12);
      });
      kept.resize(kJointsPerPhase);
    }
    std::sort(kept.begin(), kept.end(), [](const Stroke& x, const Stroke& y) { return x.channel < y.channel; });
    MotionPhase p;
    int64_t a = an.n, b = 0;
    for (const auto& s : kept) {
      const Channel& c = an.channels[s.channel];
      p.words.push_back(s.sign > 0 ? c.pos_word : c.neg_word);
      a = std::min(a, s.a);
      b = std::max(b, s.b);
    }
    for (const auto& s : g) a = std::min(a, s.a);
    p.from = from + a;
    p.to = from + b + 1;
    timed.push_back({a, 0, std::move(p)});
  }
  for (const auto& ev : an.events) {
    MotionPhase p;
    p.from = from + ev.frame;
    p.to = from + ev.frame + 1;
    p.gripper_event = ev.event;
    p.grasped = ev.grasped;
    timed.push_back({ev.frame, 1, std::move(p)});
  }
  std::stable_sort(timed.begin(), timed.end(), [](const Timed& x, const Timed& y) {
    return x.key != y.key ? x.key < y.key : x.order < y.order;
  });
  for (auto& t : timed) {
    if (!an.phases.empty() && t.phase.gripper_event == GripperEvent::kNone &&
        an.phases.back().gripper_event == GripperEvent::kNone && an.phases.back().words == t.phase.words) {
      an.phases.back().to = std::max(an.phases.back().to, t.phase.to);  // the same movement, resumed
      continue;
    }
    an.phases.push_back(std::move(t.phase));
  }
}
}  // namespace

Result<Analysis> kinematic::Analyse(const FrameData& f, int64_t from, int64_t to, const Embodiment& e, double fps,
                                    const KinematicOptions& opt) {
  if (from < 0 || to > f.frames || from >= to) {
    return Status::InvalidArgument("frame range [" + std::to_string(from) + ", " + std::to_string(to) +
                                   ") is not inside the episode's " + std::to_string(f.frames) + " frames");
  }
  Analysis an;
  an.from = from;
  an.n = to - from;
  if (!(fps > 0) || !std::isfinite(fps)) fps = opt.fallback_fps > 0 ? opt.fallback_fps : 30.0;
  const double seconds = std::isfinite(e.smoothing_seconds) && e.smoothing_seconds > 0 ? e.smoothing_seconds : 0;
  an.window = static_cast<int>(std::clamp<double>(std::lround(seconds * fps), 1.0, static_cast<double>(an.n)));
  Thresholds th;
  th.fraction = std::isfinite(e.motion_fraction) && e.motion_fraction > 0 ? e.motion_fraction : 0;
  th.min_displacement = std::isfinite(e.min_displacement) && e.min_displacement > 0 ? e.min_displacement : 0;

  if (e.eef_pos) {
    DEMIAN_RETURN_IF_ERROR(AddEndEffectorChannels(f, from, e, opt, th, an));
  } else if (!e.joints.empty()) {
    DEMIAN_RETURN_IF_ERROR(AddJointChannels(f, from, e, th, an));
  }
  DEMIAN_RETURN_IF_ERROR(AnalyseGripper(f, from, to, e, opt, an));

  if (an.channels.empty()) {
    if (an.has_gripper) {
      an.source = MotionSource::kGripperOnly;
    } else {
      an.source = MotionSource::kNone;
      an.reason = PresetName(e) +
                  " names no end-effector, joints or gripper, so there is no proprioception to describe "
                  "(a human or camera-only recording)";
      return an;
    }
  }

  OrderPhases(GroupStrokes(ChannelStrokes(an, opt), an), from, opt, an);
  return an;
}

}  // namespace demian::backend
