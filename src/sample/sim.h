// sim.h — runs one scripted episode of the sample world in MuJoCo.
//
// The Simulator owns the compiled model (from SceneXml) and one mjData. Run() places the objects
// of a Layout, then follows a Plan: every physics step (2 ms) it sets the gripper's position
// targets from the plan's minimum-jerk profile, rate-limits the finger command, compensates
// gravity on the gripper, and applies the kinematic assists (a closed gripper around the cube
// carries it; around the handle it drags the drawer; fingertips below the button cap push it
// down). Once per frame (1/fps) it hands a FrameRecord and the mjData, with kinematics current,
// to the caller (which renders it).
//
// Ownership: owns mjModel and mjData (freed in the destructor). Movable, not copyable.
// Thread-safety: one thread at a time.
//
// Errors: kInternal when MuJoCo rejects the generated MJCF (a bug here); Run returns the
// callback's first error unchanged.
#pragma once

#include <functional>
#include <memory>

#include <mujoco/mujoco.h>

#include "common/status.h"
#include "sample/scene.h"

namespace demian::sample {

struct FrameRecord {
  int frame = 0;          // episode-relative
  double time = 0;        // frame / fps
  Vec3 eef{};             // measured end-effector position (base frame)
  double opening = 1.0;   // measured gripper opening in [0, 1], 1 = fully open
  Vec3 target{};          // commanded end-effector position
  double command = 1.0;   // commanded gripper: 1 open, 0 close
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

  using FrameFn = std::function<Status(const FrameRecord&, mjData*)>;
  // Runs `plan` in `layout` and calls `on_frame` for frames 0 .. plan.frames()-1.
  Status Run(const Layout& layout, const Plan& plan, int fps, const FrameFn& on_frame);

 private:
  Simulator(mjModel* model, mjData* data) : model_(model), data_(data) {}
  void Reset(const Layout& layout);
  void Step(const Vec3& target, double command);

  mjModel* model_ = nullptr;
  mjData* data_ = nullptr;
  // Addresses resolved once from names.
  int q_gripper_ = 0, q_finger_left_ = 0, q_finger_right_ = 0, q_cube_ = 0, v_cube_ = 0;
  int v_gripper_ = 0, v_finger_left_ = 0, v_finger_right_ = 0;
  int q_drawer_ = 0, v_drawer_ = 0, q_button_ = 0, v_button_ = 0;
  int body_pad_ = 0, body_cabinet_ = 0, body_button_ = 0;
  // Per-episode state of the kinematic assists.
  Layout layout_{};
  double finger_command_ = kFingerTravel;  // rate-limited finger target (m)
  bool holding_cube_ = false;
  Vec3 cube_offset_{};
  bool holding_handle_ = false;
  double handle_grasp_x_ = 0, drawer_at_grasp_ = 0;
};

}  // namespace demian::sample
