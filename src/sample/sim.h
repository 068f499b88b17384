// sim.h — the sample world in MuJoCo: scripted episodes for `demian sample` and closed-loop
// control for `demian eval`.
//
// The Simulator owns the compiled model (from SceneXml) and one mjData. Reset() places the
// objects of a Layout; StepFrame() advances one control step (1/fps) holding an end-effector
// target and gripper command (zero-order hold): every physics step (2 ms) it sets the gripper's
// position targets, rate-limits the finger command, compensates gravity on the gripper, and
// applies the kinematic assists (a closed gripper around a cube carries it; around the handle it
// drags the drawer; fingertips below the button cap push it down). Observe() and World() read
// the state back. Run() is the scripted loop of `demian sample`: Reset, then per frame hand a
// FrameRecord and the mjData (kinematics current) to the caller, then StepFrame with the plan's
// command for the next frame. The evaluation harness does the same with a policy's actions, so
// demonstrations and evaluation share one dynamics.
//
// Ownership: owns mjModel and mjData (freed in the destructor). Movable, not copyable.
// Thread-safety: one thread at a time; distinct Simulators are independent.
//
// Errors: kInternal when MuJoCo rejects the generated MJCF (a bug here); Run returns the
// callback's first error unchanged.
#pragma once

#include <functional>
#include <memory>
#include <vector>

#include <mujoco/mujoco.h>

#include "common/status.h"
#include "sample/scene.h"

namespace demian::sample {

struct FrameRecord {
  int frame = 0;          // episode-relative
  double time = 0;        // frame / fps
  Vec3 eef{};             // measured end-effector position (base frame)
  double opening = 1.0;   // measured gripper opening in [0, 1], 1 = fully open
  Vec3 target{};          // commanded end-effector position (held until the next frame)
  double command = 1.0;   // commanded gripper: 1 open, 0 close
};

// The simulator state the success predicates read (tasks.h).
struct WorldState {
  Vec3 eef{};
  double opening = 1.0;
  Vec3 cube[2]{};               // by colour; meaningless when absent
  bool cube_present[2] = {false, false};
  bool holding[2] = {false, false};  // the gripper carries the cube
  Vec3 pad[2]{};
  bool pad_present[2] = {false, false};
  double drawer = 0;            // opening, m
  Vec3 handle{};                // handle bar centre now
  Vec3 button{};                // button base origin
  double button_depth = 0;      // now
  double button_max_depth = 0;  // deepest since Reset
};

class Simulator {
 public:
  static Result<Simulator> Create(int width, int height);

  ~Simulator();
  Simulator(Simulator&& other) noexcept;
  Simulator& operator=(Simulator&& other) noexcept;
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  const mjModel* model() const { return model_; }
  mjData* data() { return data_; }  // kinematics current after Reset/StepFrame

  // Places `layout` (the gripper at layout.home, open) and starts a new episode at frame 0.
  void Reset(const Layout& layout);
  // One control step of 1/fps seconds holding `target` and `gripper` (>= 0.5 open).
  void StepFrame(const Vec3& target, double gripper, int fps);
  // The measured state at the current frame (target/command: the last StepFrame's).
  FrameRecord Observe() const;
  WorldState World() const;
  int frame() const { return frame_; }

  using FrameFn = std::function<Status(const FrameRecord&, mjData*)>;
  // Runs `plan` in `layout` and calls `on_frame` for frames 0 .. plan.frames()-1; the record's
  // target/command are what the plan commands for the step that follows the frame. With
  // `perturbation`, the target executed after frame f is the plan's plus perturbation[f] (a
  // Vec3 per frame; the record keeps the plan's target: DART's noise-injected demonstrations,
  // whose recorded actions correct from the perturbed states).
  Status Run(const Layout& layout, const Plan& plan, int fps, const FrameFn& on_frame,
             const std::vector<Vec3>* perturbation = nullptr);

 private:
  Simulator(mjModel* model, mjData* data) : model_(model), data_(data) {}
  void Step(const Vec3& target, double command);
  void Park();

  mjModel* model_ = nullptr;
  mjData* data_ = nullptr;
  // Addresses resolved once from names.
  int q_gripper_ = 0, q_finger_left_ = 0, q_finger_right_ = 0, q_cube_[2] = {0, 0}, v_cube_[2] = {0, 0};
  int v_gripper_ = 0, v_finger_left_ = 0, v_finger_right_ = 0;
  int q_drawer_ = 0, v_drawer_ = 0, q_button_ = 0, v_button_ = 0;
  int body_pad_[2] = {0, 0}, body_cabinet_ = 0, body_button_ = 0;
  // Per-episode state of the kinematic assists.
  Layout layout_{};
  int frame_ = 0;
  Vec3 last_target_{};
  double last_command_ = 1.0;
  double finger_command_ = kFingerTravel;  // rate-limited finger target (m)
  int holding_cube_ = -1;                  // colour held, -1 none
  Vec3 cube_offset_{};
  bool holding_handle_ = false;
  double handle_grasp_x_ = 0, drawer_at_grasp_ = 0;
  double button_max_depth_ = 0;
};

}  // namespace demian::sample
