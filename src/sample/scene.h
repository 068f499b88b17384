// scene.h — the sample robot's world (MJCF text), its per-episode layout, and the scripted
// controller's plan for each task.
//
// The world, in the robot base frame (+x forward, away from the base; +y left; +z up; metres;
// the table top is z = 0): a free-floating two-finger parallel gripper driven by three slide
// joints (x, y, z) with position actuators, over a table holding a red cube, a green pad, a
// cabinet with a drawer (slide joint, vertical handle facing the robot) and a push button
// (slide joint). Two cameras: "front" (fixed, above the robot base, looking forward and down at the table)
// and "wrist" (on the gripper, looking down and forward).
//
// A plan is a list of phases; each phase moves the commanded end-effector target from where the
// previous phase left it to `target` with a minimum-jerk profile over `frames` frames, and sets
// the gripper command (1 = open, 0 = close). The phase list is the ground truth that
// meta/demian_script.jsonl records.
//
// Thread-safety: pure functions over values.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace demian::sample {

using Vec3 = std::array<double, 3>;

enum class Task { kPickPlace = 0, kOpenDrawer = 1, kPressButton = 2 };
constexpr int kTaskCount = 3;
// The task's language instruction, e.g. "open the drawer".
const char* TaskText(Task task);

// Geometry constants shared by the MJCF, the controller and the metadata.
constexpr double kCubeHalf = 0.015;        // the red cube is 3 cm wide
constexpr double kFingerTravel = 0.05;     // each finger's inner face moves 0..5 cm from the centre
constexpr double kFingerTipBelowEef = 0.015;  // fingertips reach this far below the eef point
constexpr double kHandleHalfWidth = 0.008;    // the drawer handle is a 1.6 cm vertical bar
constexpr double kDrawerTravel = 0.2;
constexpr double kButtonTravel = 0.012;
constexpr double kButtonTopRest = 0.04;    // height of the button cap's top when released

// Where things are in one episode (randomised per episode from the seed).
struct Layout {
  Vec3 home;         // the gripper's start position
  Vec3 cube;         // cube centre
  Vec3 pad;          // pad centre (top surface at pad[2] + 0.002)
  Vec3 cabinet;      // cabinet body origin (front face at cabinet[0] - 0.1, centre of the front)
  Vec3 button;       // button base origin on the table
  Vec3 HandleCentre(double drawer_open) const;  // the handle bar's centre for a drawer opening
};

// Deterministic layout for (seed, episode): same inputs, same numbers, on every platform.
Layout MakeLayout(uint64_t seed, int episode);

struct Phase {
  std::string name;      // approach, descend, close, lift, move, lower, open, retreat, reach, pull, press, raise
  std::string label;     // e.g. "lift the red cube"
  Vec3 target;           // commanded end-effector position at the end of the phase
  double gripper = 1.0;  // gripper command during the phase: 1 open, 0 close
  int frames = 0;        // duration
};

struct Plan {
  Task task = Task::kPickPlace;
  Vec3 start;            // commanded position before the first phase (= layout.home)
  std::vector<Phase> phases;
  int frames() const;
};

// The scripted controller's phases for `task` in `layout` at `fps` frames per second.
Plan MakePlan(Task task, const Layout& layout, int fps);

// The MJCF document of the world with offscreen buffers of width x height.
std::string SceneXml(int width, int height);

// Camera names in the MJCF and the LeRobot feature keys they are written under.
struct CameraSpec {
  const char* mjcf_name;
  const char* feature_key;
};
constexpr CameraSpec kCameras[] = {
    {"front", "observation.images.front"},
    {"wrist", "observation.images.wrist"},
};

// SplitMix64: a tiny, portable generator (std:: distributions differ between libraries).
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed) {}
  uint64_t Next();
  double Uniform(double lo, double hi);  // [lo, hi)

 private:
  uint64_t state_;
};

}  // namespace demian::sample
