// scene.h — the sample robot's world (MJCF text), its per-episode layout, and the scripted
// controller's plan for each task.
//
// The world, in the robot base frame (+x forward, away from the base; +y left; +z up; metres;
// the table top is z = 0): a free-floating two-finger parallel gripper driven by three slide
// joints (x, y, z) with position actuators, over a table holding a red and a blue cube, a green
// and a yellow pad, a cabinet with a drawer (slide joint, vertical handle facing the robot) and a
// push button (slide joint). Two cameras: "front" (fixed, above the robot base, looking forward and down at the table)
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

// What a task asks for (tasks.h names the tasks; these are the skills the world supports).
enum class Skill { kPickPlace = 0, kOpenDrawer = 1, kCloseDrawer = 2, kPressButton = 3 };

// Colours of the two cubes and the two pads (indices into Layout::cube / Layout::pad).
constexpr int kRed = 0, kBlue = 1;     // cubes
constexpr int kGreen = 0, kYellow = 1; // pads
const char* CubeColor(int cube);       // "red" | "blue"
const char* PadColor(int pad);         // "green" | "yellow"

// Geometry constants shared by the MJCF, the controller and the metadata.
constexpr double kCubeHalf = 0.015;        // the cubes are 3 cm wide
constexpr double kPadHalf = 0.04;          // the pads are 8 cm squares, 4 mm thick
constexpr double kPadTop = 0.004;
constexpr double kFingerTravel = 0.05;     // each finger's inner face moves 0..5 cm from the centre
constexpr double kFingerTipBelowEef = 0.015;  // fingertips reach this far below the eef point
constexpr double kHandleHalfWidth = 0.008;    // the drawer handle is a 1.6 cm vertical bar
constexpr double kDrawerTravel = 0.2;
constexpr double kButtonTravel = 0.012;
constexpr double kButtonTopRest = 0.04;    // height of the button cap's top when released

// Where things are in one episode (randomised per episode from the seed). An absent cube or
// pad is parked out of sight below the table and takes no part in the episode.
struct Layout {
  Vec3 home{};                // the gripper's start position
  Vec3 cube[2]{};             // cube centres, by colour (kRed, kBlue)
  bool cube_present[2] = {true, false};
  Vec3 pad[2]{};              // pad centres on the table (top surface at kPadTop), by colour
  bool pad_present[2] = {true, false};
  Vec3 cabinet{};             // cabinet body origin (front face at cabinet[0] - 0.1, centre of the front)
  double drawer_open = 0;     // the drawer's opening at the start (m, 0 closed)
  Vec3 button{};              // button base origin on the table
  Vec3 HandleCentre(double drawer_open) const;  // the handle bar's centre for a drawer opening
};

// What a layout must contain; everything else is a distractor, present or not by the seed.
struct LayoutNeeds {
  bool cube[2] = {false, false};
  bool pad[2] = {false, false};
  bool drawer_starts_open = false;
  // Which colour takes which row: bit 0 set = the red cube in the near row, bit 1 set = the
  // green pad in the near row; -1 = drawn from the seed (a fair coin each). Every other number
  // of the layout is the same whichever value this has.
  int rows = -1;
};

// Deterministic layout for (seed, episode): same inputs, same numbers, on every platform.
Layout MakeLayout(uint64_t seed, int episode, const LayoutNeeds& needs);

// The row assignment (LayoutNeeds::rows) of a task's k-th demonstration in `demian sample
// --seed SEED`: blocked randomisation, so that each run of four consecutive demonstrations of a
// task holds each of the four assignments once, in an order drawn from (seed, task, k / 4).
// Independent coins leave 20 demonstrations with as few as 1 of an assignment (data seed 0:
// 9, 6, 4, 1), and a policy fails the assignment it has barely seen (docs/experiment.md).
int BalancedRows(uint64_t seed, int task_index, int k);

struct Phase {
  std::string name;      // approach, descend, close, lift, move, lower, open, retreat, reach, pull, push, press, raise
  std::string label;     // e.g. "lift the red cube"
  Vec3 target;           // commanded end-effector position at the end of the phase
  double gripper = 1.0;  // gripper command during the phase: 1 open, 0 close
  int frames = 0;        // duration
};

struct Plan {
  Skill skill = Skill::kPickPlace;
  Vec3 start;            // commanded position before the first phase
  std::vector<Phase> phases;
  int frames() const;
  // The commanded target and gripper at (fractional) frame time t: minimum-jerk from the previous
  // phase's target; past the end, the last phase's target.
  void CommandAt(double t, Vec3* target, double* gripper) const;
};

// What the scripted controller is asked to do: a skill and, for kPickPlace, which cube onto
// which pad.
struct Goal {
  Skill skill = Skill::kPickPlace;
  int cube = kRed;
  int pad = kGreen;
};

// The scripted controller's phases for `goal` from end-effector position `start` with the
// gripper `start_gripper` (1 open) at `fps` frames per second, using the object positions of
// `layout` (its `home` is ignored). A plan that starts with the gripper closed first opens it
// and rises 5 cm (it may be holding what the previous goal left).
Plan MakePlan(const Goal& goal, const Layout& layout, const Vec3& start, double start_gripper, int fps);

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
