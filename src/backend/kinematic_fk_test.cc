// kinematic_fk_test.cc — presets for the common LeRobot arms: joint roles in the captions, and
// forward kinematics (dataset/kinematics.h) turning joint paths into Cartesian captions.
// FK is checked against positions the robots' makers publish (Franka at zero and in its
// "ready" pose, xArm 6 at zero, the ViperX 300 s home pose of Interbotix's description).
#include "backend/kinematic_fk.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "backend/kinematic.h"
#include "common/text.h"
#include "dataset/embodiment.h"
#include "dataset/kinematics.h"

namespace demian::backend {
namespace {
namespace kinematic_fk_test {

using dataset::Embodiment;
using dataset::FrameData;
using dataset::Info;

Info ArmInfo(const std::string& robot_type, std::vector<std::string> names) {
  Info info;
  info.robot_type = robot_type;
  info.state_dim = static_cast<int>(names.size());
  info.state_names = std::move(names);
  return info;
}

std::vector<std::string> Names(const std::string& prefix, int n, const std::string& suffix = "") {
  std::vector<std::string> out;
  for (int i = 1; i <= n; ++i) out.push_back(prefix + std::to_string(i) + suffix);
  return out;
}

std::vector<std::string> AlohaNames() {
  std::vector<std::string> out;
  for (const char* side : {"left", "right"})
    for (const char* j : {"waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper"})
      out.push_back(std::string(side) + "_" + j);
  return out;
}

Embodiment Resolve(const Info& info, const std::string& name = "") {
  auto e = dataset::ResolveEmbodiment(info, name);
  EXPECT_TRUE(e.ok()) << e.status().ToString();
  return e.ok() ? *e : Embodiment{};
}

void ExpectNear(const std::array<double, 3>& p, double x, double y, double z, double tol = 1e-3) {
  EXPECT_NEAR(p[0], x, tol);
  EXPECT_NEAR(p[1], y, tol);
  EXPECT_NEAR(p[2], z, tol);
}

TEST(ArmPresets, CommonLeRobotArmsAreMatchedByRobotType) {
  const std::vector<std::string> so_names = {"shoulder_pan.pos", "shoulder_lift.pos", "elbow_flex.pos",
                                             "wrist_flex.pos",   "wrist_roll.pos",    "gripper.pos"};
  struct Case {
    std::string robot_type;
    std::vector<std::string> names;
    std::string preset;
  } cases[] = {
      {"so100_follower", so_names, "so100_so101"},
      {"so101_follower", so_names, "so100_so101"},
      {"koch_follower", so_names, "koch"},
      {"aloha", AlohaNames(), "aloha"},
      {"piper", [] { auto n = Names("joint_", 6, ".pos"); n.push_back("gripper.pos"); return n; }(), "piper"},
      {"xarm6", [] { auto n = Names("joint", 6); n.push_back("gripper"); return n; }(), "xarm6"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.robot_type);
    auto e = Resolve(ArmInfo(c.robot_type, c.names));
    EXPECT_EQ(e.name, c.preset);
    EXPECT_FALSE(e.joints.empty());
    EXPECT_TRUE(e.gripper.has_value());
  }
  // FK presets by name; Franka only by --embodiment (its robot_type covers Cartesian recordings too).
  auto franka = Resolve(ArmInfo("franka", [] { auto n = Names("joint_", 7); n.push_back("gripper"); return n; }()),
                        "franka");
  ASSERT_TRUE(franka.kinematics.has_value());
  EXPECT_EQ(Resolve(ArmInfo("franka", Names("joint_", 8))).name, "generic");
  auto left = Resolve(ArmInfo("aloha", AlohaNames()), "aloha_left");
  ASSERT_TRUE(left.kinematics.has_value());
  EXPECT_EQ(left.kinematics->indices.front(), 0);
  EXPECT_EQ(Resolve(ArmInfo("aloha", AlohaNames()), "aloha_right").kinematics->indices.front(), 7);
}

TEST(ArmPresets, ChainIsDroppedWhenTheDatasetIsNotInJointSpace) {
  // A Franka dataset recorded as end-effector pose + gripper: names say so, no FK.
  auto e = Resolve(ArmInfo("franka", {"x", "y", "z", "roll", "pitch", "yaw", "pad", "gripper"}), "franka");
  EXPECT_FALSE(e.kinematics.has_value());
  // Too few values for the chain: the joints cannot fit either, so the preset is refused.
  EXPECT_FALSE(dataset::ResolveEmbodiment(ArmInfo("", Names("joint_", 4)), "franka").ok());
}

TEST(ForwardKinematics, MatchesThePublishedPoses) {
  auto franka = Resolve(ArmInfo("", Names("joint_", 8)), "franka");
  ASSERT_TRUE(franka.kinematics);
  double zero[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  ExpectNear(dataset::ForwardPosition(*franka.kinematics, zero), 0.088, 0, 0.926);  // flange at q = 0
  double ready[8] = {0, -M_PI / 4, 0, -3 * M_PI / 4, 0, M_PI / 2, M_PI / 4, 0};
  ExpectNear(dataset::ForwardPosition(*franka.kinematics, ready), 0.307, 0, 0.590, 2e-3);

  auto xarm = Resolve(ArmInfo("xarm6", Names("joint", 7)));
  ASSERT_TRUE(xarm.kinematics);
  double xzero[7] = {0, 0, 0, 0, 0, 0, 0};
  ExpectNear(dataset::ForwardPosition(*xarm.kinematics, xzero), 0.207, 0, 0.112);  // xArm 6 TCP at zero

  auto vx = Resolve(ArmInfo("aloha", AlohaNames()), "aloha_right");
  ASSERT_TRUE(vx.kinematics);
  double home[14] = {0};
  ExpectNear(dataset::ForwardPosition(*vx.kinematics, home), 0.536494, 0, 0.42705);
  home[7] = M_PI / 2;  // the right waist a quarter turn left
  ExpectNear(dataset::ForwardPosition(*vx.kinematics, home), 0, 0.536494, 0.42705);
  home[7] = 0;
  home[8] = M_PI / 2;  // the shoulder a quarter turn forward: the arm hangs down from the shoulder
  ExpectNear(dataset::ForwardPosition(*vx.kinematics, home), 0.42705 - 0.12705, 0, 0.12705 - 0.536494);
}

TEST(ForwardKinematics, BadChainsAreRefusedWithTheKey) {
  using nlohmann::json;
  auto parse = [](const json& j) { return dataset::ParseKinematicChain(j, "p.json"); };
  EXPECT_FALSE(parse(json::array()).ok());
  EXPECT_FALSE(parse({{"model", "urdf"}, {"indices", {0}}}).ok());
  EXPECT_FALSE(parse({{"model", "dh_modified"}, {"indices", {0, 1}}, {"rows", {{{"a", 0}}}}}).ok());
  auto unit = parse({{"model", "poe"}, {"indices", {0}}, {"screws", {{0, 0, 2, 0, 0, 0}}}, {"home", {1, 0, 0}}});
  ASSERT_FALSE(unit.ok());
  EXPECT_NE(unit.status().message().find("kinematics.screws[0]"), std::string::npos) << unit.status().message();
  EXPECT_FALSE(parse({{"model", "poe"}, {"indices", {0}}, {"screws", {{0, 0, 1, 0, 0, 0}}}}).ok());  // no home
  EXPECT_FALSE(parse({{"model", "poe"}, {"indices", {-1}}, {"screws", {{0, 0, 1, 0, 0, 0}}}, {"home", {1, 0, 0}}}).ok());
  auto deg = parse({{"model", "poe"}, {"indices", {0}}, {"units", "degrees"}, {"length_unit", "mm"},
                    {"screws", {{0, 0, 1, 0, 0, 0}}}, {"home", {1000, 0, 0}}});
  ASSERT_TRUE(deg.ok()) << deg.status().ToString();
  double q[1] = {90};
  ExpectNear(dataset::ForwardPosition(*deg, q), 0, 1, 0);
}

// A smooth joint trajectory: `move(t)` sets the state row at t in [0, 1] (eased).
FrameData Trajectory(int dim, double seconds, const std::function<void(double, double*)>& move) {
  FrameData f;
  f.state_dim = dim;
  const int n = static_cast<int>(seconds * 30);
  f.frames = n;
  for (int i = 0; i < n; ++i) {
    double t = static_cast<double>(i) / (n - 1);
    double u = std::clamp((t - 0.15) / 0.7, 0.0, 1.0);
    u = 0.5 - 0.5 * std::cos(M_PI * u);
    std::vector<double> row(static_cast<size_t>(dim), 0.0);
    move(u, row.data());
    f.timestamp.push_back(i / 30.0);
    f.state.insert(f.state.end(), row.begin(), row.end());
  }
  return f;
}

std::string Caption(const FrameData& f, const Embodiment& e) {
  auto backend = MakeKinematicBackend();
  EXPECT_TRUE(backend.ok());
  segment::Segment seg;
  seg.id = "s";
  seg.from = 0;
  seg.to = f.frames;
  seg.task = "pick the cube";
  seg.label = "pick the cube";
  AnnotationRequest r;
  r.segment = &seg;
  r.aspects = {"physical_motion"};
  r.frames = &f;
  r.embodiment = &e;
  std::string text;
  (*backend)->Submit(r, [&](AnnotationReply reply) {
    const auto& a = reply.results["physical_motion"];
    text = a.status == AnnotationStatus::kOk ? a.text : "[" + a.error + "]";
  });
  return text;
}

TEST(ForwardKinematics, JointPathsAreDescribedInCartesianWords) {
  // ALOHA's right arm: the waist turns a third of a turn left, gripper open (normalised 1).
  auto right = Resolve(ArmInfo("aloha", AlohaNames()), "aloha_right");
  auto turn = Trajectory(14, 3, [](double u, double* s) {
    s[7] = 0.6 * u;
    s[8] = -0.3;  // a natural reaching pose
    s[9] = 0.3;
    s[13] = 1.0;
  });
  std::string text = Caption(turn, right);
  EXPECT_NE(text.find("left"), std::string::npos) << text;
  EXPECT_EQ(text.find("waist"), std::string::npos) << "Cartesian, not joint by joint: " << text;
  // The same recording through the bimanual preset (no FK): the joints by their roles.
  auto both = Resolve(ArmInfo("aloha", AlohaNames()));
  std::string roles = Lower(Caption(turn, both));
  EXPECT_NE(roles.find("the right waist turns left"), std::string::npos) << roles;

  // Franka: the shoulder leans forward, the elbow straightens: the gripper goes forward.
  auto franka = Resolve(ArmInfo("", Names("joint_", 8)), "franka");
  auto reach = Trajectory(8, 3, [](double u, double* s) {
    s[1] = 0.6 * u;
    s[3] = -2.0 + 0.6 * u;
    s[5] = 1.6;
    s[7] = 0.08;
  });
  std::string fwd = Caption(reach, franka);
  EXPECT_NE(fwd.find("forward"), std::string::npos) << fwd;
  // Without the chain the same preset speaks of joints.
  franka.kinematics.reset();
  std::string joints = Lower(Caption(reach, franka));
  EXPECT_NE(joints.find("the shoulder leans forward"), std::string::npos) << joints;
  EXPECT_NE(joints.find("the elbow extends"), std::string::npos) << joints;
}

TEST(ArmPresets, PiperJointsAreDescribedByRoleNotNumber) {
  // The example: joint_1.pos ... joint_6.pos, then the gripper.
  auto names = Names("joint_", 6, ".pos");
  names.push_back("gripper.pos");
  auto piper = Resolve(ArmInfo("piper", names));
  auto f = Trajectory(7, 3, [](double u, double* s) {
    s[1] = 0.8 * u;   // joint 2 increases: the shoulder
    s[2] = -0.8 * u;  // joint 3 decreases: the elbow
    s[6] = 0.02;      // gripper still
  });
  std::string text = Lower(Caption(f, piper));  // sentences start upper-case
  EXPECT_NE(text.find("the shoulder lifts"), std::string::npos) << text;
  EXPECT_NE(text.find("the elbow extends"), std::string::npos) << text;
  EXPECT_EQ(text.find("joint"), std::string::npos) << text;
}

}  // namespace kinematic_fk_test
}  // namespace
}  // namespace demian::backend
