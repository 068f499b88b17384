#include "sample/molmobot.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "dataset/hdf5_lzf.h"
#include "dataset/hdf5_util.h"
#include "video/encoder.h"

namespace demian::sample {
namespace {

namespace fs = std::filesystem;
using dataset::Hid;
using nlohmann::json;

constexpr size_t kRowBytes = 2000;       // the authors' str_max_len for dict sensors
constexpr size_t kTaskInfoBytes = 4000;  // TaskInfoSensor's
constexpr const char* kH5Name = "trajectories_batch_1_of_1.h5";
constexpr const char* kBatchSuffix = "_batch_1_of_1";

// Phase ids (the planner's numbering) and their names, as get_all_phases() reports them.
const char* const kPhaseNames[] = {"unknown", "gripper-open", "pregrasp", "grasp",   "gripper-close",
                                   "lift",    "preplace",     "place",    "retreat", "go_home"};

struct Point {
  double x = 0, y = 0, z = 0;
};
Point Lerp(const Point& a, const Point& b, double t) {
  return {a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t, a.z + (b.z - a.z) * t};
}

// One scripted step: the pose the TCP is at, the gripper command issued there, its phase.
struct Step {
  Point tcp;
  bool close = false;  // gripper command: closed (255) or open (0)
  double finger = 0;   // measured finger joint (0 open .. 0.824 closed; 0.45 on the object)
  int64_t phase = 0;
  std::array<double, 7> arm{};
};

// The phase script: (phase, steps) per trajectory; trajectory 1 approaches more slowly.
std::vector<std::pair<int64_t, int>> Script(int traj) {
  int slow = traj % 2;
  return {{1, 2}, {2, 6 + 2 * slow}, {3, 4}, {4, 3}, {5, 4}, {6, 6}, {7, 4}, {1, 3}, {8, 4}, {9, 5}};
}

std::vector<Step> Simulate(int traj) {
  const Point home{0.40, 0.0, 0.40};
  const Point object{0.55, 0.10 + 0.05 * traj, 0.05};
  const Point bowl{0.45, -0.20, 0.05};
  auto target = [&](int64_t phase, const Point& at) -> Point {
    switch (phase) {
      case 2:
        return {object.x, object.y, 0.20};  // pregrasp: above the object
      case 3:
        return {object.x, object.y, 0.08};  // grasp: down to it
      case 5:
        return {object.x, object.y, 0.30};  // lift
      case 6:
        return {bowl.x, bowl.y, 0.30};  // preplace: above the bowl
      case 7:
        return {bowl.x, bowl.y, 0.14};  // place
      case 8:
        return {bowl.x, bowl.y, 0.30};  // retreat: up
      case 9:
        return home;  // go_home
      default:
        return at;  // gripper phases hold still
    }
  };
  std::vector<Step> steps;
  Point at = home;
  bool closed = false;
  double finger = 0;
  for (const auto& [phase, n] : Script(traj)) {
    Point from = at, to = target(phase, at);
    if (phase == 4) closed = true;
    if (phase == 1) closed = false;
    for (int i = 0; i < n; ++i) {
      Step s;
      s.phase = phase;
      s.tcp = Lerp(from, to, static_cast<double>(i) / n);
      s.close = closed;
      // The fingers follow the command within two steps and stop on the object.
      double goal = closed ? 0.45 : 0.0;
      finger += std::clamp(goal - finger, -0.25, 0.25);
      s.finger = finger;
      for (int j = 0; j < 7; ++j) s.arm[j] = 0.1 * j + 0.8 * s.tcp.x - 0.5 * s.tcp.y + 0.3 * s.tcp.z * (j % 2 ? -1 : 1);
      steps.push_back(s);
    }
    at = to;
  }
  return steps;
}

std::vector<double> Round(const std::array<double, 7>& a) {
  std::vector<double> v;
  for (double x : a) v.push_back(std::round(x * 1e6) / 1e6);
  return v;
}

// The HDF5 writing the authors' h5py code does, with the C API.
class H5Writer {
 public:
  Status Open(const std::string& path) {
    dataset::QuietHdf5();
    DEMIAN_RETURN_IF_ERROR(dataset::RegisterLzfFilter());
    file_ = Hid(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT));
    if (!file_.ok()) return Status::Io(path + ": cannot create HDF5 file");
    path_ = path;
    return Status::Ok();
  }
  hid_t file() const { return file_.get(); }

