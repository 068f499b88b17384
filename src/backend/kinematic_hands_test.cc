// Tests of the kinematic annotator's hand wording (embodiments with `hands`, EgoVerse) on
// scripted hand tracks whose ground truth is known, with the robot wording left untouched.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "backend/kinematic.h"
#include "backend/reply.h"

namespace demian::backend {
namespace {
namespace kinematic_hands_test {

using dataset::Embodiment;
using dataset::FrameData;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The EgoVerse state layout: left pose 0-6, right pose 7-13, head pose 14-20, each x, y, z,
// qw, qx, qy, qz. The head looks along world +x (z up): camera forward = world +x, camera up =
// world +z, camera left = world +y.
struct Track {
  std::vector<std::array<double, 3>> left, right;
};

FrameData Frames(const Track& t, double fps = 30, bool head = true) {
  FrameData f;
  f.frames = static_cast<int64_t>(t.right.size());
  f.state_dim = 21;
  f.state.assign(static_cast<size_t>(f.frames) * 21, kNaN);
  for (int64_t i = 0; i < f.frames; ++i) {
    f.timestamp.push_back(static_cast<double>(i) / fps);
    double* row = f.state.data() + i * 21;
    for (int k = 0; k < 3; ++k) {
      row[k] = t.left[i][k];
      row[7 + k] = t.right[i][k];
    }
    row[3] = row[10] = 1.0;
    row[4] = row[5] = row[6] = row[11] = row[12] = row[13] = 0.0;
    if (head) {
      const double h[7] = {0, 0, 1.6, 0.5, -0.5, 0.5, -0.5};
      std::copy(h, h + 7, row + 14);
    }
  }
  return f;
}

Embodiment Hands(bool head = true) {
  Embodiment e;
  e.name = "egoverse_hands";
  e.hands = {{"left", {"state", {0, 1, 2}}}, {"right", {"state", {7, 8, 9}}}};
  if (head) e.head = dataset::HeadSpec{{"state", {14, 15, 16}}, {"state", {18, 19, 20, 17}}};
  e.min_displacement = 0.03;
  return e;
}

double Ease(int64_t i, int64_t i0, int64_t i1, double a, double b) {
  if (i <= i0) return a;
  if (i >= i1) return b;
  double s = static_cast<double>(i - i0) / static_cast<double>(i1 - i0);
  return a + (b - a) * s * s * (3 - 2 * s);
}

// Right hand: reach forward (world +x) over 0-49, lift (world +z) over 50-99, come back over
// 100-149. Left hand still.
Track ReachLiftReturn() {
  Track t;
  for (int64_t i = 0; i < 150; ++i) {
    double x = i < 100 ? Ease(i, 0, 49, 0.3, 0.6) : Ease(i, 100, 149, 0.6, 0.3);
    t.right.push_back({x, -0.2, Ease(i, 50, 99, 1.0, 1.3)});
    t.left.push_back({0.3, 0.2, 0.9});
  }
  return t;
}

std::string Motion(const FrameData& f, int64_t from, int64_t to, const Embodiment& e, int max_sentences = 2) {
  DescribeOptions opt;
  opt.max_sentences = max_sentences;
  auto m = DescribeMotion(f, from, to, e, 30, opt);
  EXPECT_TRUE(m.ok()) << m.status().ToString();
  if (!m.ok()) return "";
  EXPECT_TRUE(m->available) << m->unavailable_reason;
  EXPECT_EQ(m->source, MotionSource::kHands);
  EXPECT_FALSE(m->gripper_read);
  EXPECT_LE(CountSentences(m->text), max_sentences) << m->text;
  EXPECT_EQ(m->text.find("gripper"), std::string::npos) << m->text;
  return m->text;
}

TEST(KinematicHands, ReachLiftAndReturnInTheCameraFrame) {
  FrameData f = Frames(ReachLiftReturn());
  Embodiment e = Hands();
  // Over the whole clip the right hand ends 30 cm higher than it started: the hands are farther apart.
  EXPECT_EQ(Motion(f, 0, 150, e),
            "The right hand reaches forward, then lifts, then moves back toward the body. The left hand stays still, "
            "as the hands move apart.");
  EXPECT_EQ(Motion(f, 0, 60, e), "The right hand reaches forward. The left hand stays still.");
  EXPECT_EQ(Motion(f, 60, 100, e), "The right hand lifts. The left hand stays still.");
  EXPECT_EQ(Motion(f, 100, 150, e, 1), "The right hand moves back toward the body while the left hand stays still.");
}

TEST(KinematicHands, SidewaysDownAndTowardEachOther) {
  Track t;
  for (int64_t i = 0; i < 90; ++i) {
    // Right hand moves to the wearer's left (world +y) and down, toward the still left hand.
    t.right.push_back({0.4, Ease(i, 10, 80, -0.3, 0.1), Ease(i, 10, 80, 1.1, 0.95)});
    t.left.push_back({0.4, 0.2, 0.95});
  }
  std::string text = Motion(Frames(t), 0, 90, Hands());
  EXPECT_NE(text.find("The right hand lowers and moves to the left"), std::string::npos) << text;
  EXPECT_NE(text.find("as the hands move toward each other"), std::string::npos) << text;
}

TEST(KinematicHands, TheHeadFrameDecidesTheDirections) {
  // The same world motion (+x) seen by a wearer facing world +y is a move to the right.
  Track t = ReachLiftReturn();
  FrameData f = Frames(t);
  // Facing +y: camera forward = world +y, right = world +x, down = world -z.
  // R columns (0,?..): x_cam = (1,0,0), y_cam = (0,0,-1), z_cam = (0,1,0); q (w,x,y,z) = (sqrt(.5), -sqrt(.5), 0, 0).
  for (int64_t i = 0; i < f.frames; ++i) {
    f.state[i * 21 + 17] = std::sqrt(0.5);
    f.state[i * 21 + 18] = -std::sqrt(0.5);
    f.state[i * 21 + 19] = 0;
    f.state[i * 21 + 20] = 0;
  }
  EXPECT_EQ(Motion(f, 0, 50, Hands()), "The right hand moves to the right. The left hand stays still.");
}

TEST(KinematicHands, UntrackedFramesAndHands) {
  Track t = ReachLiftReturn();
  FrameData f = Frames(t);
  // The left hand is missing (sentinel read as NaN) for the whole episode; the right hand for a
  // few frames mid-reach: neither is a motion.
  for (int64_t i = 0; i < f.frames; ++i) {
    for (int k = 0; k < 7; ++k) f.state[i * 21 + k] = kNaN;
  }
  for (int64_t i = 20; i < 25; ++i) {
    for (int k = 7; k < 14; ++k) f.state[i * 21 + k] = kNaN;
  }
  EXPECT_EQ(Motion(f, 0, 60, Hands()), "The right hand reaches forward. The left hand is not tracked.");
  for (int64_t i = 0; i < f.frames; ++i) {
    for (int k = 7; k < 14; ++k) f.state[i * 21 + k] = kNaN;
  }
  auto m = DescribeMotion(f, 0, 60, Hands(), 30, {});
  ASSERT_TRUE(m.ok());
  EXPECT_FALSE(m->available);
  EXPECT_NE(m->unavailable_reason.find("no hand is tracked"), std::string::npos);
}

TEST(KinematicHands, PoseAtTheEnd) {
  FrameData f = Frames(ReachLiftReturn());
  DescribeOptions opt;
  auto p = DescribeArmPose(f, 0, 100, Hands(), 30, opt);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  ASSERT_TRUE(p->available);
  EXPECT_EQ(p->text, "The left hand ends about where it started. The right hand ends higher and farther forward than it started.");
  EXPECT_EQ(p->text.find("gripper"), std::string::npos);
}

TEST(KinematicHands, WithoutAHeadPoseTheRecordedAxesAreUsed) {
  Embodiment e = Hands(false);
  e.pos_x = "east";
  e.neg_x = "west";
  FrameData f = Frames(ReachLiftReturn(), 30, false);
  std::string text = Motion(f, 0, 60, e);
  EXPECT_EQ(text, "The right hand moves east. The left hand stays still.");
}

TEST(KinematicHands, BadIndicesAreErrors) {
  Embodiment e = Hands();
  e.hands[1].pos.indices = {7, 8, 40};
  auto m = DescribeMotion(Frames(ReachLiftReturn()), 0, 60, e, 30, {});
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("right hand index 40"), std::string::npos) << m.status().message();
}

TEST(KinematicHands, BackendAnswersEveryAspectWithoutAGripper) {
  FrameData f = Frames(ReachLiftReturn());
  Embodiment e = Hands();
  auto be = MakeKinematicBackend();
  ASSERT_TRUE(be.ok());
  segment::Segment seg;
  seg.id = "s";
  seg.from = 0;
  seg.to = 60;
  seg.task = "fold the towel";
  seg.label = "reach for the towel";
  seg.next_label = "lift the towel";
  seg.primitive_count = 3;
  seg.strategy = segment::Strategy::kLabels;
  AnnotationRequest req;
  req.segment = &seg;
  req.frames = &f;
  req.embodiment = &e;
  req.aspects = {"physical_motion", "arm_pose", "reasoning", "scene_composition"};
  req.max_sentences = 2;
  AnnotationReply reply;
  (*be)->Submit(req, [&](AnnotationReply r) { reply = std::move(r); });
  EXPECT_EQ(reply.results["physical_motion"].status, AnnotationStatus::kOk);
  EXPECT_EQ(reply.results["physical_motion"].text, "The right hand reaches forward. The left hand stays still.");
  EXPECT_EQ(reply.results["arm_pose"].status, AnnotationStatus::kOk);
  EXPECT_EQ(reply.results["reasoning"].status, AnnotationStatus::kOk);
  EXPECT_EQ(reply.results["scene_composition"].status, AnnotationStatus::kUnavailable);
  for (auto& [aspect, r] : reply.results) EXPECT_EQ(r.text.find("gripper"), std::string::npos) << aspect << ": " << r.text;
}

}  // namespace kinematic_hands_test
}  // namespace
}  // namespace demian::backend
