// Tests of the kinematic annotator against scripted motions whose ground truth is known.

#include "backend/kinematic.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "backend/kinematic_internal.h"
#include "backend/reply.h"

namespace demian::backend {
namespace {
namespace kinematic_test {

using dataset::EpisodeMeta;
using dataset::Embodiment;
using dataset::FrameData;

// The simplest sentence splitter a consumer might use: a terminator followed by space or the end.
int StrictSentences(const std::string& t) {
  int n = 0;
  for (size_t i = 0; i < t.size(); ++i) {
    if ((t[i] == '.' || t[i] == '!' || t[i] == '?') && (i + 1 == t.size() || t[i + 1] == ' ')) ++n;
  }
  return n;
}

void ExpectCaption(const std::string& text, int max_sentences) {
  ASSERT_FALSE(text.empty());
  EXPECT_TRUE(std::isupper(static_cast<unsigned char>(text[0]))) << text;
  EXPECT_EQ(text.back(), '.') << text;
  EXPECT_LE(StrictSentences(text), max_sentences) << text;
  EXPECT_GE(StrictSentences(text), 1) << text;
  EXPECT_EQ(StrictSentences(text), CountSentences(text)) << text;
}

// A scripted arm: state = [x, y, z, gripper opening], 20 fps, smooth (cosine) moves.
class Script {
 public:
  explicit Script(double fps = 20, double grip = 1.0) : fps_(fps), grip_(grip) { Push(); }

  Script& Move(double dx, double dy, double dz, double seconds) { return Go(dx, dy, dz, grip_, seconds); }
  Script& Grip(double target, double seconds) { return Go(0, 0, 0, target - grip_, seconds, true); }
  Script& Hold(double seconds) { return Go(0, 0, 0, 0, seconds); }
  Script& Rotate(double degrees_about_z, double seconds) {
    int n = Steps(seconds);
    double start = yaw_;
    for (int i = 1; i <= n; ++i) {
      yaw_ = start + Ease(static_cast<double>(i) / n) * degrees_about_z;
      Push();
    }
    return *this;
  }
  // Uniform jitter of +-pos on the position and +-grip on the gripper, fixed seed.
  Script& Noise(double pos, double grip, unsigned seed = 7) {
    pos_noise_ = pos;
    grip_noise_ = grip;
    seed_ = seed;
    return *this;
  }

  FrameData Frames() const {
    FrameData f;
    f.frames = static_cast<int64_t>(rows_.size());
    f.state_dim = 8;
    std::mt19937 rng(seed_);
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    for (size_t i = 0; i < rows_.size(); ++i) {
      f.timestamp.push_back(static_cast<double>(i) / fps_);
      const auto& r = rows_[i];
      for (int k = 0; k < 3; ++k) f.state.push_back(r[k] + pos_noise_ * unit(rng));
      f.state.push_back(std::clamp(r[3] + grip_noise_ * unit(rng), 0.0, 1.0));
      double half = r[4] * M_PI / 360.0;  // quaternion (x, y, z, w) about z
      f.state.push_back(0);
      f.state.push_back(0);
      f.state.push_back(std::sin(half));
      f.state.push_back(std::cos(half));
    }
    return f;
  }
  int64_t frames() const { return static_cast<int64_t>(rows_.size()); }

 private:
  static double Ease(double u) { return 0.5 - 0.5 * std::cos(M_PI * u); }
  int Steps(double seconds) const { return std::max(1, static_cast<int>(std::lround(seconds * fps_))); }
  Script& Go(double dx, double dy, double dz, double dg, double seconds, bool grip_only = false) {
    int n = Steps(seconds);
    double x0 = x_, y0 = y_, z0 = z_, g0 = grip_;
    for (int i = 1; i <= n; ++i) {
      double u = Ease(static_cast<double>(i) / n);
      x_ = x0 + u * dx;
      y_ = y0 + u * dy;
      z_ = z0 + u * dz;
      if (grip_only) grip_ = g0 + u * dg;
      Push();
    }
    return *this;
  }
  void Push() { rows_.push_back({x_, y_, z_, grip_, yaw_}); }