  Result<Hid> Group(hid_t parent, const std::string& name) {
    Hid g(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
    if (!g.ok()) return Status::Internal(path_ + ": cannot create group " + name);
    return g;
  }

  // An LZF-compressed, chunked dataset of `dims` with memory type `mem` and file type `file_type`.
  Status Write(hid_t parent, const std::string& name, const std::vector<hsize_t>& dims, hid_t file_type, hid_t mem,
               const void* data) {
    Hid space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr));
    Hid dcpl(H5Pcreate(H5P_DATASET_CREATE));
    std::vector<hsize_t> chunk = dims;
    if (!chunk.empty()) chunk[0] = std::max<hsize_t>(1, std::min<hsize_t>(chunk[0], 64));
    if (H5Pset_chunk(dcpl.get(), static_cast<int>(chunk.size()), chunk.data()) < 0 ||
        H5Pset_filter(dcpl.get(), dataset::kLzfFilterId, H5Z_FLAG_OPTIONAL, 0, nullptr) < 0) {
      return Status::Internal(path_ + ": " + name + ": cannot set up LZF chunking");
    }
    Hid d(H5Dcreate2(parent, name.c_str(), file_type, space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT));
    if (!d.ok() || H5Dwrite(d.get(), mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
      return Status::Internal(path_ + ": cannot write " + name);
    }
    return Status::Ok();
  }

  // (rows, width) uint8: each text NUL-padded to `width` (as dict_to_byte_array does).
  Status JsonRows(hid_t parent, const std::string& name, const std::vector<std::string>& rows, size_t width) {
    std::vector<uint8_t> bytes(rows.size() * width, 0);
    for (size_t r = 0; r < rows.size(); ++r) {
      if (rows[r].size() > width)
        return Status::Internal(name + ": row " + std::to_string(r) + " exceeds " + std::to_string(width) + " bytes");
      std::copy(rows[r].begin(), rows[r].end(), bytes.begin() + static_cast<std::ptrdiff_t>(r * width));
    }
    return Write(parent, name, {rows.size(), width}, H5T_STD_U8LE, H5T_NATIVE_UINT8, bytes.data());
  }

  Status Floats(hid_t parent, const std::string& name, const std::vector<hsize_t>& dims, const std::vector<double>& v) {
    std::vector<float> f(v.begin(), v.end());
    return Write(parent, name, dims, H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, f.data());
  }

  // h5py stores numpy bools as an int8 enum {FALSE: 0, TRUE: 1}.
  Status Bools(hid_t parent, const std::string& name, const std::vector<int8_t>& v) {
    Hid type(H5Tenum_create(H5T_NATIVE_INT8));
    int8_t f = 0, t = 1;
    H5Tenum_insert(type.get(), "FALSE", &f);
    H5Tenum_insert(type.get(), "TRUE", &t);
    return Write(parent, name, {v.size()}, type.get(), type.get(), v.data());
  }

