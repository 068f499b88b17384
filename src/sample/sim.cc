#include "sample/sim.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <utility>

namespace demian::sample {

namespace {

constexpr double kFingerSpeed = 0.1;  // m/s per finger: a full close takes 0.5 s

// Minimum-jerk position profile on [0, 1].
double MinJerk(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
}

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
  q_cube_ = other.q_cube_;
  v_gripper_ = other.v_gripper_;
  v_finger_left_ = other.v_finger_left_;
  v_finger_right_ = other.v_finger_right_;
  v_cube_ = other.v_cube_;
  q_drawer_ = other.q_drawer_;
  v_drawer_ = other.v_drawer_;
  q_button_ = other.q_button_;
  v_button_ = other.v_button_;
  body_pad_ = other.body_pad_;
  body_cabinet_ = other.body_cabinet_;
  body_button_ = other.body_button_;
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
  DEMIAN_RETURN_IF_ERROR(joint("cube", &sim.q_cube_, &sim.v_cube_));
  DEMIAN_RETURN_IF_ERROR(joint("drawer", &sim.q_drawer_, &sim.v_drawer_));
  DEMIAN_RETURN_IF_ERROR(joint("button", &sim.q_button_, &sim.v_button_));
  DEMIAN_RETURN_IF_ERROR(body("pad", &sim.body_pad_));
  DEMIAN_RETURN_IF_ERROR(body("cabinet", &sim.body_cabinet_));
  DEMIAN_RETURN_IF_ERROR(body("button", &sim.body_button_));
  return sim;
}

void Simulator::Reset(const Layout& layout) {
  layout_ = layout;
  mj_resetData(model_, data_);
  // Fixtures are static bodies: moving them in the model is how MuJoCo re-places them.
  for (int k = 0; k < 3; ++k) {
    model_->body_pos[3 * body_pad_ + k] = layout.pad[k];
    model_->body_pos[3 * body_cabinet_ + k] = layout.cabinet[k];
    model_->body_pos[3 * body_button_ + k] = layout.button[k];
  }
  double* q = data_->qpos;
  for (int k = 0; k < 3; ++k) q[q_cube_ + k] = layout.cube[k];
  q[q_cube_ + 3] = 1;
  q[q_cube_ + 4] = q[q_cube_ + 5] = q[q_cube_ + 6] = 0;
  for (int k = 0; k < 3; ++k) q[q_gripper_ + k] = layout.home[k];
  q[q_finger_left_] = q[q_finger_right_] = kFingerTravel;
  q[q_drawer_] = 0;
  q[q_button_] = 0;
  finger_command_ = kFingerTravel;
  holding_cube_ = false;
  holding_handle_ = false;
  mj_forward(model_, data_);
}

void Simulator::Step(const Vec3& target, double command) {
  double* q = data_->qpos;
  const double dt = model_->opt.timestep;
  Vec3 eef = {q[q_gripper_], q[q_gripper_ + 1], q[q_gripper_ + 2]};
  const Vec3 cube = {q[q_cube_], q[q_cube_ + 1], q[q_cube_ + 2]};
  const Vec3 handle = layout_.HandleCentre(q[q_drawer_]);
  auto between_fingers = [&](const Vec3& p, double dz_tolerance) {
    return std::abs(eef[0] - p[0]) < 0.02 && std::abs(eef[1] - p[1]) < 0.02 &&
           p[2] > eef[2] - kFingerTipBelowEef - dz_tolerance && p[2] < eef[2] + 0.045;
  };
  const bool closing = command < 0.5;
  const bool cube_between = between_fingers(cube, 0.0);
  const bool handle_between = between_fingers(handle, 0.0);

  // Fingers stop where they meet an object (the objects do not collide with the fingers).
  double goal = command * kFingerTravel;
  if (closing && cube_between) goal = std::max(goal, kCubeHalf);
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

  eef = {q[q_gripper_], q[q_gripper_ + 1], q[q_gripper_ + 2]};
  const double finger = std::max(q[q_finger_left_], q[q_finger_right_]);

  if (!holding_cube_ && closing && cube_between && finger <= kCubeHalf + 0.002) {
    holding_cube_ = true;
    for (int k = 0; k < 3; ++k) cube_offset_[k] = cube[k] - eef[k];
  } else if (holding_cube_ && !closing) {
    holding_cube_ = false;
  }
  if (holding_cube_) {
    for (int k = 0; k < 3; ++k) q[q_cube_ + k] = eef[k] + cube_offset_[k];
    for (int k = 0; k < 6; ++k) data_->qvel[v_cube_ + k] = 0;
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
}

Status Simulator::Run(const Layout& layout, const Plan& plan, int fps, const FrameFn& on_frame) {
  Reset(layout);
  // Phase k covers frames [start[k], start[k+1]); its target ramps from the previous target.
  std::vector<int> start;
  std::vector<Vec3> from;
  int frame_at = 0;
  Vec3 previous = plan.start;
  for (const auto& p : plan.phases) {
    start.push_back(frame_at);
    from.push_back(previous);
    frame_at += p.frames;
    previous = p.target;
  }
  auto command_at = [&](double frame_time, Vec3* target, double* gripper) {
    *target = plan.phases.empty() ? plan.start : plan.phases.back().target;
    *gripper = plan.phases.empty() ? 1.0 : plan.phases.back().gripper;
    for (size_t k = 0; k < plan.phases.size(); ++k) {
      const auto& p = plan.phases[k];
      if (frame_time < start[k] + p.frames) {
        double s = MinJerk((frame_time - start[k]) / p.frames);
        for (int i = 0; i < 3; ++i) (*target)[i] = from[k][i] + s * (p.target[i] - from[k][i]);
        *gripper = p.gripper;
        return;
      }
    }
  };

  const int frames = plan.frames();
  for (int f = 0; f < frames; ++f) {
    const double frame_start = static_cast<double>(f) / fps;
    // Step up to the frame's time; 1e-9 absorbs rounding in the accumulated mjData::time.
    while (data_->time < frame_start - 1e-9) {
      Vec3 target;
      double gripper;
      command_at(data_->time * fps, &target, &gripper);
      Step(target, gripper);
    }
    mj_forward(model_, data_);
    FrameRecord r;
    r.frame = f;
    r.time = frame_start;
    int site = 0;  // the only site: "eef"
    for (int k = 0; k < 3; ++k) r.eef[k] = data_->site_xpos[3 * site + k];
    double opening = 0.5 * (data_->qpos[q_finger_left_] + data_->qpos[q_finger_right_]) / kFingerTravel;
    r.opening = std::clamp(opening, 0.0, 1.0);
    command_at(static_cast<double>(f), &r.target, &r.command);
    DEMIAN_RETURN_IF_ERROR(on_frame(r, data_));
  }
  return Status::Ok();
}

}  // namespace demian::sample
