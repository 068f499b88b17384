// kinematic_motion.cc — the physical_motion caption: the phases of an Analysis of the segment's
// proprioception (kinematic_analysis.h: movements and gripper events in time order) told as
// clauses within the sentence budget, or summarised when there are too many.

#include <algorithm>
#include <string>
#include <vector>

#include "backend/kinematic.h"
#include "backend/kinematic_analysis.h"
#include "backend/kinematic_internal.h"

namespace demian::backend {

const char* GripperEventName(GripperEvent e) {
  switch (e) {
    case GripperEvent::kCloses: return "closes";
    case GripperEvent::kOpens: return "opens";
    case GripperEvent::kNone: break;
  }
  return "";
}

namespace {

using dataset::Embodiment;
using kinematic::Analyse;
using kinematic::Analysis;
using kinematic::AsSentence;
using kinematic::JoinList;

constexpr size_t kClausesPerSentence = 4;

std::string CountWord(size_t k) {
  if (k == 1) return "once";
  if (k == 2) return "twice";
  return std::to_string(k) + " times";
}

// Consecutive movements merged into one (their words, first occurrence order), gripper events
// kept: what a caption of a long clip can still say in a few clauses.
std::vector<MotionPhase> CollapseMovements(const std::vector<MotionPhase>& phases) {
  std::vector<MotionPhase> out;
  for (const auto& p : phases) {
    if (p.gripper_event == GripperEvent::kNone && !out.empty() && out.back().gripper_event == GripperEvent::kNone) {
      for (const auto& w : p.words) {
        if (std::find(out.back().words.begin(), out.back().words.end(), w) == out.back().words.end()) {
          out.back().words.push_back(w);
        }
      }
      out.back().to = p.to;
      continue;
    }
    out.push_back(p);
  }
  return out;
}

// One-sentence summary for clips with more steps than the sentence budget can carry.
std::string SummaryText(const std::vector<MotionPhase>& phases) {
  std::vector<std::string> words;
  size_t closes = 0, opens = 0;
  for (const auto& p : phases) {
    if (p.gripper_event == GripperEvent::kCloses) ++closes;
    if (p.gripper_event == GripperEvent::kOpens) ++opens;
    for (const auto& w : p.words) {
      if (std::find(words.begin(), words.end(), w) == words.end() && words.size() < 4) words.push_back(w);
    }
  }
  std::vector<std::string> grip;
  if (closes) grip.push_back("closing " + CountWord(closes));
  if (opens) grip.push_back("opening " + CountWord(opens));
  std::string text = words.empty() ? "The gripper holds its position" : "The gripper moves " + JoinList(words);
  if (!grip.empty()) text += ", " + JoinList(grip);
  return AsSentence(text);
}

// Splits n clauses over at most max_sentences sentences: index of the first clause of sentence 2
// (n when everything fits in one).
size_t SplitPoint(size_t n, int max_sentences) {
  if (max_sentences < 2 || n <= 3) return n;
  return (n + 1) / 2;
}

std::string GripperStay(const Analysis& an) {
  if (!an.has_gripper) return "";
  int s = an.grip.back();
  return s > 0 ? "open" : s < 0 ? "closed" : "partly open";
}

std::string CartesianText(const Analysis& an, const Embodiment& e, const DescribeOptions& opt) {
  std::vector<MotionPhase> phases = an.phases;
  const size_t budget = kClausesPerSentence * static_cast<size_t>(std::max(1, opt.max_sentences));
  if (phases.size() > budget) phases = CollapseMovements(phases);
  if (phases.size() > budget) return SummaryText(phases);
  if (phases.empty()) {
    std::string stay = GripperStay(an);
    return AsSentence("The gripper holds its position" + (stay.empty() ? "" : ", staying " + stay));
  }

  bool holding = an.holding_at_start;
  bool mentioned = false;
  const size_t split = SplitPoint(phases.size(), opt.max_sentences);
  std::vector<std::string> first, second;
  for (size_t i = 0; i < phases.size(); ++i) {
    if (i == split) mentioned = false;  // a new sentence names the object again
    const MotionPhase& p = phases[i];
    auto ref = [&]() {
      std::string r = mentioned ? "it" : opt.object;
      mentioned = true;
      return r;
    };
    std::string clause;
    if (p.gripper_event == GripperEvent::kCloses) {
      clause = p.grasped ? "closes on " + ref() : "closes";
      holding = p.grasped;
    } else if (p.gripper_event == GripperEvent::kOpens) {
      clause = holding ? "opens to release " + ref() : "opens";
      holding = false;
    } else {
      std::vector<std::string> moves;
      bool rotates = false;
      for (const auto& w : p.words) {
        if (w == "rotates") {
          rotates = true;
        } else {
          moves.push_back(w);
        }
      }
      auto front = [&](const std::string& word) {
        std::vector<std::string> ordered{word};
        for (const auto& m : moves) {
          if (m != word) ordered.push_back(m);
        }
        return JoinList(ordered);
      };
      bool up = std::find(moves.begin(), moves.end(), e.pos_z) != moves.end();
      bool down = std::find(moves.begin(), moves.end(), e.neg_z) != moves.end();
      if (holding) {
        if (moves.empty()) {
          clause = "rotates " + ref();
        } else if (up) {
          clause = "lifts " + ref() + " " + front(e.pos_z);
        } else if (down) {
          clause = "lowers " + ref() + " " + front(e.neg_z);
        } else {
          clause = "carries " + ref() + " " + JoinList(moves);
        }
      } else if (moves.empty()) {
        clause = "rotates";
      } else {
        clause = "moves " + JoinList(moves);
        bool approach = i + 1 < phases.size() && phases[i + 1].gripper_event == GripperEvent::kCloses &&
                        phases[i + 1].grasped;
        if (approach && i + 1 != split) {
          clause += " to " + opt.object;
          mentioned = true;
        }
      }
      if (rotates && !moves.empty()) clause += " while rotating";
    }
    (i < split ? first : second).push_back(clause);
  }
  std::string text = AsSentence("The gripper " + JoinList(first, true));
  if (!second.empty()) text += " " + AsSentence("It then " + JoinList(second, true));
  return text;
}

std::string JoinThen(const std::vector<std::string>& clauses) {
  std::string out;
  for (size_t i = 0; i < clauses.size(); ++i) out += (i ? ", then " : "") + clauses[i];
  return out;
}

std::string JointPhrase(const MotionPhase& p) {
  std::vector<std::string> parts;
  for (const auto& w : p.words) parts.push_back("the " + w);
  if (parts.size() == 2) return parts[0] + " while " + parts[1];
  return JoinList(parts);
}

// The joint that a movement word belongs to ("shoulder pans left" -> "shoulder").
std::string JointOf(const Analysis& an, const std::string& word) {
  for (const auto& c : an.channels) {
    if (word == c.pos_word || word == c.neg_word) return c.display;
  }
  return word;
}

// "the shoulder, the elbow and the wrist move" for a run of movements too long to tell apart.
std::string JointsMove(const Analysis& an, const std::vector<MotionPhase>& run, size_t begin, size_t end) {
  std::vector<std::string> joints;
  for (size_t i = begin; i < end; ++i) {
    for (const auto& w : run[i].words) {
      std::string j = "the " + JointOf(an, w);
      if (std::find(joints.begin(), joints.end(), j) == joints.end()) joints.push_back(j);
    }
  }
  if (joints.size() > 4) {
    joints.resize(3);
    joints.push_back("other joints");
  }
  return JoinList(joints) + (joints.size() == 1 ? " moves" : " move");
}

std::string JointText(const Analysis& an, const DescribeOptions& opt) {
  const std::vector<MotionPhase>& phases = an.phases;
  const size_t budget = kClausesPerSentence * static_cast<size_t>(std::max(1, opt.max_sentences));
  if (phases.empty()) {
    std::string stay = GripperStay(an);
    return AsSentence("The arm holds its pose" + (stay.empty() ? "" : " and the gripper stays " + stay));
  }
  std::vector<std::string> clauses;
  const bool collapse = phases.size() > budget;
  size_t closes = 0, opens = 0;
  for (size_t i = 0; i < phases.size();) {
    const MotionPhase& p = phases[i];
    if (p.gripper_event != GripperEvent::kNone) {
      clauses.push_back(std::string("the gripper ") + GripperEventName(p.gripper_event));
      (p.gripper_event == GripperEvent::kCloses ? closes : opens)++;
      ++i;
      continue;
    }
    size_t j = i + 1;
    while (collapse && j < phases.size() && phases[j].gripper_event == GripperEvent::kNone) ++j;
    clauses.push_back(j - i == 1 ? JointPhrase(p) : JointsMove(an, phases, i, j));
    i = j;
  }
  if (clauses.size() > budget) {
    std::string text = JointsMove(an, phases, 0, phases.size());
    std::vector<std::string> grip;
    if (closes) grip.push_back("closes " + CountWord(closes));
    if (opens) grip.push_back("opens " + CountWord(opens));
    if (!grip.empty()) text += " while the gripper " + JoinList(grip);
    return AsSentence("Over many movements " + text);
  }
  const size_t split = SplitPoint(clauses.size(), opt.max_sentences);
  std::vector<std::string> first(clauses.begin(), clauses.begin() + split), second(clauses.begin() + split, clauses.end());
  std::string text = AsSentence(JoinThen(first));
  if (!second.empty()) text += " " + AsSentence("After that, " + JoinThen(second));
  return text;
}

std::string GripperOnlyText(const Analysis& an, const DescribeOptions& opt) {
  std::vector<std::string> clauses;
  size_t closes = 0, opens = 0;
  for (const auto& p : an.phases) {
    if (p.gripper_event == GripperEvent::kNone) continue;
    clauses.push_back(GripperEventName(p.gripper_event));
    (p.gripper_event == GripperEvent::kCloses ? closes : opens)++;
  }
  if (clauses.empty()) return AsSentence("The gripper stays " + GripperStay(an));
  if (clauses.size() > kClausesPerSentence) {
    std::vector<std::string> parts;
    if (closes) parts.push_back("closes " + CountWord(closes));
    if (opens) parts.push_back("opens " + CountWord(opens));
    return AsSentence("The gripper " + JoinList(parts));
  }
  return AsSentence("The gripper " + JoinList(clauses, true));
}

}  // namespace

Result<MotionSummary> DescribeMotion(const dataset::FrameData& frames, int64_t from, int64_t to,
                                     const dataset::Embodiment& embodiment, double fps, const DescribeOptions& options) {
  if (!embodiment.hands.empty()) return kinematic::DescribeHandMotion(frames, from, to, embodiment, fps, options);
  DEMIAN_ASSIGN_OR_RETURN(Analysis an, Analyse(frames, from, to, embodiment, fps, options.kinematic));
  MotionSummary out;
  out.source = an.source;
  if (an.source == MotionSource::kNone) {
    out.unavailable_reason = an.reason;
    return out;
  }
  out.available = true;
  out.phases = an.phases;
  out.gripper_read = an.has_gripper;
  out.holding_at_start = an.holding_at_start;
  DescribeOptions opt = options;
  if (opt.max_sentences < 1) opt.max_sentences = 1;
  if (opt.object.empty()) opt.object = "the object";
  switch (an.source) {
    case MotionSource::kEndEffector: out.text = CartesianText(an, embodiment, opt); break;
    case MotionSource::kJoints: out.text = JointText(an, opt); break;
    case MotionSource::kGripperOnly: out.text = GripperOnlyText(an, opt); break;
    case MotionSource::kNone:
    case MotionSource::kHands: break;  // hands never reach Analyse: DescribeHandMotion
  }
  return out;
}

}  // namespace demian::backend
