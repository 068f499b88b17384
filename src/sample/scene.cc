#include "sample/scene.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

namespace demian::sample {

const char* CubeColor(int cube) { return cube == kBlue ? "blue" : "red"; }
const char* PadColor(int pad) { return pad == kYellow ? "yellow" : "green"; }

uint64_t Rng::Next() {
  uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

double Rng::Uniform(double lo, double hi) {
  double unit = static_cast<double>(Next() >> 11) * 0x1.0p-53;
  return lo + (hi - lo) * unit;
}

Vec3 Layout::HandleCentre(double drawer_open) const {
  // Cabinet front face at x - 0.1; the handle bar stands 4.5 cm in front of it, 8 cm up.
  return {cabinet[0] - 0.145 - drawer_open, cabinet[1], 0.08};
}

Layout MakeLayout(uint64_t seed, int episode, const LayoutNeeds& needs) {
  // Each episode draws from its own stream so that changing --episodes never changes the
  // layout of the episodes that remain.
  Rng mix(seed);
  Rng rng(mix.Next() ^ (0xD1B54A32D192ED03ULL * static_cast<uint64_t>(episode + 1)));
  Layout l;
  l.home = {0.25 + rng.Uniform(-0.02, 0.02), rng.Uniform(-0.03, 0.03), 0.25 + rng.Uniform(-0.02, 0.02)};
  // Two rows, near and far (10+ cm apart in x): each holds a cube slot on the left and a pad slot
  // on the right; the seed decides which colour takes which slot, so position never tells the
  // colour. A pad sits within 5 mm of its row's x, so carrying a cube along a row moves only
  // right and carrying it between rows moves clearly forward or backward (10-16 cm): every
  // commanded direction is far from the 2 cm at which meta/demian_script.jsonl names an axis.
  bool red_near = rng.Uniform(0, 1) < 0.5;
  bool green_near = rng.Uniform(0, 1) < 0.5;
  if (needs.rows >= 0) {
    red_near = (needs.rows & 1) != 0;
    green_near = (needs.rows & 2) != 0;
  }
  const double near_x = rng.Uniform(0.35, 0.38), far_x = rng.Uniform(0.48, 0.51);
  const Vec3 cube_near = {near_x, rng.Uniform(0.12, 0.22), kCubeHalf};
  const Vec3 cube_far = {far_x, rng.Uniform(0.12, 0.22), kCubeHalf};
  const Vec3 pad_near = {near_x + rng.Uniform(-0.005, 0.005), rng.Uniform(-0.20, -0.12), 0.0};
  const Vec3 pad_far = {far_x + rng.Uniform(-0.005, 0.005), rng.Uniform(-0.20, -0.12), 0.0};
  l.cube[kRed] = red_near ? cube_near : cube_far;
  l.cube[kBlue] = red_near ? cube_far : cube_near;
  l.pad[kGreen] = green_near ? pad_near : pad_far;
  l.pad[kYellow] = green_near ? pad_far : pad_near;
  l.cabinet = {0.78 + rng.Uniform(-0.02, 0.02), rng.Uniform(-0.05, 0.05), 0.0};
  l.button = {rng.Uniform(0.26, 0.32), rng.Uniform(-0.36, -0.30), 0.0};
  // Distractors: what the task does not need is present with probability 0.6 (a red cube and a
  // green pad with nothing needed, as the original three-task world).
  const bool nothing_needed = !needs.cube[0] && !needs.cube[1] && !needs.pad[0] && !needs.pad[1];
  for (int k = 0; k < 2; ++k) {
    double u_cube = rng.Uniform(0, 1), u_pad = rng.Uniform(0, 1);
    l.cube_present[k] = needs.cube[k] || u_cube < 0.6 || (nothing_needed && k == kRed);
    l.pad_present[k] = needs.pad[k] || u_pad < 0.6 || (nothing_needed && k == kGreen);
  }
  const double open = rng.Uniform(0.16, kDrawerTravel);
  l.drawer_open = needs.drawer_starts_open ? open : 0.0;
  return l;
}

int BalancedRows(uint64_t seed, int task_index, int k) {
  Rng rng(Rng(seed ^ 0x5851F42D4C957F2DULL).Next() ^ (0x9E3779B97F4A7C15ULL * static_cast<uint64_t>(task_index + 1)) ^
          (0xC2B2AE3D27D4EB4FULL * static_cast<uint64_t>(k / 4 + 1)));
  int order[4] = {0, 1, 2, 3};
  for (int i = 3; i > 0; --i) std::swap(order[i], order[rng.Next() % static_cast<uint64_t>(i + 1)]);
  return order[k % 4];
}

int Plan::frames() const {
  int n = 0;
  for (const auto& p : phases) n += p.frames;
  return n;
}

namespace {

constexpr double kSpeed = 0.2;          // m/s, average speed of a move phase
constexpr double kMinMoveSeconds = 0.6;
constexpr double kGripperSeconds = 0.6;  // long enough for the fingers to travel fully

// Minimum-jerk position profile on [0, 1].
double MinJerk(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
}

double Distance(const Vec3& a, const Vec3& b) {
  double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

class PlanBuilder {
 public:
  PlanBuilder(Skill skill, const Vec3& start, double gripper, int fps) : fps_(fps), gripper_(gripper) {
    plan_.skill = skill;
    plan_.start = start;
    at_ = start;
  }
  void Move(const char* name, const std::string& label, const Vec3& target) {
    double seconds = std::max(kMinMoveSeconds, Distance(at_, target) / kSpeed);
    Add(name, label, target, gripper_, seconds);
  }
  void Gripper(const char* name, const std::string& label, double command) {
    gripper_ = command;
    Add(name, label, at_, command, kGripperSeconds);
  }
  Plan Take() { return std::move(plan_); }

 private:
  void Add(const char* name, const std::string& label, const Vec3& target, double gripper, double seconds) {
    Phase p;
    p.name = name;
    p.label = label;
    p.target = target;
    p.gripper = gripper;
    p.frames = std::max(1, static_cast<int>(std::lround(seconds * fps_)));
    plan_.phases.push_back(std::move(p));
    at_ = target;
  }
  int fps_;
  double gripper_;
  Plan plan_;
  Vec3 at_;
};

}  // namespace

void Plan::CommandAt(double t, Vec3* target, double* gripper) const {
  *target = phases.empty() ? start : phases.back().target;
  *gripper = phases.empty() ? 1.0 : phases.back().gripper;
  Vec3 from = start;
  double begin = 0;
  for (const auto& p : phases) {
    if (t < begin + p.frames) {
      double s = MinJerk((t - begin) / p.frames);
      for (int i = 0; i < 3; ++i) (*target)[i] = from[i] + s * (p.target[i] - from[i]);
      *gripper = p.gripper;
      return;
    }
    begin += p.frames;
    from = p.target;
  }
}

Plan MakePlan(const Goal& goal, const Layout& l, const Vec3& start, double start_gripper, int fps) {
  PlanBuilder b(goal.skill, start, start_gripper, fps);
  if (start_gripper < 0.5) {
    b.Gripper("open", "open the gripper", 1.0);
    b.Move("raise", "move up", {start[0], start[1], start[2] + 0.05});
  }
  switch (goal.skill) {
    case Skill::kPickPlace: {
      const Vec3& cube = l.cube[goal.cube];
      const Vec3& pad = l.pad[goal.pad];
      const std::string c = std::string("the ") + CubeColor(goal.cube) + " cube";
      const std::string p = std::string("the ") + PadColor(goal.pad) + " pad";
      const double hover = 0.12;
      const double grasp_z = kCubeHalf + 0.005;                  // fingertips 5 mm above the table
      // The held cube's centre sits (grasp_z - kCubeHalf) below the eef; release it 2 mm above
      // the pad's top.
      const double place_z = kPadTop + 0.002 + kCubeHalf + (grasp_z - kCubeHalf);
      b.Move("approach", "move above " + c, {cube[0], cube[1], hover});
      b.Move("descend", "lower the gripper around " + c, {cube[0], cube[1], grasp_z});
      b.Gripper("close", "grasp " + c, 0.0);
      b.Move("lift", "lift " + c, {cube[0], cube[1], hover});
      b.Move("move", "carry " + c + " to " + p, {pad[0], pad[1], hover});
      b.Move("lower", "lower " + c + " onto " + p, {pad[0], pad[1], place_z});
      b.Gripper("open", "release " + c, 1.0);
      b.Move("retreat", "move up away from " + p, {pad[0], pad[1], hover + 0.05});
      break;
    }
    case Skill::kOpenDrawer: {
      Vec3 h = l.HandleCentre(l.drawer_open);
      // The fingers span eef - 1.5 cm .. eef + 4.5 cm; centre them on the handle.
      const double z = h[2] - 0.015;
      const double pull = std::max(0.0, 0.9 * kDrawerTravel - l.drawer_open);
      b.Move("approach", "move in front of the drawer handle", {h[0] - 0.1, h[1], z});
      b.Move("reach", "reach the drawer handle", {h[0], h[1], z});
      b.Gripper("close", "grasp the drawer handle", 0.0);
      b.Move("pull", "pull the drawer open", {h[0] - pull, h[1], z});
      b.Gripper("open", "release the drawer handle", 1.0);
      b.Move("retreat", "move back from the drawer", {h[0] - pull - 0.1, h[1], z + 0.1});
      break;
    }
    case Skill::kCloseDrawer: {
      Vec3 h = l.HandleCentre(l.drawer_open);
      Vec3 closed = l.HandleCentre(0.0);
      const double z = h[2] - 0.015;
      b.Move("approach", "move in front of the drawer handle", {h[0] - 0.1, h[1], z});
      b.Move("reach", "reach the drawer handle", {h[0], h[1], z});
      b.Gripper("close", "grasp the drawer handle", 0.0);
      b.Move("push", "push the drawer closed", {closed[0] + 0.005, h[1], z});
      b.Gripper("open", "release the drawer handle", 1.0);
      b.Move("retreat", "move back from the drawer", {closed[0] - 0.15, h[1], z + 0.1});
      break;
    }
    case Skill::kPressButton: {
      const double above = 0.12;
      // Presses firmly: the fingertips aim 3 mm past the cap's end of travel (12 mm), so the cap
      // reaches the stop although the gripper trails its target by a few millimetres at the
      // turn. (Aiming at 1 cm down left 1-2 mm of margin over the 8 mm success depth: a policy
      // imitating it had to be exact to the millimetre in z.)
      const double press_z = kButtonTopRest - kButtonTravel - 0.003 + kFingerTipBelowEef;
      b.Gripper("close", "close the gripper", 0.0);
      b.Move("approach", "move above the button", {l.button[0], l.button[1], above});
      b.Move("press", "press the button down", {l.button[0], l.button[1], press_z});
      b.Move("raise", "lift off the button", {l.button[0], l.button[1], above});
      b.Gripper("open", "open the gripper", 1.0);
      break;
    }
  }
  return b.Take();
}

std::string SceneXml(int width, int height) {
  // Only the cubes collide (with the table, the pads and each other). The gripper, drawer and button are
  // driven kinematically by the simulator (see sim.cc), which keeps grasps exact and the
  // episode deterministic.
  return fmt::format(R"(<mujoco model="demian_sample">
  <compiler angle="radian"/>
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="{w}" offheight="{h}"/>
    <quality shadowsize="1024"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0" friction="1 0.005 0.0001"/>
  </default>
  <worldbody>
    <light name="sun" pos="0.3 0.2 1.6" dir="0.1 -0.1 -1" directional="true" diffuse="0.55 0.55 0.55" castshadow="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" rgba="0.45 0.47 0.5 1"/>
    <geom name="table" type="box" size="0.375 0.45 0.02" pos="0.525 0 -0.02" rgba="0.62 0.47 0.32 1" contype="1" conaffinity="1"/>
    <geom name="table_leg1" type="box" size="0.02 0.02 0.365" pos="0.19 0.41 -0.405" rgba="0.4 0.3 0.2 1"/>
    <geom name="table_leg2" type="box" size="0.02 0.02 0.365" pos="0.19 -0.41 -0.405" rgba="0.4 0.3 0.2 1"/>
    <geom name="table_leg3" type="box" size="0.02 0.02 0.365" pos="0.86 0.41 -0.405" rgba="0.4 0.3 0.2 1"/>
    <geom name="table_leg4" type="box" size="0.02 0.02 0.365" pos="0.86 -0.41 -0.405" rgba="0.4 0.3 0.2 1"/>
    <geom name="robot_base" type="cylinder" size="0.09 0.4" pos="0 0 -0.35" rgba="0.3 0.3 0.35 1"/>
    <camera name="front" pos="0.0 0 0.7" xyaxes="0 -1 0 0.814 0 0.581" fovy="55"/>
    <body name="pad" pos="0.45 -0.17 0">
      <geom name="pad" type="box" size="0.04 0.04 0.002" pos="0 0 0.002" rgba="0.1 0.7 0.2 1" contype="1" conaffinity="1"/>
    </body>
    <body name="pad_yellow" pos="0.35 -0.17 -0.5">
      <geom name="pad_yellow" type="box" size="0.04 0.04 0.002" pos="0 0 0.002" rgba="0.95 0.85 0.1 1" contype="1" conaffinity="1"/>
    </body>
    <body name="cube" pos="0.45 0.17 {cube_half}">
      <freejoint name="cube"/>
      <geom name="cube" type="box" size="{cube_half} {cube_half} {cube_half}" mass="0.05" rgba="0.85 0.1 0.1 1" contype="1" conaffinity="1"/>
    </body>
    <body name="cube_blue" pos="0.35 0.17 -0.5">
      <freejoint name="cube_blue"/>
      <geom name="cube_blue" type="box" size="{cube_half} {cube_half} {cube_half}" mass="0.05" rgba="0.1 0.25 0.9 1" contype="1" conaffinity="1"/>
    </body>
    <body name="cabinet" pos="0.78 0 0">
      <geom name="cabinet" type="box" size="0.1 0.13 0.09" pos="0 0 0.09" rgba="0.85 0.85 0.8 1"/>
      <body name="drawer" pos="-0.1 0 0.08">
        <joint name="drawer" type="slide" axis="-1 0 0" limited="true" range="0 {drawer_travel}" damping="5"/>
        <geom name="drawer_front" type="box" size="0.01 0.11 0.06" pos="-0.01 0 0" rgba="0.55 0.65 0.8 1"/>
        <geom name="drawer_bottom" type="box" size="0.09 0.1 0.005" pos="0.09 0 -0.05" rgba="0.75 0.7 0.6 1"/>
        <geom name="drawer_side_l" type="box" size="0.09 0.005 0.035" pos="0.09 0.095 -0.02" rgba="0.75 0.7 0.6 1"/>
        <geom name="drawer_side_r" type="box" size="0.09 0.005 0.035" pos="0.09 -0.095 -0.02" rgba="0.75 0.7 0.6 1"/>
        <geom name="handle_top" type="box" size="0.0125 0.005 0.005" pos="-0.0325 0 0.03" rgba="0.2 0.2 0.22 1"/>
        <geom name="handle_bottom" type="box" size="0.0125 0.005 0.005" pos="-0.0325 0 -0.03" rgba="0.2 0.2 0.22 1"/>
        <geom name="handle" type="box" size="{handle_half} {handle_half} 0.04" pos="-0.045 0 0" rgba="0.2 0.2 0.22 1"/>
      </body>
    </body>
    <body name="button" pos="0.3 -0.33 0">
      <geom name="button_base" type="box" size="0.03 0.03 0.01" pos="0 0 0.01" rgba="0.3 0.3 0.3 1"/>
      <body name="button_cap" pos="0 0 0.03">
        <joint name="button" type="slide" axis="0 0 1" limited="true" range="-{button_travel} 0" damping="1"/>
        <geom name="button_cap" type="cylinder" size="0.02 0.01" mass="0.01" rgba="0.95 0.45 0.1 1"/>
      </body>
    </body>
    <body name="gripper" pos="0 0 0">
      <joint name="gx" type="slide" axis="1 0 0" damping="30"/>
      <joint name="gy" type="slide" axis="0 1 0" damping="30"/>
      <joint name="gz" type="slide" axis="0 0 1" damping="30"/>
      <site name="eef" pos="0 0 0" size="0.004" rgba="1 1 0 0"/>
      <geom name="palm" type="box" size="0.015 0.065 0.012" pos="0 0 0.057" rgba="0.25 0.25 0.28 1"/>
      <geom name="wrist_link" type="cylinder" size="0.015 0.1" pos="0 0 0.169" rgba="0.35 0.35 0.4 1"/>
      <camera name="wrist" pos="-0.03 0 0.035" xyaxes="0 -1 0 0.819 0 0.574" fovy="80"/>
      <body name="finger_left" pos="0 0.006 0">
        <joint name="finger_left" type="slide" axis="0 1 0" limited="true" range="0 {finger_travel}" damping="1.8"/>
        <geom name="finger_left" type="box" size="0.012 0.006 0.03" pos="0 0 0.015" rgba="0.55 0.55 0.6 1"/>
      </body>
      <body name="finger_right" pos="0 -0.006 0">
        <joint name="finger_right" type="slide" axis="0 -1 0" limited="true" range="0 {finger_travel}" damping="1.8"/>
        <geom name="finger_right" type="box" size="0.012 0.006 0.03" pos="0 0 0.015" rgba="0.55 0.55 0.6 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="gx" joint="gx" kp="800"/>
    <position name="gy" joint="gy" kp="800"/>
    <position name="gz" joint="gz" kp="800"/>
    <position name="finger_left" joint="finger_left" kp="50"/>
    <position name="finger_right" joint="finger_right" kp="50"/>
  </actuator>
</mujoco>
)",
                     fmt::arg("w", width), fmt::arg("h", height), fmt::arg("cube_half", kCubeHalf),
                     fmt::arg("drawer_travel", kDrawerTravel), fmt::arg("handle_half", kHandleHalfWidth),
                     fmt::arg("button_travel", kButtonTravel), fmt::arg("finger_travel", kFingerTravel));
}

}  // namespace demian::sample
