#include "sample/sim.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <utility>

namespace demian::sample {

namespace {

constexpr double kFingerSpeed = 0.1;  // m/s per finger: a full close takes 0.5 s

// Frees a model and the VFS used to load it whatever path Create takes.
struct VfsDeleter {
  void operator()(mjVFS* vfs) const {
    mj_deleteVFS(vfs);
    delete vfs;
  }
};

}  // namespace

Simulator::~Simulator() {
  if (data_ != nullptr) mj_deleteData(data_);
  if (model_ != nullptr) mj_deleteModel(model_);
}

Simulator::Simulator(Simulator&& other) noexcept { *this = std::move(other); }

Simulator& Simulator::operator=(Simulator&& other) noexcept {
  if (this == &other) return *this;
  if (data_ != nullptr) mj_deleteData(data_);
  if (model_ != nullptr) mj_deleteModel(model_);
  // Every member is a plain value or an owning pointer moved out below.
  model_ = std::exchange(other.model_, nullptr);
  data_ = std::exchange(other.data_, nullptr);
  q_gripper_ = other.q_gripper_;
  q_finger_left_ = other.q_finger_left_;
  q_finger_right_ = other.q_finger_right_;
  v_gripper_ = other.v_gripper_;
  v_finger_left_ = other.v_finger_left_;
  v_finger_right_ = other.v_finger_right_;
  for (int k = 0; k < 2; ++k) {
    q_cube_[k] = other.q_cube_[k];
    v_cube_[k] = other.v_cube_[k];
    body_pad_[k] = other.body_pad_[k];
  }
  q_drawer_ = other.q_drawer_;
  v_drawer_ = other.v_drawer_;
  q_button_ = other.q_button_;
  v_button_ = other.v_button_;
  body_cabinet_ = other.body_cabinet_;
  body_button_ = other.body_button_;
  layout_ = other.layout_;
  frame_ = other.frame_;
  last_target_ = other.last_target_;
  last_command_ = other.last_command_;
  finger_command_ = other.finger_command_;
  holding_cube_ = other.holding_cube_;
  cube_offset_ = other.cube_offset_;
  holding_handle_ = other.holding_handle_;
  handle_grasp_x_ = other.handle_grasp_x_;
  drawer_at_grasp_ = other.drawer_at_grasp_;
  button_max_depth_ = other.button_max_depth_;
  return *this;
}

Result<Simulator> Simulator::Create(int width, int height) {
  const std::string xml = SceneXml(width, height);
  // mjVFS holds 2000 fixed-size names (about 2 MB): keep it off the stack.
  std::unique_ptr<mjVFS, VfsDeleter> vfs(new mjVFS);
  mj_defaultVFS(vfs.get());
  const char* kName = "demian_sample.xml";
  if (mj_makeEmptyFileVFS(vfs.get(), kName, static_cast<int>(xml.size())) != 0) {
    return Status::Internal("MuJoCo: cannot create the in-memory MJCF file");
  }
  int slot = mj_findFileVFS(vfs.get(), kName);
  std::memcpy(vfs->filedata[slot], xml.data(), xml.size());
  char error[1000] = {0};
  mjModel* model = mj_loadXML(kName, vfs.get(), error, sizeof(error));
  if (model == nullptr) return Status::Internal(std::string("MuJoCo rejected the sample MJCF: ") + error);
  mjData* data = mj_makeData(model);
  if (data == nullptr) {
    mj_deleteModel(model);
    return Status::Internal("MuJoCo: cannot allocate mjData for the sample model");
  }
  Simulator sim(model, data);
  auto joint = [&](const char* name, int* qadr, int* vadr) -> Status {
    int id = mj_name2id(model, mjOBJ_JOINT, name);
    if (id < 0) return Status::Internal(std::string("sample MJCF lacks joint ") + name);
    *qadr = model->jnt_qposadr[id];
    if (vadr != nullptr) *vadr = model->jnt_dofadr[id];
    return Status::Ok();
  };
  auto body = [&](const char* name, int* id) -> Status {
    *id = mj_name2id(model, mjOBJ_BODY, name);
    return *id < 0 ? Status::Internal(std::string("sample MJCF lacks body ") + name) : Status::Ok();
  };
  DEMIAN_RETURN_IF_ERROR(joint("gx", &sim.q_gripper_, &sim.v_gripper_));
  // gx, gy, gz are declared in that order, so their qpos and dof addresses are consecutive.
  int gz_q = 0, gz_v = 0;
  DEMIAN_RETURN_IF_ERROR(joint("gz", &gz_q, &gz_v));
  if (gz_q != sim.q_gripper_ + 2 || gz_v != sim.v_gripper_ + 2) {
    return Status::Internal("sample MJCF: gripper joints are not consecutive");
  }
  DEMIAN_RETURN_IF_ERROR(joint("finger_left", &sim.q_finger_left_, &sim.v_finger_left_));
  DEMIAN_RETURN_IF_ERROR(joint("finger_right", &sim.q_finger_right_, &sim.v_finger_right_));
  DEMIAN_RETURN_IF_ERROR(joint("cube", &sim.q_cube_[kRed], &sim.v_cube_[kRed]));
  DEMIAN_RETURN_IF_ERROR(joint("cube_blue", &sim.q_cube_[kBlue], &sim.v_cube_[kBlue]));
  DEMIAN_RETURN_IF_ERROR(joint("drawer", &sim.q_drawer_, &sim.v_drawer_));
  DEMIAN_RETURN_IF_ERROR(joint("button", &sim.q_button_, &sim.v_button_));
  DEMIAN_RETURN_IF_ERROR(body("pad", &sim.body_pad_[kGreen]));
  DEMIAN_RETURN_IF_ERROR(body("pad_yellow", &sim.body_pad_[kYellow]));
  DEMIAN_RETURN_IF_ERROR(body("cabinet", &sim.body_cabinet_));
  DEMIAN_RETURN_IF_ERROR(body("button", &sim.body_button_));
  return sim;
}

namespace {
// Where absent cubes and pads wait: below the table top, out of every camera's view.
Vec3 Parking(int k) { return {0.5, -0.1 + 0.2 * k, -0.4}; }
}  // namespace

void Simulator::Reset(const Layout& layout) {
  layout_ = layout;
  mj_resetData(model_, data_);
  // Fixtures are static bodies: moving them in the model is how MuJoCo re-places them.
  for (int k = 0; k < 3; ++k) {
    for (int c = 0; c < 2; ++c) {
      model_->body_pos[3 * body_pad_[c] + k] = layout.pad_present[c] ? layout.pad[c][k] : Parking(c)[k];
    }
    model_->body_pos[3 * body_cabinet_ + k] = layout.cabinet[k];
    model_->body_pos[3 * body_button_ + k] = layout.button[k];
  }
  double* q = data_->qpos;
  for (int c = 0; c < 2; ++c) {
    const Vec3 at = layout.cube_present[c] ? layout.cube[c] : Parking(c);
    for (int k = 0; k < 3; ++k) q[q_cube_[c] + k] = at[k];
    q[q_cube_[c] + 3] = 1;
    q[q_cube_[c] + 4] = q[q_cube_[c] + 5] = q[q_cube_[c] + 6] = 0;
  }
  for (int k = 0; k < 3; ++k) q[q_gripper_ + k] = layout.home[k];
  q[q_finger_left_] = q[q_finger_right_] = kFingerTravel;
  q[q_drawer_] = std::clamp(layout.drawer_open, 0.0, kDrawerTravel);
  q[q_button_] = 0;
  finger_command_ = kFingerTravel;
  holding_cube_ = -1;
  holding_handle_ = false;
  button_max_depth_ = 0;
  frame_ = 0;
  last_target_ = layout.home;
  last_command_ = 1.0;
  mj_forward(model_, data_);
}

void Simulator::Park() {
  for (int c = 0; c < 2; ++c) {
    if (layout_.cube_present[c]) continue;
    const Vec3 at = Parking(c);
    for (int k = 0; k < 3; ++k) data_->qpos[q_cube_[c] + k] = at[k];
    for (int k = 0; k < 6; ++k) data_->qvel[v_cube_[c] + k] = 0;
  }
}

void Simulator::Step(const Vec3& target, double command) {
  double* q = data_->qpos;
  const double dt = model_->opt.timestep;
  Vec3 eef = {q[q_gripper_], q[q_gripper_ + 1], q[q_gripper_ + 2]};
  const Vec3 handle = layout_.HandleCentre(q[q_drawer_]);
  auto between_fingers = [&](const Vec3& p, double dz_tolerance) {
    return std::abs(eef[0] - p[0]) < 0.02 && std::abs(eef[1] - p[1]) < 0.02 &&
           p[2] > eef[2] - kFingerTipBelowEef - dz_tolerance && p[2] < eef[2] + 0.045;
  };
  const bool closing = command < 0.5;
  int cube_between = -1;
  Vec3 cube_at{};
  for (int c = 0; c < 2 && cube_between < 0; ++c) {
    const Vec3 at = {q[q_cube_[c]], q[q_cube_[c] + 1], q[q_cube_[c] + 2]};
    if (layout_.cube_present[c] && between_fingers(at, 0.0)) {
      cube_between = c;
      cube_at = at;
    }
  }
  const bool handle_between = between_fingers(handle, 0.0);

  // Fingers stop where they meet an object (the objects do not collide with the fingers).
  double goal = command * kFingerTravel;
  if (closing && cube_between >= 0) goal = std::max(goal, kCubeHalf);
  if (closing && handle_between) goal = std::max(goal, kHandleHalfWidth);
  const double max_delta = kFingerSpeed * dt;
  finger_command_ += std::clamp(goal - finger_command_, -max_delta, max_delta);

  const int gripper_act = 0;  // actuators in MJCF order: gx gy gz finger_left finger_right
  for (int k = 0; k < 3; ++k) data_->ctrl[gripper_act + k] = target[k];
  data_->ctrl[3] = data_->ctrl[4] = finger_command_;
  // Gravity compensation on the gripper's dofs, as a real arm controller would do.
  for (int k = 0; k < 3; ++k) data_->qfrc_applied[v_gripper_ + k] = data_->qfrc_bias[v_gripper_ + k];
  data_->qfrc_applied[v_finger_left_] = data_->qfrc_bias[v_finger_left_];
  data_->qfrc_applied[v_finger_right_] = data_->qfrc_bias[v_finger_right_];

  mj_step(model_, data_);
  Park();

  eef = {q[q_gripper_], q[q_gripper_ + 1], q[q_gripper_ + 2]};
  const double finger = std::max(q[q_finger_left_], q[q_finger_right_]);

  if (holding_cube_ < 0 && closing && cube_between >= 0 && finger <= kCubeHalf + 0.002) {
    holding_cube_ = cube_between;
    for (int k = 0; k < 3; ++k) cube_offset_[k] = cube_at[k] - eef[k];
  } else if (holding_cube_ >= 0 && !closing) {
    holding_cube_ = -1;
  }
  if (holding_cube_ >= 0) {
    const int c = holding_cube_;
    for (int k = 0; k < 3; ++k) q[q_cube_[c] + k] = eef[k] + cube_offset_[k];
    for (int k = 0; k < 6; ++k) data_->qvel[v_cube_[c] + k] = 0;
  }

  if (!holding_handle_ && closing && handle_between && finger <= kHandleHalfWidth + 0.002) {
    holding_handle_ = true;
    handle_grasp_x_ = eef[0];
    drawer_at_grasp_ = q[q_drawer_];
  } else if (holding_handle_ && !closing) {
    holding_handle_ = false;
  }
  if (holding_handle_) {
    // The drawer opens towards the robot (-x): pulling the handle back by d opens it by d.
    q[q_drawer_] = std::clamp(drawer_at_grasp_ + (handle_grasp_x_ - eef[0]), 0.0, kDrawerTravel);
    data_->qvel[v_drawer_] = 0;
  }

  double depth = 0;
  if (std::abs(eef[0] - layout_.button[0]) < 0.025 && std::abs(eef[1] - layout_.button[1]) < 0.025) {
    depth = std::clamp(kButtonTopRest - (eef[2] - kFingerTipBelowEef), 0.0, kButtonTravel);
  }
  q[q_button_] = -depth;
  data_->qvel[v_button_] = 0;
  button_max_depth_ = std::max(button_max_depth_, depth);
}

void Simulator::StepFrame(const Vec3& target, double gripper, int fps) {
  const double frame_end = static_cast<double>(frame_ + 1) / fps;
  // Step up to the frame's end; 1e-9 absorbs rounding in the accumulated mjData::time.
  while (data_->time < frame_end - 1e-9) Step(target, gripper);
  ++frame_;
  last_target_ = target;
  last_command_ = gripper;
  mj_forward(model_, data_);
}

FrameRecord Simulator::Observe() const {
  FrameRecord r;
  r.frame = frame_;
  const int site = 0;  // the only site: "eef"
  for (int k = 0; k < 3; ++k) r.eef[k] = data_->site_xpos[3 * site + k];
  double opening = 0.5 * (data_->qpos[q_finger_left_] + data_->qpos[q_finger_right_]) / kFingerTravel;
  r.opening = std::clamp(opening, 0.0, 1.0);
  r.target = last_target_;
  r.command = last_command_;
  return r;
}

WorldState Simulator::World() const {
  WorldState w;
  const double* q = data_->qpos;
  const FrameRecord r = Observe();
  w.eef = r.eef;
  w.opening = r.opening;
  for (int c = 0; c < 2; ++c) {
    w.cube[c] = {q[q_cube_[c]], q[q_cube_[c] + 1], q[q_cube_[c] + 2]};
    w.cube_present[c] = layout_.cube_present[c];
    w.holding[c] = holding_cube_ == c;
    w.pad[c] = layout_.pad[c];
    w.pad_present[c] = layout_.pad_present[c];
  }
  w.drawer = q[q_drawer_];
  w.handle = layout_.HandleCentre(w.drawer);
  w.button = layout_.button;
  w.button_depth = -q[q_button_];
  w.button_max_depth = button_max_depth_;
  return w;
}

Status Simulator::Run(const Layout& layout, const Plan& plan, int fps, const FrameFn& on_frame,
                      const std::vector<Vec3>* perturbation) {
  Reset(layout);
  const int frames = plan.frames();
  for (int f = 0; f < frames; ++f) {
    FrameRecord r = Observe();
    r.time = static_cast<double>(f) / fps;
    // The command held over [f, f + 1): where the plan wants the gripper at the next frame.
    plan.CommandAt(static_cast<double>(f + 1), &r.target, &r.command);
    DEMIAN_RETURN_IF_ERROR(on_frame(r, data_));
    Vec3 executed = r.target;
    if (perturbation != nullptr && static_cast<size_t>(f) < perturbation->size())
      for (int k = 0; k < 3; ++k) executed[k] += (*perturbation)[static_cast<size_t>(f)][k];
    StepFrame(executed, r.command, fps);
  }
  return Status::Ok();
}

}  // namespace demian::sample