  double fps_;
  double grip_;
  double x_ = 0.4, y_ = 0.0, z_ = 0.3, yaw_ = 0;
  double pos_noise_ = 0, grip_noise_ = 0;
  unsigned seed_ = 7;
  std::vector<std::array<double, 5>> rows_;
};

Embodiment Arm(bool with_quat = false) {
  Embodiment e;
  e.name = "scripted_arm";
  e.eef_pos = dataset::VectorRef{"state", {0, 1, 2}};
  if (with_quat) e.eef_quat = dataset::VectorRef{"state", {4, 5, 6, 7}};
  dataset::GripperSpec g;
  g.source = "state";
  g.index = 3;
  g.open_value = 1.0;
  g.closed_value = 0.0;
  e.gripper = g;
  return e;
}

// Phases as compact strings: "forward+down", "closes", ...
std::vector<std::string> Steps(const MotionSummary& m) {
  std::vector<std::string> out;
  for (const auto& p : m.phases) {
    if (p.gripper_event != GripperEvent::kNone) {
      out.push_back(GripperEventName(p.gripper_event));
      continue;
    }
    std::string s;
    for (const auto& w : p.words) s += (s.empty() ? "" : "+") + w;
    out.push_back(s);
  }
  return out;
}

// The script of the brief: forward + down 0.2 m, close, lift 0.15 m, move left, open.
Script PickMoveRelease() {
  Script s;
  // The fingers stop at 0.3 on the cube.
  s.Hold(0.5).Move(0.2, 0, -0.2, 1.5).Hold(0.3).Grip(0.3, 0.5).Hold(0.3).Move(0, 0, 0.15, 1.0).Hold(0.2);
  s.Move(0, 0.2, 0, 1.2).Hold(0.3).Grip(1.0, 0.5).Hold(0.5);
  return s;
}

MotionSummary Describe(const FrameData& f, const Embodiment& e, DescribeOptions opt = {}) {
  auto m = DescribeMotion(f, 0, f.frames, e, 20, opt);
  EXPECT_TRUE(m.ok()) << m.status().ToString();
  return m.ok() ? *m : MotionSummary{};
}

TEST(KinematicMotion, ScriptedPickMoveReleaseInOrder) {
  FrameData f = PickMoveRelease().Frames();
  DescribeOptions opt;
  opt.object = "the cube";
  MotionSummary m = Describe(f, Arm(), opt);
  ASSERT_TRUE(m.available);
  EXPECT_EQ(m.source, MotionSource::kEndEffector);
  EXPECT_EQ(Steps(m), (std::vector<std::string>{"forward+down", "closes", "up", "left", "opens"}));
  EXPECT_EQ(m.text,
            "The gripper moves forward and down to the cube, closes on it, and lifts it up. "
            "It then carries the cube left and opens to release it.");
  ExpectCaption(m.text, 2);
  // Phases are in time order and inside the clip.
  for (size_t i = 1; i < m.phases.size(); ++i) EXPECT_LE(m.phases[i - 1].from, m.phases[i].from);
  EXPECT_GE(m.phases.front().from, 0);
  EXPECT_LE(m.phases.back().to, f.frames);
}

TEST(KinematicMotion, JitterAndGripperNoiseAddNothing) {
  FrameData clean = PickMoveRelease().Frames();
  FrameData noisy = PickMoveRelease().Noise(0.003, 0.1).Frames();
  MotionSummary a = Describe(clean, Arm());
  MotionSummary b = Describe(noisy, Arm());
  EXPECT_EQ(Steps(a), Steps(b));
  EXPECT_EQ(a.text, b.text);
}

TEST(KinematicMotion, StillArmWithNoiseHasNoWordsOrEvents) {
  // A gripper resting half open with +-0.12 noise, an arm with +-3 mm jitter.
  Script s(20, 0.5);
  s.Hold(6.0).Noise(0.003, 0.12, 11);
  MotionSummary m = Describe(s.Frames(), Arm());
  ASSERT_TRUE(m.available);
  EXPECT_TRUE(m.phases.empty()) << ::testing::PrintToString(Steps(m));
  EXPECT_EQ(m.text, "The gripper holds its position, staying partly open.");
  // Started open, it stays "open" at 0.5: hysteresis keeps the last state inside the band.
  Script t;
  t.Grip(0.5, 0.5).Hold(4.0).Noise(0.003, 0.12, 11);
  EXPECT_EQ(Describe(t.Frames(), Arm()).text, "The gripper holds its position, staying open.");
}

TEST(KinematicMotion, GripperHysteresisGivesOneEventPerChange) {
  // The gripper closes to 0.3 (just under close_below) and jitters by +-0.1 there: a threshold
  // without hysteresis would flicker between closed and open.
  Script s;
  s.Hold(0.5).Grip(0.3, 0.5).Hold(3.0).Grip(1.0, 0.5).Hold(0.5).Noise(0.0, 0.1, 3);
  MotionSummary m = Describe(s.Frames(), Arm());
  EXPECT_EQ(Steps(m), (std::vector<std::string>{"closes", "opens"}));
}

TEST(KinematicMotion, RotationAboveThresholdIsNamed) {
  Script big;
  big.Hold(0.5).Rotate(45, 1.5).Hold(0.5);
  MotionSummary m = Describe(big.Frames(), Arm(/*with_quat=*/true));
  EXPECT_EQ(Steps(m), (std::vector<std::string>{"rotates"}));
  EXPECT_EQ(m.text, "The gripper rotates.");

  Script small;
  small.Hold(0.5).Rotate(10, 1.5).Hold(0.5);
  EXPECT_TRUE(Describe(small.Frames(), Arm(true)).phases.empty());
}

TEST(KinematicMotion, SmallSagDuringLongReachIsNotNamed) {
  Embodiment e = Arm();
  e.min_displacement = 0.005;  // so that only the relative rule can drop the sag
  Script s;
  s.Hold(0.3).Move(0.25, 0, -0.01, 1.5).Hold(0.3);
  EXPECT_EQ(Steps(Describe(s.Frames(), e)), (std::vector<std::string>{"forward"}));
  // A 3 cm sidestep during a 30 cm reach is real motion and is named.
  Script t;
  t.Hold(0.3).Move(0.30, -0.03, 0, 1.5).Hold(0.3);
  EXPECT_EQ(Steps(Describe(t.Frames(), Arm())), (std::vector<std::string>{"forward+right"}));
}

TEST(KinematicMotion, ClosingOnNothingIsNotAGrasp) {
  // Close the fingers fully, press something, open again: no object was held.
  Script s;
  s.Hold(0.3).Grip(0.0, 0.5).Hold(0.3).Move(0, 0, -0.1, 0.8).Move(0, 0, 0.1, 0.8).Grip(1.0, 0.5).Hold(0.3);
  MotionSummary m = Describe(s.Frames(), Arm());
  EXPECT_EQ(Steps(m), (std::vector<std::string>{"closes", "down", "up", "opens"}));
  ASSERT_EQ(m.phases.size(), 4u);
  EXPECT_FALSE(m.phases[0].grasped);
  EXPECT_EQ(m.text, "The gripper closes and moves down. It then moves up and opens.");
  // The same with the fingers stopping at 0.3 (a cube between them) is a grasp.
  Script t;
  t.Hold(0.3).Grip(0.3, 0.5).Hold(0.3).Move(0, 0, 0.1, 0.8).Grip(1.0, 0.5).Hold(0.3);
  MotionSummary g = Describe(t.Frames(), Arm());
  ASSERT_EQ(Steps(g), (std::vector<std::string>{"closes", "up", "opens"}));
  EXPECT_TRUE(g.phases[0].grasped);
  EXPECT_EQ(g.text, "The gripper closes on the object, lifts it up, and opens to release it.");
}

TEST(KinematicMotion, PresetAxisWordsAreUsed) {
  Embodiment e = Arm();
  e.pos_x = "toward the sink";
  e.neg_x = "away from the sink";
  Script s;
  s.Hold(0.3).Move(-0.2, 0, 0, 1.0).Hold(0.3);
  EXPECT_EQ(Steps(Describe(s.Frames(), e)), (std::vector<std::string>{"away from the sink"}));
}

TEST(KinematicMotion, ThresholdsComeFromThePreset) {
  Script s;
  s.Hold(0.3).Move(0, 0.03, 0, 1.0).Hold(0.3);
  FrameData f = s.Frames();
  Embodiment e = Arm();
  EXPECT_EQ(Steps(Describe(f, e)), (std::vector<std::string>{"left"}));
  e.min_displacement = 0.05;  // a 3 cm move is below this robot's floor
  EXPECT_TRUE(Describe(f, e).phases.empty());
}

TEST(KinematicMotion, LongClipStaysWithinTheSentenceBudget) {
  Script s;
  for (int k = 0; k < 6; ++k) {
    s.Move(0.15, 0, -0.15, 0.8).Grip(0.3, 0.3).Move(0, 0, 0.15, 0.6).Move(0, k % 2 ? 0.2 : -0.2, 0, 0.6);
    s.Grip(1.0, 0.3).Move(-0.15, 0, 0, 0.6);
  }
  FrameData f = s.Frames();
  for (int max : {1, 2, 3}) {
    DescribeOptions opt;
    opt.max_sentences = max;
    MotionSummary m = Describe(f, Arm(), opt);
    ExpectCaption(m.text, max);
    EXPECT_NE(m.text.find("closing 6 times"), std::string::npos) << m.text;
  }
  // The phases keep the full detail whatever the caption compresses.
  MotionSummary m = Describe(f, Arm());
  int closes = 0;
  for (const auto& p : m.phases) closes += p.gripper_event == GripperEvent::kCloses;
  EXPECT_EQ(closes, 6);
}

TEST(KinematicMotion, EveryCaptionObeysTheRulesForEverySentenceBudget) {
  std::vector<Script> scripts;
  scripts.push_back(PickMoveRelease());
  scripts.push_back(Script().Hold(2));
  scripts.push_back(Script().Move(0.1, 0.1, 0.1, 1).Move(-0.1, -0.1, -0.1, 1).Move(0.1, 0, 0, 1));
  scripts.push_back(Script().Grip(0, 0.5).Move(0, 0, 0.2, 1).Move(0, 0, -0.2, 1).Grip(1, 0.5).Move(0, 0, 0.2, 1));
  for (const auto& s : scripts) {
    FrameData f = s.Frames();
    for (int max : {1, 2}) {
      DescribeOptions opt;
      opt.max_sentences = max;
      ExpectCaption(Describe(f, Arm(true), opt).text, max);
      auto pose = DescribeArmPose(f, 0, f.frames, Arm(true), 20, opt);
      ASSERT_TRUE(pose.ok());
      ExpectCaption(pose->text, max);
    }
  }
}

TEST(KinematicMotion, SubrangeIsDescribedOnItsOwn) {
  Script s = PickMoveRelease();
  FrameData f = s.Frames();
  MotionSummary whole = Describe(f, Arm());
  ASSERT_GE(whole.phases.size(), 3u);
  // From just after the close to the end: lift, left, open; phases in episode frames.
  int64_t after_close = whole.phases[1].to + 2;
  auto part = DescribeMotion(f, after_close, f.frames, Arm(), 20);
  ASSERT_TRUE(part.ok());
  EXPECT_EQ(Steps(*part), (std::vector<std::string>{"up", "left", "opens"}));
  EXPECT_GE(part->phases.front().from, after_close);
  // Starting closed and opening later means it carried something.
  EXPECT_NE(part->text.find("lifts the object up"), std::string::npos) << part->text;
}

TEST(KinematicMotion, JointOnlyRobotIsDescribedByJointNames) {
  // rebot-like: 7 joint positions in degrees, the last one the gripper.
  Embodiment e;
  e.name = "joint_arm";
  e.min_displacement = 2.0;
  e.joints = {{"shoulder_pan", 0, "pans left", "pans right"},
              {"shoulder_lift", 1, "lifts", "lowers"},
              {"elbow_flex", 2, "flexes", "extends"}};
  dataset::GripperSpec g;
  g.index = 3;
  g.open_value = -9.2;
  g.closed_value = -20.4;
  e.gripper = g;
  FrameData f;
  f.state_dim = 4;
  const int n = 120;  // 4 s at 30 fps
  f.frames = n;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> jitter(-0.3, 0.3);
  for (int i = 0; i < n; ++i) {
    double t = i / 30.0;
    double u = std::clamp((t - 0.5) / 1.5, 0.0, 1.0);
    u = 0.5 - 0.5 * std::cos(M_PI * u);
    f.timestamp.push_back(t);
    f.state.push_back(10 + 30 * u + jitter(rng));   // shoulder pans left by 30 degrees
    f.state.push_back(-5 + jitter(rng));            // shoulder lift still
    f.state.push_back(40 + 25 * u + jitter(rng));   // elbow flexes by 25 degrees meanwhile
    f.state.push_back(t < 2.6 ? -9.2 : -17.0);      // gripper closes on something at the end
  }
  auto m = DescribeMotion(f, 0, n, e, 30);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->source, MotionSource::kJoints);
  EXPECT_EQ(Steps(*m), (std::vector<std::string>{"shoulder pans left+elbow flexes", "closes"}));
  EXPECT_EQ(m->text, "The shoulder pans left while the elbow flexes, then the gripper closes.");
  for (const char* cartesian : {"forward", "backward", "up", "down"}) {
    EXPECT_EQ(m->text.find(cartesian), std::string::npos) << m->text;
  }
  auto pose = DescribeArmPose(f, 0, n, e, 30);
  ASSERT_TRUE(pose.ok());
  EXPECT_EQ(pose->text,
            "At the start the gripper is open; by the end it is closed around the object, with the shoulder "
            "panned left and the elbow flexed.");
}

TEST(KinematicMotion, NoProprioceptionIsUnavailable) {
  Embodiment human;
  human.name = "human_video";
  FrameData f = Script().Move(0.2, 0, 0, 1).Frames();
  auto m = DescribeMotion(f, 0, f.frames, human, 20);
  ASSERT_TRUE(m.ok());
  EXPECT_FALSE(m->available);
  EXPECT_TRUE(m->text.empty());
  EXPECT_NE(m->unavailable_reason.find("human_video"), std::string::npos) << m->unavailable_reason;
  auto pose = DescribeArmPose(f, 0, f.frames, human, 20);
  ASSERT_TRUE(pose.ok());
  EXPECT_FALSE(pose->available);
}

TEST(KinematicMotion, GripperOnlyRecordingNamesGripperEvents) {
  Embodiment e = Arm();
  e.eef_pos.reset();
  FrameData f = Script().Hold(0.5).Grip(0, 0.5).Hold(1).Grip(1, 0.5).Hold(0.5).Frames();
  MotionSummary m = Describe(f, e);
  EXPECT_EQ(m.source, MotionSource::kGripperOnly);
  EXPECT_EQ(m.text, "The gripper closes and opens.");
}

TEST(KinematicMotion, BadPresetOrRangeIsAnError) {
  FrameData f = Script().Move(0.2, 0, 0, 1).Frames();
  Embodiment e = Arm();
  e.eef_pos->indices = {0, 1, 9};
  auto m = DescribeMotion(f, 0, f.frames, e, 20);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(m.status().message().find("scripted_arm"), std::string::npos) << m.status().message();
  EXPECT_NE(m.status().message().find("index 9"), std::string::npos) << m.status().message();

  e = Arm();
  e.eef_pos->source = "action";  // this episode has no action column
  EXPECT_FALSE(DescribeMotion(f, 0, f.frames, e, 20).ok());
  EXPECT_FALSE(DescribeMotion(f, 5, 5, Arm(), 20).ok());
  EXPECT_FALSE(DescribeMotion(f, 0, f.frames + 1, Arm(), 20).ok());
  EXPECT_FALSE(DescribeMotion(f, -1, 3, Arm(), 20).ok());
}

TEST(KinematicMotion, NonFiniteSamplesDoNotCrashOrInventMotion) {
  FrameData f = Script().Hold(2).Frames();
  for (int64_t i = 5; i < 9; ++i) f.state[i * f.state_dim + 2] = std::nan("");
  f.state[20 * f.state_dim + 3] = INFINITY;
  MotionSummary m = Describe(f, Arm());
  EXPECT_TRUE(m.phases.empty()) << ::testing::PrintToString(Steps(m));
}

TEST(KinematicArmPose, PickClip) {
  Script s;
  s.Hold(0.3).Move(0.2, 0, -0.2, 1.5).Grip(0.3, 0.5).Hold(1.0).Move(0, 0, 0.2, 1.2).Hold(0.3);
  FrameData f = s.Frames();
  DescribeOptions opt;
  opt.object = "the cube";
  opt.surface = "the table";
  auto pose = DescribeArmPose(f, 0, f.frames, Arm(), 20, opt);
  ASSERT_TRUE(pose.ok());
  EXPECT_EQ(pose->text,
            "At the start the gripper is open and high above the table. Midway it is closed around the cube, "
            "lowered close to the table and extended forward; by the end it is closed around the cube, raised again "
            "and extended forward.");
  opt.max_sentences = 1;
  pose = DescribeArmPose(f, 0, f.frames, Arm(), 20, opt);
  ASSERT_TRUE(pose.ok());
  ExpectCaption(pose->text, 1);
}

TEST(KinematicReasoning, PlaceInTheEpisode) {
  segment::Segment seg;
  seg.task = "pick the pear and place it on the plate";
  seg.primitive_count = 3;
  seg.primitive_index = 1;
  seg.prev_label = "approach";
  seg.next_label = "place the pear on the plate";
  std::vector<GripperEvent> grasp{GripperEvent::kCloses};
  EXPECT_EQ(DescribeReasoning(seg, {}, &grasp),
            "Main manipulation of 'pick the pear and place it on the plate': it follows the approach and precedes "
            "placing the pear on the plate.");

  seg.primitive_index = 0;
  seg.prev_label = "";
  seg.next_label = "pick up the pear";
  std::vector<GripperEvent> none;
  EXPECT_EQ(DescribeReasoning(seg, {}, &none),
            "Preparation and approach for 'pick the pear and place it on the plate': it precedes picking up the pear.");

  seg.primitive_index = 2;
  seg.next_label = "";
  std::vector<std::string> labels{"reach", "pick up the pear", "move away"};
  EXPECT_EQ(DescribeReasoning(seg, labels, &none),
            "Cleanup and retreat after 'pick the pear and place it on the plate': it follows picking up the pear.");

  seg.primitive_count = 1;
  seg.primitive_index = 0;
  std::vector<GripperEvent> both{GripperEvent::kCloses, GripperEvent::kOpens};
  EXPECT_EQ(DescribeReasoning(seg, {}, &both),
            "The whole of 'pick the pear and place it on the plate' in one clip: the gripper takes hold of the "
            "object and later lets go.");
}

TEST(KinematicReasoning, UntrustedTextCannotAddSentences) {
  segment::Segment seg;
  seg.task = "Pick the cube. Then place it! Done?";
  seg.primitive_count = 2;
  seg.primitive_index = 1;
  seg.prev_label = "grasp e.g. the cube.";
  std::string text = DescribeReasoning(seg, {});
  ExpectCaption(text, 1);
  EXPECT_EQ(text, "Cleanup and retreat after 'Pick the cube, Then place it, Done': it follows grasping e.g, the cube.");
}

TEST(KinematicScene, FromMetadataOnly) {
  EpisodeMeta meta;
  meta.fixtures = {"table", "drawer", "button"};
  meta.objects = {"red cube", "green pad"};
  EXPECT_EQ(DescribeScene(&meta).value_or(""),
            "The scene shows a table with a drawer and a button; a red cube and a green pad lie on it.");
  EXPECT_FALSE(DescribeScene(nullptr).has_value());
  EpisodeMeta empty;
  EXPECT_FALSE(DescribeScene(&empty).has_value());

  EpisodeMeta kitchen;
  kitchen.fixtures = {"counter_1", "sink", "cabinet"};
  kitchen.objects = {"apple_1", "apple_1", "obj_bowl"};
  kitchen.scene = "a kitchen";
  EXPECT_EQ(DescribeScene(&kitchen, 2).value_or(""),
            "The scene shows a counter with a sink and a cabinet; an apple and an obj bowl lie on it. "
            "The setting is a kitchen.");
  ExpectCaption(DescribeScene(&kitchen, 1).value_or(""), 1);
  EpisodeMeta ids;
  ids.fixtures = {"table"};
  ids.scene = "layout 0, style 0";
  EXPECT_EQ(DescribeScene(&ids).value_or(""), "The scene shows a table.");
  ids.fixtures.clear();
  EXPECT_FALSE(DescribeScene(&ids).has_value());
}

// demian sample's layout (ep_meta.json "objects" / "fixture_list"): every thing with its colour
// and place in the robot base frame (+x forward, +y left); the handled cube named by colour.
TEST(KinematicScene, LayoutNamesColoursAndPlaces) {
  EpisodeMeta meta;
  meta.objects = {"cube", "cube"};
  meta.fixtures = {"button", "drawer", "pad", "table", "yellow_pad"};
  meta.raw = nlohmann::json::parse(R"({
    "objects": [{"name": "cube", "category": "cube", "color": "red", "pos": [0.36, 0.15, 0.02]},
                {"name": "blue_cube", "category": "cube", "color": "blue", "pos": [0.50, 0.20, 0.02]}],
    "fixture_list": [{"name": "table", "category": "table", "color": "brown", "pos": [0.525, 0.0, 0.0]},
                     {"name": "pad", "category": "pad", "color": "green", "pos": [0.49, -0.15, 0.005]},
                     {"name": "drawer", "category": "drawer", "color": "blue", "pos": [0.63, 0.01, 0.08]},
                     {"name": "button", "category": "button", "color": "orange"}]})");
  std::string two = DescribeScene(&meta, 2).value_or("");
  EXPECT_EQ(two,
            "The table holds a red cube near the robot on the left and a blue cube far from the robot on the left. "
            "There are also a green pad far from the robot on the right, a blue drawer far from the robot in the "
            "middle, and an orange button.");
  ExpectCaption(two, 2);
  std::string one = DescribeScene(&meta, 1).value_or("");
  ExpectCaption(one, 1);
  EXPECT_NE(one.find("green pad"), std::string::npos) << one;
  KinematicOptions split;
  split.near_far_x = 0.55;
  EXPECT_NE(DescribeScene(&meta, 2, split).value_or("").find("a blue cube near the robot"), std::string::npos);