  // A scalar variable-length UTF-8 string, uncompressed (h5py's create_dataset(data=str)).
  Status ScalarString(hid_t parent, const std::string& name, const std::string& text) {
    Hid type(H5Tcopy(H5T_C_S1));
    H5Tset_size(type.get(), H5T_VARIABLE);
    H5Tset_cset(type.get(), H5T_CSET_UTF8);
    Hid space(H5Screate(H5S_SCALAR));
    Hid d(H5Dcreate2(parent, name.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
    const char* p = text.c_str();
    if (!d.ok() || H5Dwrite(d.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, &p) < 0) {
      return Status::Internal(path_ + ": cannot write " + name);
    }
    return Status::Ok();
  }

 private:
  Hid file_;
  std::string path_;
};

// Python's json.dumps(sort_keys=True, separators=(",", ":")) for our values; nlohmann's objects
// are sorted already.
std::string Dumps(const json& j) { return j.dump(); }

Image DrawFrame(const MolmoBotSampleOptions& o, int camera, const Step& s) {
  Image img;
  img.width = o.width;
  img.height = o.height;
  img.rgb.resize(static_cast<size_t>(o.width) * o.height * 3);
  const uint8_t bg[2][3] = {{70, 90, 120}, {150, 130, 100}};
  for (size_t i = 0; i < img.rgb.size(); i += 3) {
    for (int c = 0; c < 3; ++c) img.rgb[i + c] = bg[camera % 2][c];
  }
  // Square at the TCP's (x, y); bigger when higher.
  int cx = static_cast<int>((s.tcp.y + 0.4) / 0.8 * o.width);
  int cy = static_cast<int>((0.8 - s.tcp.x) / 0.6 * o.height);
  int half = 2 + static_cast<int>(s.tcp.z * 10);
  for (int y = cy - half; y <= cy + half; ++y) {
    for (int x = cx - half; x <= cx + half; ++x) {
      if (x < 0 || y < 0 || x >= o.width || y >= o.height) continue;
      uint8_t* p = img.rgb.data() + (static_cast<size_t>(y) * o.width + x) * 3;
      p[0] = 230;
      p[1] = 60;
      p[2] = 50;
    }
  }
  int bar = static_cast<int>((1.0 - s.finger / 0.824) * (o.width - 4));
  for (int x = 2; x < 2 + bar && x < o.width; ++x) {
    for (int y = o.height - 4; y < o.height - 1; ++y) {
      uint8_t* p = img.rgb.data() + (static_cast<size_t>(y) * o.width + x) * 3;
      p[0] = p[1] = p[2] = 240;
    }
  }
  return img;
}

Status WriteTrajectory(H5Writer& w, const MolmoBotSampleOptions& o, const fs::path& dir, int traj,
                       MolmoBotSampleSummary* summary) {
  const std::vector<Step> steps = Simulate(traj);
  const size_t T = steps.size();
  DEMIAN_ASSIGN_OR_RETURN(Hid g, w.Group(w.file(), "traj_" + std::to_string(traj)));
  DEMIAN_ASSIGN_OR_RETURN(Hid obs, w.Group(g.get(), "obs"));
  DEMIAN_ASSIGN_OR_RETURN(Hid agent, w.Group(obs.get(), "agent"));
  DEMIAN_ASSIGN_OR_RETURN(Hid extra, w.Group(obs.get(), "extra"));
  DEMIAN_ASSIGN_OR_RETURN(Hid sensor_data, w.Group(obs.get(), "sensor_data"));
  DEMIAN_ASSIGN_OR_RETURN(Hid sensor_param, w.Group(obs.get(), "sensor_param"));
  DEMIAN_ASSIGN_OR_RETURN(Hid actions, w.Group(g.get(), "actions"));

  // --- observations -------------------------------------------------------------------------
  std::vector<std::string> qpos, qvel, task_info;
  std::vector<double> tcp;
  std::vector<int64_t> phase;
  bool grasped = false;
  for (size_t r = 0; r < T; ++r) {
    const Step& s = steps[r];
    qpos.push_back(Dumps({{"arm", Round(s.arm)}, {"gripper", std::vector<double>{s.finger, s.finger}}}));
    const Step& prev = steps[r ? r - 1 : 0];
    std::array<double, 7> v{};
    for (int j = 0; j < 7; ++j) v[j] = (s.arm[j] - prev.arm[j]) * 1000.0 / o.policy_dt_ms;
    qvel.push_back(Dumps({{"arm", Round(v)}, {"gripper", std::vector<double>{0.0, 0.0}}}));
    tcp.insert(tcp.end(), {s.tcp.x, s.tcp.y, s.tcp.z, 0.0, 1.0, 0.0, 0.0});
    phase.push_back(s.phase);
    grasped = grasped || s.close;
    // Python writes float('inf') as the bare token Infinity: position_error is infinite until
    // the object is held.
    json info = {
        {"cumulative_reward", r * 0.01}, {"num_steps_taken", r}, {"position_error", "@INF@"}, {"success", r + 3 >= T}};
    std::string text = Dumps(info);
    std::string inf = grasped ? fmt::format("{:.3f}", 0.2 - 0.2 * r / T) : "Infinity";
    text.replace(text.find("\"@INF@\""), 7, inf);
    task_info.push_back(text);
  }
  DEMIAN_RETURN_IF_ERROR(w.JsonRows(agent.get(), "qpos", qpos, kRowBytes));
  DEMIAN_RETURN_IF_ERROR(w.JsonRows(agent.get(), "qvel", qvel, kRowBytes));
  DEMIAN_RETURN_IF_ERROR(w.Floats(extra.get(), "tcp_pose", {T, 7}, tcp));
  DEMIAN_RETURN_IF_ERROR(w.Write(extra.get(), "policy_phase", {T}, H5T_STD_I64LE, H5T_NATIVE_INT64, phase.data()));
  DEMIAN_RETURN_IF_ERROR(w.JsonRows(extra.get(), "task_info", task_info, kTaskInfoBytes));
  std::vector<double> robot_base(T * 7, 0.0);
  for (size_t r = 0; r < T; ++r) robot_base[r * 7 + 3] = 1.0;
  DEMIAN_RETURN_IF_ERROR(w.Floats(extra.get(), "robot_base_pose", {T, 7}, robot_base));

  // --- actions: state r is followed by action row r + 1 ----------------------------------------
  std::vector<std::string> commanded{"{}"}, joint_pos, joint_pos_rel, ee_pose, ee_twist;
  auto gripper_cmd = [](const Step& s) { return s.close ? 255.0 : 0.0; };
  joint_pos.push_back(Dumps({{"arm", Round(steps[0].arm)}, {"gripper", std::vector<double>{gripper_cmd(steps[0])}}}));
  joint_pos_rel.push_back(Dumps({{"arm", std::vector<double>(7, 0.0)}}));
  ee_twist.push_back(Dumps({{"arm", std::vector<double>(6, 0.0)}}));
  ee_pose.push_back(
      Dumps({{"arm", std::vector<double>{steps[0].tcp.x, steps[0].tcp.y, steps[0].tcp.z, 0.0, 1.0, 0.0, 0.0}}}));
  for (size_t r = 0; r + 1 < T; ++r) {
    const Step& s = steps[r];
    const Step& next = steps[r + 1];
    json cmd = {{"arm", Round(next.arm)}, {"gripper", std::vector<double>{gripper_cmd(s)}}};
    // The planner's command: a gripper action commands every actuator, a TCP or joint move only
    // the arm (the gripper keeps its last command).
    const bool gripper_phase = s.phase == 1 || s.phase == 4;
    commanded.push_back(Dumps(gripper_phase ? cmd : json{{"arm", Round(next.arm)}}));
    if (r + 2 == T) {  // the last row of these four is the done sentinel
      for (auto* v : {&joint_pos, &joint_pos_rel, &ee_pose, &ee_twist}) v->push_back("{}");
      continue;
    }
    joint_pos.push_back(Dumps(cmd));
    std::array<double, 7> d{};
    for (int j = 0; j < 7; ++j) d[j] = next.arm[j] - s.arm[j];
    joint_pos_rel.push_back(Dumps({{"arm", Round(d)}}));
    ee_pose.push_back(Dumps({{"arm", std::vector<double>{next.tcp.x, next.tcp.y, next.tcp.z, 0.0, 1.0, 0.0, 0.0}}}));
    ee_twist.push_back(Dumps({{"arm", std::vector<double>{next.tcp.x - s.tcp.x, next.tcp.y - s.tcp.y,
                                                          next.tcp.z - s.tcp.z, 0.0, 0.0, 0.0}}}));
  }
  DEMIAN_RETURN_IF_ERROR(w.JsonRows(actions.get(), "commanded_action", commanded, kRowBytes));
  DEMIAN_RETURN_IF_ERROR(w.JsonRows(actions.get(), "joint_pos", joint_pos, kRowBytes));
  DEMIAN_RETURN_IF_ERROR(w.JsonRows(actions.get(), "joint_pos_rel", joint_pos_rel, kRowBytes));
  DEMIAN_RETURN_IF_ERROR(w.JsonRows(actions.get(), "ee_pose", ee_pose, kRowBytes));
  DEMIAN_RETURN_IF_ERROR(w.JsonRows(actions.get(), "ee_twist", ee_twist, kRowBytes));

  // --- cameras: one mp4 per camera, named in sensor_data as the repair script does ------------
  for (size_t c = 0; c < o.cameras.size(); ++c) {
    const std::string& cam = o.cameras[c];
    std::string file = fmt::format("episode_{:08d}_{}{}.mp4", traj, cam, kBatchSuffix);
    DEMIAN_ASSIGN_OR_RETURN(video::Mp4Writer mp4,
                            video::Mp4Writer::Open((dir / file).string(), o.width, o.height,
                                                   static_cast<int>(std::lround(1000.0 / o.policy_dt_ms))));
    for (const Step& s : steps) DEMIAN_RETURN_IF_ERROR(mp4.Write(DrawFrame(o, static_cast<int>(c), s)));
    DEMIAN_RETURN_IF_ERROR(mp4.Close());
    summary->mp4s.push_back((dir / file).string());
    std::vector<uint8_t> name(100, 0);
    std::copy(file.begin(), file.end(), name.begin());
    DEMIAN_RETURN_IF_ERROR(w.Write(sensor_data.get(), cam, {100}, H5T_STD_U8LE, H5T_NATIVE_UINT8, name.data()));
    DEMIAN_ASSIGN_OR_RETURN(Hid p, w.Group(sensor_param.get(), cam));
    std::vector<double> c2w, ext, intr;
    for (size_t r = 0; r < T; ++r) {
      double m[16] = {1, 0, 0, 0.1 * c, 0, 1, 0, 0, 0, 0, 1, 1.2, 0, 0, 0, 1};
      c2w.insert(c2w.end(), m, m + 16);
      ext.insert(ext.end(), m, m + 12);
      double k[9] = {double(o.width), 0, o.width / 2.0, 0, double(o.width), o.height / 2.0, 0, 0, 1};
      intr.insert(intr.end(), k, k + 9);
    }
    DEMIAN_RETURN_IF_ERROR(w.Floats(p.get(), "cam2world_gl", {T, 4, 4}, c2w));
    DEMIAN_RETURN_IF_ERROR(w.Floats(p.get(), "extrinsic_cv", {T, 3, 4}, ext));
    DEMIAN_RETURN_IF_ERROR(w.Floats(p.get(), "intrinsic_cv", {T, 3, 3}, intr));
  }

  // --- episode-level arrays ----------------------------------------------------------------
  std::vector<double> rewards(T);
  std::vector<int8_t> success(T), terminated(T), truncated(T, 0), fail(T);
  for (size_t r = 0; r < T; ++r) {
    rewards[r] = r + 3 >= T ? 1.0 : 0.0;
    success[r] = r + 3 >= T;
    terminated[r] = r + 1 == T;
    fail[r] = !success[r];
  }
  DEMIAN_RETURN_IF_ERROR(w.Floats(g.get(), "rewards", {T}, rewards));
  DEMIAN_RETURN_IF_ERROR(w.Bools(g.get(), "success", success));
  DEMIAN_RETURN_IF_ERROR(w.Bools(g.get(), "terminated", terminated));
  DEMIAN_RETURN_IF_ERROR(w.Bools(g.get(), "truncated", truncated));
  DEMIAN_RETURN_IF_ERROR(w.Bools(g.get(), "fail", fail));
  DEMIAN_ASSIGN_OR_RETURN(Hid env, w.Group(g.get(), "env_states"));
  DEMIAN_ASSIGN_OR_RETURN(Hid actors, w.Group(env.get(), "actors"));
  DEMIAN_ASSIGN_OR_RETURN(Hid arts, w.Group(env.get(), "articulations"));
  DEMIAN_RETURN_IF_ERROR(w.Floats(arts.get(), "panda", {T, 31}, std::vector<double>(T * 31, 0.0)));

  json phases = json::object();
  for (int i = 0; i < 10; ++i) phases[kPhaseNames[i]] = i;
  const char* objects[] = {"apple", "mug"};
  std::string object = objects[traj % 2];
  json scene = {
      {"task_type", "pick_and_place"},
      {"task_description", "pick up the " + object + " and place it in the bowl"},
      {"policy_dt_ms", o.policy_dt_ms},
      {"policy_phases", phases},
      {"referral_expressions",
       {{"pickup_obj", json::array({json::array({object, 0.7}), json::array({"red " + object, 0.3})})},
        {"place_receptacle", json::array({json::array({"bowl", 1.0})})}}},
      {"object_name", object + "_" + std::to_string(traj) + "_0"},
      {"place_receptacle_name", "bowl_17"},
      {"text", "pick_and_place " + object + "_" + std::to_string(traj) + "_0 bowl_17"},
  };
  DEMIAN_RETURN_IF_ERROR(w.ScalarString(g.get(), "obs_scene", scene.dump()));
  summary->steps.push_back(static_cast<int64_t>(T));
  return Status::Ok();
}

}  // namespace

std::vector<int64_t> MolmoBotSamplePhases(int traj) {
  std::vector<int64_t> out;
  for (const Step& s : Simulate(traj)) out.push_back(s.phase);
  return out;
}

Result<MolmoBotSampleSummary> WriteMolmoBotSample(const MolmoBotSampleOptions& o) {
  if (o.out.empty()) return Status::InvalidArgument("--out is required");
  if (o.trajectories < 1 || o.trajectories > 50) {
    return Status::InvalidArgument(
        fmt::format("--episodes {} must be in [1, 50] for --format molmobot", o.trajectories));
  }
  if (o.width < 16 || o.height < 16 || o.width > 512 || o.height > 512 || o.width % 2 || o.height % 2) {
    return Status::InvalidArgument(
        fmt::format("--size {}x{}: width and height must be even, in [16, 512]", o.width, o.height));
  }
  if (o.cameras.empty()) return Status::InvalidArgument("at least one camera is needed");
  if (!(o.policy_dt_ms > 0)) return Status::InvalidArgument("policy_dt_ms must be positive");
  std::error_code ec;
  fs::path root = fs::absolute(o.out, ec);
  fs::path dir = root / "house_0";
  fs::path h5 = dir / kH5Name;
  if (fs::exists(h5, ec)) {
    if (!o.force) return Status::InvalidArgument(h5.string() + ": already exists (use --force to replace it)");
    fs::remove_all(dir, ec);
  }
  fs::create_directories(dir, ec);
  if (ec) return Status::Io(dir.string() + ": cannot create directory: " + ec.message());

  MolmoBotSampleSummary summary;
  summary.root = root.string();
  summary.h5 = h5.string();
  {
    H5Writer w;
    DEMIAN_RETURN_IF_ERROR(w.Open(h5.string()));
    for (int t = 0; t < o.trajectories; ++t) DEMIAN_RETURN_IF_ERROR(WriteTrajectory(w, o, dir, t, &summary));
  }
  summary.trajectories = o.trajectories;
  return summary;
}

}  // namespace demian::sample