  EXPECT_EQ(PickObject(&meta, "pick up the blue cube and place it on the green pad"), "the blue cube");
  EXPECT_EQ(PickObject(&meta, "pick up the red cube and place it on the green pad"), "the red cube");
  EXPECT_EQ(PickObject(&meta, "open the drawer"), "the blue drawer");
  EXPECT_EQ(PickSurface(&meta), "the table");
  // Without a layout the names alone, as before.
  meta.raw.erase("objects");
  meta.raw.erase("fixture_list");
  EXPECT_EQ(DescribeScene(&meta).value_or(""),
            "The scene shows a table with a button, a drawer, a pad and a yellow pad; a cube lies on it.");
  EXPECT_EQ(PickObject(&meta, "pick up the red cube"), "the cube");
}

TEST(KinematicScene, ObjectAndSurfaceChoice) {
  EpisodeMeta meta;
  meta.objects = {"plate", "red_cube", "sponge"};
  meta.fixtures = {"wall", "countertop"};
  EXPECT_EQ(PickObject(&meta, "Pick up the red cube and put it on the plate"), "the red cube");
  EXPECT_EQ(PickObject(&meta, "put the cubes away"), "the red cube");
  EXPECT_EQ(PickObject(&meta, "wave hello"), "the object");
  EXPECT_EQ(PickObject(nullptr, "pick the cube"), "the object");
  EXPECT_EQ(PickSurface(&meta), "the counter");
  EpisodeMeta drawer;
  drawer.objects = {"cube"};
  drawer.fixtures = {"table", "drawer", "button"};
  EXPECT_EQ(PickObject(&drawer, "open the drawer"), "the drawer");
  EXPECT_EQ(PickObject(&drawer, "wipe the table"), "the object");
}

TEST(KinematicWords, Helpers) {
  using namespace kinematic;
  EXPECT_EQ(NeighbourPhrase("Place the pear on the plate."), "placing the pear on the plate");
  EXPECT_EQ(NeighbourPhrase("put it down"), "putting it down");
  EXPECT_EQ(NeighbourPhrase("lift"), "the lift");
  EXPECT_EQ(PastParticiple("pans left"), "panned left");
  EXPECT_EQ(PastParticiple("flexes"), "flexed");
  EXPECT_EQ(PastParticiple("lowers"), "lowered");
  EXPECT_EQ(PastParticiple("rolls right"), "rolled right");
  EXPECT_EQ(JointDisplayName("shoulder_pan", "pans left"), "shoulder");
  EXPECT_EQ(JointDisplayName("right_arm_joint_1", "increases"), "right arm joint 1");
  EXPECT_EQ(JoinList({"a", "b", "c"}, true), "a, b, and c");
  EXPECT_EQ(JoinList({"a", "b"}, true), "a and b");
  EXPECT_EQ(CleanPhrase("  v2.1 data. Next  "), "v2.1 data, Next");
  EXPECT_EQ(CleanPhrase(std::string(500, 'x') + " tail", 120).size(), 120u);
}

// --- the backend --------------------------------------------------------------------------------

struct Fixture {
  FrameData frames = PickMoveRelease().Frames();
  Embodiment embodiment = Arm();
  EpisodeMeta meta;
  segment::Segment seg;
  Fixture() {
    meta.objects = {"cube", "plate"};
    meta.fixtures = {"table"};
    seg.id = "00000000000000aa";
    seg.task = "pick up the cube";
    seg.from = 0;
    seg.to = frames.frames;
    seg.label = "pick up the cube";
  }
  AnnotationRequest Request(std::vector<std::string> aspects) {
    AnnotationRequest r;
    r.segment = &seg;
    r.aspects = std::move(aspects);
    r.frames = &frames;
    r.metadata = &meta;
    r.embodiment = &embodiment;
    r.episode_labels = {seg.label};
    return r;
  }
};

AnnotationReply SubmitSync(Backend& b, AnnotationRequest r) {
  AnnotationReply out;
  bool called = false;
  b.Submit(std::move(r), [&](AnnotationReply reply) {
    out = std::move(reply);
    called = true;
  });
  EXPECT_TRUE(called) << "Submit must answer before returning";
  b.Drain();
  return out;
}

TEST(KinematicBackend, AnswersAllFourAspects) {
  auto made = MakeKinematicBackend();
  ASSERT_TRUE(made.ok());
  Backend& b = **made;
  EXPECT_EQ(b.name(), "kinematic");
  EXPECT_EQ(b.model(), "kinematic-v2");
  EXPECT_FALSE(b.needs_frames());
  Fixture fx;
  AnnotationReply reply = SubmitSync(b, fx.Request(AllAspects()));
  EXPECT_EQ(reply.model, "kinematic-v2");
  ASSERT_EQ(reply.results.size(), 4u);
  for (const auto& [aspect, r] : reply.results) {
    EXPECT_EQ(r.status, AnnotationStatus::kOk) << aspect << ": " << r.error;
    ExpectCaption(r.text, 2);
  }
  EXPECT_EQ(reply.results["physical_motion"].text,
            "The gripper moves forward and down to the cube, closes on it, and lifts it up. "
            "It then carries the cube left and opens to release it.");
  EXPECT_EQ(reply.results["scene_composition"].text, "The scene shows a table; a cube and a plate lie on it.");
  EXPECT_EQ(reply.results["reasoning"].text,
            "The whole of 'pick up the cube' in one clip: the gripper takes hold of the cube and later lets go.");
}

TEST(KinematicBackend, UnavailableAndFailedCases) {
  auto made = MakeKinematicBackend();
  ASSERT_TRUE(made.ok());
  Fixture fx;
  fx.embodiment = Embodiment{};
  fx.embodiment.name = "human";
  auto req = fx.Request(AllAspects());
  req.metadata = nullptr;
  AnnotationReply reply = SubmitSync(**made, req);
  EXPECT_EQ(reply.results["physical_motion"].status, AnnotationStatus::kUnavailable);
  EXPECT_FALSE(reply.results["physical_motion"].error.empty());
  EXPECT_EQ(reply.results["arm_pose"].status, AnnotationStatus::kUnavailable);
  EXPECT_EQ(reply.results["scene_composition"].status, AnnotationStatus::kUnavailable);
  EXPECT_TRUE(reply.results["scene_composition"].text.empty());
  EXPECT_EQ(reply.results["reasoning"].status, AnnotationStatus::kOk);

  Fixture bad;
  bad.seg.to = bad.frames.frames + 10;  // a segment past the episode's end
  reply = SubmitSync(**made, bad.Request({"physical_motion", "no_such_aspect"}));
  EXPECT_EQ(reply.results["physical_motion"].status, AnnotationStatus::kFailed);
  EXPECT_NE(reply.results["physical_motion"].error.find("00000000000000aa"), std::string::npos);
  EXPECT_EQ(reply.results["no_such_aspect"].status, AnnotationStatus::kFailed);

  Fixture no_frames;
  auto r2 = no_frames.Request({"arm_pose"});
  r2.frames = nullptr;
  EXPECT_EQ(SubmitSync(**made, r2).results["arm_pose"].status, AnnotationStatus::kUnavailable);

  auto r3 = no_frames.Request({"reasoning"});
  r3.segment = nullptr;
  EXPECT_EQ(SubmitSync(**made, r3).results["reasoning"].status, AnnotationStatus::kFailed);
}

TEST(KinematicBackend, OneSentenceBudget) {
  auto made = MakeKinematicBackend();
  ASSERT_TRUE(made.ok());
  Fixture fx;
  auto req = fx.Request(AllAspects());
  req.max_sentences = 1;
  for (const auto& [aspect, r] : SubmitSync(**made, req).results) {
    EXPECT_EQ(r.status, AnnotationStatus::kOk) << aspect << ": " << r.error;
    ExpectCaption(r.text, 1);
  }
}

TEST(KinematicBackend, RejectsBadOptions) {
  KinematicOptions o;
  o.rotation_degrees = 0;
  EXPECT_FALSE(MakeKinematicBackend(o).ok());
  o = {};
  o.minor_axis_fraction = 2;
  EXPECT_FALSE(MakeKinematicBackend(o).ok());
}

}  // namespace kinematic_test
}  // namespace
}  // namespace demian::backend
