#include "dataset/molmobot.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <set>

#include "common/hash.h"
#include "common/log.h"
#include "dataset/hdf5_lzf.h"
#include "dataset/hdf5_util.h"
#include "dataset/molmobot_parse.h"
#include "dataset/mp4_probe.h"

namespace demian::dataset {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr size_t kMaxFiles = 1'000'000;
constexpr size_t kMaxTrajectories = 10'000'000;
constexpr hsize_t kMaxSteps = 10'000'000;
constexpr hsize_t kMaxReadBytes = hsize_t{1} << 30;                     // one array read at once
constexpr double kDefaultFps = 15;                                      // DROID's control rate
const char* const kActionFields[] = {"commanded_action", "joint_pos"};  // preference order
const char* const kSentinelFields[] = {"joint_pos", "joint_pos_rel", "ee_pose", "ee_twist"};
const char* const kTcpNames[] = {"x", "y", "z", "qw", "qx", "qy", "qz"};

std::optional<int64_t> TrajNumber(const std::string& name) {
  if (name.rfind("traj_", 0) != 0 || name.size() == 5) return std::nullopt;
  int64_t n = 0;
  const char* b = name.data() + 5;
  const char* e = name.data() + name.size();
  auto [p, ec] = std::from_chars(b, e, n);
  if (ec != std::errc() || p != e || n < 0) return std::nullopt;
  return n;
}

// traj_<i> groups of an open file, sorted by i.
std::vector<std::pair<int64_t, std::string>> TrajGroups(hid_t file) {
  std::vector<std::pair<int64_t, std::string>> out;
  for (const std::string& name : LinkNames(file, kMaxTrajectories)) {
    if (auto n = TrajNumber(name)) out.emplace_back(*n, name);
  }
  std::sort(out.begin(), out.end());
  return out;
}

Result<Hid> OpenFile(const std::string& path) {
  QuietHdf5();
  DEMIAN_RETURN_IF_ERROR(RegisterLzfFilter());
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return Status::NotFound(path + ": no such file");
  if (H5Fis_hdf5(path.c_str()) <= 0) return Status::Corrupt(path + ": not an HDF5 file");
  Hid f(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
  if (!f.ok()) return Status::Corrupt(path + ": libhdf5 cannot open it (truncated or damaged)");
  return f;
}

// A (rows, K) uint8 dataset read whole: K and the bytes. kCorrupt unless rank 2, 1-byte
// integers and `rows` rows.
struct ByteRows {
  size_t width = 0;
  std::vector<uint8_t> bytes;
  std::string_view Row(size_t r) const { return {reinterpret_cast<const char*>(bytes.data()) + r * width, width}; }
};

Status CheckByteRows(const Shape& s, hsize_t rows, const std::string& where) {
  if (s.dims.size() != 2 || s.type_class != H5T_INTEGER || s.type_size != 1) {
    return Status::Corrupt(where + ": expected a (steps, K) uint8 array of JSON rows, got shape " + DimsText(s.dims) +
                           (s.type_class == H5T_INTEGER && s.type_size == 1 ? "" : " of a non-uint8 type"));
  }
  if (s.dims[0] != rows) {
    return Status::Corrupt(where + ": has " + std::to_string(s.dims[0]) + " rows, the trajectory has " +
                           std::to_string(rows) + " steps (obs/agent/qpos)");
  }
  if (s.dims[1] == 0 || s.dims[1] > molmobot::kMaxJsonBytes) {
    return Status::Corrupt(where + ": row width " + std::to_string(s.dims[1]) + " out of range");
  }
  return Status::Ok();
}

Result<ByteRows> ReadByteRows(hid_t loc, const std::string& name, hsize_t rows, const std::string& where) {
  DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(loc, name, where));
  DEMIAN_RETURN_IF_ERROR(CheckByteRows(s, rows, where));
  if (s.dims[0] * s.dims[1] > kMaxReadBytes) return Status::Corrupt(where + ": too large to read at once");
  ByteRows out;
  out.width = static_cast<size_t>(s.dims[1]);
  out.bytes.resize(static_cast<size_t>(s.dims[0] * s.dims[1]));
  Hid d(H5Dopen2(loc, name.c_str(), H5P_DEFAULT));
  if (!d.ok() || H5Dread(d.get(), H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.bytes.data()) < 0) {
    return Status::Corrupt(where + ": read failed (corrupt chunk or unavailable compression filter)");
  }
  return out;
}

// One row of a (rows, K) uint8 dataset.
Result<std::string> ReadByteRow(hid_t loc, const std::string& name, hsize_t row, const std::string& where) {
  Hid d(H5Dopen2(loc, name.c_str(), H5P_DEFAULT));
  Hid space(d.ok() ? H5Dget_space(d.get()) : H5I_INVALID_HID);
  if (!space.ok() || H5Sget_simple_extent_ndims(space.get()) != 2)
    return Status::Corrupt(where + ": not a (steps, K) array");
  hsize_t dims[2];
  H5Sget_simple_extent_dims(space.get(), dims, nullptr);
  if (row >= dims[0] || dims[1] > molmobot::kMaxJsonBytes)
    return Status::Corrupt(where + ": no row " + std::to_string(row));
  hsize_t start[2] = {row, 0}, count[2] = {1, dims[1]};
  if (H5Sselect_hyperslab(space.get(), H5S_SELECT_SET, start, nullptr, count, nullptr) < 0) {
    return Status::Corrupt(where + ": bad selection");
  }
  Hid mem(H5Screate_simple(2, count, nullptr));
  std::string out(static_cast<size_t>(dims[1]), '\0');
  if (H5Dread(d.get(), H5T_NATIVE_UINT8, mem.get(), space.get(), H5P_DEFAULT, out.data()) < 0) {
    return Status::Corrupt(where + ": row " + std::to_string(row) + " unreadable");
  }
  return out;
}

// Text stored as a string dataset (scalar or one element, fixed or variable length, as h5py
// writes a str) or as a 1-D uint8 array (NUL-padded, as the writer stores file names and dicts).
Result<std::string> ReadText(hid_t loc, const std::string& name, const std::string& where) {
  DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(loc, name, where));
  hsize_t n = 1;
  for (hsize_t d : s.dims) n *= d;
  Hid d(H5Dopen2(loc, name.c_str(), H5P_DEFAULT));
  if (!d.ok()) return Status::Corrupt(where + ": not a dataset");
  if (s.type_class == H5T_STRING) {
    if (n != 1) return Status::Corrupt(where + ": expected one string, got shape " + DimsText(s.dims));
    Hid type(H5Dget_type(d.get()));
    if (s.variable_string) {
      Hid mem(H5Tcopy(H5T_C_S1));
      H5Tset_size(mem.get(), H5T_VARIABLE);
      H5Tset_cset(mem.get(), H5Tget_cset(type.get()));
      char* text = nullptr;
      if (H5Dread(d.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, &text) < 0) {
        return Status::Corrupt(where + ": string unreadable");
      }
      std::string out = text ? std::string(text) : std::string();
      if (text) {
        Hid space(H5Dget_space(d.get()));
        H5Dvlen_reclaim(mem.get(), space.get(), H5P_DEFAULT, &text);
      }
      return out;
    }
    if (s.type_size == 0 || s.type_size > molmobot::kMaxJsonBytes) return Status::Corrupt(where + ": string too long");
    std::string out(s.type_size, '\0');
    Hid mem(H5Tcopy(type.get()));
    if (H5Dread(d.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0) {
      return Status::Corrupt(where + ": string unreadable");
    }
    return std::string(molmobot::TrimNul(out));
  }
  if (s.type_class == H5T_INTEGER && s.type_size == 1 && s.dims.size() <= 1) {
    if (n > molmobot::kMaxJsonBytes) return Status::Corrupt(where + ": too long");
    std::string out(static_cast<size_t>(n), '\0');
    if (n > 0 && H5Dread(d.get(), H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0) {
      return Status::Corrupt(where + ": unreadable");
    }
    return std::string(molmobot::TrimNul(out));
  }
  return Status::Corrupt(where + ": expected a string or a 1-D uint8 array, got shape " + DimsText(s.dims));
}

Result<json> ReadObsScene(hid_t traj, const std::string& where) {
  const std::string w = where + "/obs_scene";
  if (!HasLink(traj, "obs_scene")) return Status::Corrupt(w + ": missing");
  DEMIAN_ASSIGN_OR_RETURN(std::string text, ReadText(traj, "obs_scene", w));
  auto j = molmobot::ParseLenientJson(text);
  if (!j.ok()) return j.status().WithContext(w);
  if (!j->is_object()) return Status::Corrupt(w + ": expected a JSON object, got " + std::string(j->type_name()));
  return std::move(j).value();
}

// Per-step integer ids, (rows,) or (rows, 1).
Result<std::vector<int64_t>> ReadIds(hid_t loc, const std::string& name, hsize_t rows, const std::string& where) {
  DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(loc, name, where));
  bool shape_ok =
      (s.dims.size() == 1 || (s.dims.size() == 2 && s.dims[1] == 1)) && !s.dims.empty() && s.dims[0] == rows;
  if (!shape_ok || (s.type_class != H5T_INTEGER && s.type_class != H5T_FLOAT)) {
    return Status::Corrupt(where + ": expected " + std::to_string(rows) + " integer phase ids, got shape " +
                           DimsText(s.dims));
  }
  std::vector<int64_t> ids(static_cast<size_t>(rows));
  Hid d(H5Dopen2(loc, name.c_str(), H5P_DEFAULT));
  if (!d.ok() || (rows > 0 && H5Dread(d.get(), H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, ids.data()) < 0)) {
    return Status::Corrupt(where + ": read failed");
  }
  return ids;
}

// valid_traj_mask: (N,) bool. h5py stores numpy bools as an int8 enum {FALSE, TRUE}, which
// libhdf5 does not convert to integers, so 1-byte values are read in the file's own type.
Result<std::vector<int64_t>> ReadMask(hid_t file, const std::string& where) {
  DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(file, "valid_traj_mask", where));
  if (s.dims.size() != 1 || s.dims[0] > kMaxTrajectories ||
      (s.type_class != H5T_ENUM && s.type_class != H5T_INTEGER && s.type_class != H5T_BITFIELD)) {
    return Status::Corrupt(where + ": expected a 1-D bool array, got shape " + DimsText(s.dims));
  }
  std::vector<int64_t> out(static_cast<size_t>(s.dims[0]));
  if (out.empty()) return out;
  Hid d(H5Dopen2(file, "valid_traj_mask", H5P_DEFAULT));
  Hid type(d.ok() ? H5Dget_type(d.get()) : H5I_INVALID_HID);
  if (!type.ok()) return Status::Corrupt(where + ": unreadable");
  if (s.type_size == 1) {
    std::vector<int8_t> bytes(out.size());
    Hid mem(H5Tget_native_type(type.get(), H5T_DIR_ASCEND));
    if (H5Dread(d.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes.data()) < 0) {
      return Status::Corrupt(where + ": unreadable");
    }
    std::copy(bytes.begin(), bytes.end(), out.begin());
  } else if (H5Dread(d.get(), H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0) {
    return Status::Corrupt(where + ": unreadable");
  }
  return out;
}

Result<std::vector<double>> ReadMatrix(hid_t loc, const std::string& name, hsize_t rows, hsize_t cols,
                                       const std::string& where) {
  DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(loc, name, where));
  if (s.dims.size() != 2 || s.dims[0] != rows || s.dims[1] != cols ||
      (s.type_class != H5T_FLOAT && s.type_class != H5T_INTEGER)) {
    return Status::Corrupt(where + ": expected a numeric [" + std::to_string(rows) + ", " + std::to_string(cols) +
                           "] array, got shape " + DimsText(s.dims));
  }
  if (rows * cols * sizeof(double) > kMaxReadBytes) return Status::Corrupt(where + ": too large to read at once");
  std::vector<double> out(static_cast<size_t>(rows * cols));
  Hid d(H5Dopen2(loc, name.c_str(), H5P_DEFAULT));
  if (!d.ok() || (rows > 0 && H5Dread(d.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0)) {
    return Status::Corrupt(where + ": read failed (corrupt chunk or unavailable compression filter)");
  }
  return out;
}

// Where a trajectory keeps its per-step phase ids: the writer puts every non-camera sensor under
// obs/extra (PolicyPhaseSensor's uuid is "policy_phase"); a top-level policy_phase is accepted
// too. "" when there is none.
std::string PhasePath(hid_t traj) {
  for (const char* p : {"obs/extra/policy_phase", "policy_phase"}) {
    if (HasLink(traj, p)) return p;
  }
  return "";
}

// The mp4 base name the authors' writer and repair script give (traj i, camera, file name
// "trajectories_batch_1_of_4.h5" -> "episode_0000000i_<camera>_batch_1_of_4.mp4").
std::string ConventionalVideoName(int64_t traj, const std::string& camera, const std::string& h5_name) {
  std::string suffix;
  std::string stem = fs::path(h5_name).stem().string();
  if (size_t u = stem.find('_'); u != std::string::npos) suffix = "_" + stem.substr(u + 1);
  char head[32];
  std::snprintf(head, sizeof head, "episode_%08lld_", static_cast<long long>(traj));
  return head + camera + suffix + ".mp4";
}

struct FileRef {
  std::string path;      // absolute
  std::string relative;  // to the dataset root ("" root = the file itself: its name)
};

struct Traj {
  uint32_t file = 0;
  int64_t number = 0;  // i of traj_<i>
  int64_t steps = 0;   // T
};

struct Layout {
  bool tcp_pose = false;
  molmobot::VectorLayout qpos;
  std::string action_field;  // "commanded_action" or "joint_pos"
  molmobot::VectorLayout action;
};

class MolmoBotDataset final : public Dataset {
 public:
  const Info& info() const override { return info_; }
  const std::vector<Episode>& episodes() const override { return episodes_; }
  std::string id() const override { return id_; }
  Result<FrameData> ReadFrames(int64_t episode_index) const override;
  Result<VideoSource> Video(int64_t episode_index, const std::string& camera) const override;
  Result<std::vector<LabelSpan>> Labels(int64_t episode_index) const override;
  Result<std::optional<EpisodeMeta>> Metadata(int64_t episode_index) const override;

  static Result<std::unique_ptr<Dataset>> Open(const std::string& path);

 private:
  Status AddFile(uint32_t file_index, std::set<std::string>* tasks, bool* warned_fps);
  Status CheckTrajectory(hid_t traj, const std::string& where, hsize_t steps, bool first);

  // Opens the trajectory of episodes_[at]; `where` gets "<file>: /traj_<i>".
  struct OpenTraj {
    Hid file;
    Hid group;
    std::string where;
  };
  Result<OpenTraj> OpenTrajectory(size_t at) const;

  Info info_;
  std::vector<Episode> episodes_;
  std::vector<Traj> trajs_;  // parallel to episodes_
  std::vector<FileRef> files_;
  Layout layout_;
  std::string id_;
  bool single_file_ = true;
};

Status MolmoBotDataset::CheckTrajectory(hid_t traj, const std::string& where, hsize_t steps, bool first) {
  // Action field: the first trajectory decides which one, every other must have it.
  if (first) {
    for (const char* f : kActionFields) {
      if (HasLink(traj, std::string("actions/") + f)) {
        layout_.action_field = f;
        break;
      }
    }
    if (layout_.action_field.empty())
      return Status::Corrupt(where + "/actions/commanded_action: missing (and no actions/joint_pos)");
  }
  const std::string action_path = "actions/" + layout_.action_field;
  if (!HasLink(traj, action_path))
    return Status::Corrupt(where + "/" + action_path + ": missing (the first trajectory has it)");
  DEMIAN_ASSIGN_OR_RETURN(Shape as, DatasetShape(traj, action_path, where + "/" + action_path));
  DEMIAN_RETURN_IF_ERROR(CheckByteRows(as, steps, where + "/" + action_path));
  for (const char* f : kSentinelFields) {
    std::string p = std::string("actions/") + f;
    if (!HasLink(traj, p)) continue;
    DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(traj, p, where + "/" + p));
    DEMIAN_RETURN_IF_ERROR(CheckByteRows(s, steps, where + "/" + p));
  }
  bool has_tcp = HasLink(traj, "obs/extra/tcp_pose");
  if (first) layout_.tcp_pose = has_tcp;
  if (layout_.tcp_pose) {
    if (!has_tcp) return Status::Corrupt(where + "/obs/extra/tcp_pose: missing (the first trajectory has it)");
    DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(traj, "obs/extra/tcp_pose", where + "/obs/extra/tcp_pose"));
    if (s.dims.size() != 2 || s.dims[0] != steps || s.dims[1] != 7 ||
        (s.type_class != H5T_FLOAT && s.type_class != H5T_INTEGER)) {
      return Status::Corrupt(where + "/obs/extra/tcp_pose: expected a float [" + std::to_string(steps) +
                             ", 7] array (x, y, z, qw, qx, qy, qz), got shape " + DimsText(s.dims));
    }
  }
  if (std::string phase = PhasePath(traj); !phase.empty()) {
    DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(traj, phase, where + "/" + phase));
    bool ok = (s.dims.size() == 1 || (s.dims.size() == 2 && s.dims[1] == 1)) && s.dims[0] == steps;
    if (!ok) {
      return Status::Corrupt(where + "/" + phase + ": expected " + std::to_string(steps) + " phase ids, got shape " +
                             DimsText(s.dims));
    }
  }
  if (first) {
    const std::string qw = where + "/obs/agent/qpos";
    DEMIAN_ASSIGN_OR_RETURN(std::string row0, ReadByteRow(traj, "obs/agent/qpos", 0, qw));
    auto j = molmobot::ParseLenientJson(molmobot::TrimNul(row0));
    if (!j.ok()) return j.status().WithContext(qw + " row 0");
    auto layout = molmobot::LayoutOf(*j);
    if (!layout.ok()) return layout.status().WithContext(qw + " row 0");
    layout_.qpos = std::move(layout).value();

    // The action layout is the union of the keys of this trajectory's real action rows.
    const std::string aw = where + "/" + action_path;
    DEMIAN_ASSIGN_OR_RETURN(ByteRows arows, ReadByteRows(traj, action_path, steps, aw));
    for (hsize_t r = 1; r < steps; ++r) {
      auto a = molmobot::ParseLenientJson(molmobot::TrimNul(arows.Row(static_cast<size_t>(r))));
      if (!a.ok()) return a.status().WithContext(aw + " row " + std::to_string(r));
      if (a->is_object() && a->empty()) continue;  // the done sentinel; ReadFrames checks where
      Status st = molmobot::MergeLayout(*a, &layout_.action);
      if (!st.ok()) return st.WithContext(aw + " row " + std::to_string(r));
    }
    if (layout_.action.groups.empty()) return Status::Corrupt(aw + ": every action row is empty {}");

    if (layout_.tcp_pose) {
      for (const char* n : kTcpNames) info_.state_names.push_back(std::string("tcp_pose.") + n);
    }
    for (auto& n : layout_.qpos.Names("qpos")) info_.state_names.push_back(std::move(n));
    info_.state_dim = static_cast<int>(info_.state_names.size());
    info_.action_names = layout_.action.Names(layout_.action_field);
    info_.action_dim = static_cast<int>(info_.action_names.size());

    // Cameras: sensor_param groups and sensor_data name entries.
    std::set<std::string> cams;
    if (HasLink(traj, "obs/sensor_param")) {
      Hid g(H5Gopen2(traj, "obs/sensor_param", H5P_DEFAULT));
      if (g.ok()) {
        for (const auto& n : LinkNames(g.get(), 1024)) cams.insert(n);
      }
    }
    if (HasLink(traj, "obs/sensor_data")) {
      Hid g(H5Gopen2(traj, "obs/sensor_data", H5P_DEFAULT));
      if (g.ok()) {
        for (const auto& n : LinkNames(g.get(), 1024)) {
          auto s = DatasetShape(g.get(), n, where + "/obs/sensor_data/" + n);
          bool name_entry = s.ok() && (s->type_class == H5T_STRING ||
                                       (s->type_class == H5T_INTEGER && s->type_size == 1 && s->dims.size() <= 1));
          if (name_entry) cams.insert(n);
        }
      }
    }
    for (const auto& c : cams) {
      if (c.size() > 6 && c.compare(c.size() - 6, 6, "_depth") == 0) continue;
      info_.cameras.push_back({c, "", 0, 0, false});
    }
  }
  return Status::Ok();
}

Status MolmoBotDataset::AddFile(uint32_t file_index, std::set<std::string>* tasks, bool* warned_fps) {
  const FileRef& ref = files_[file_index];
  DEMIAN_ASSIGN_OR_RETURN(Hid file, OpenFile(ref.path));
  auto groups = TrajGroups(file.get());
  if (groups.empty()) return Status::Corrupt(ref.path + ": no traj_<i> groups (not a MolmoBot trajectories file)");
  std::vector<int64_t> valid;  // valid_traj_mask, when present
  if (HasLink(file.get(), "valid_traj_mask")) {
    auto v = ReadMask(file.get(), ref.path + ": /valid_traj_mask");
    if (v.ok()) {
      valid = std::move(v).value();
    } else {
      spdlog::warn("{}; using every trajectory", v.status().message());
    }
  }
  int64_t skipped = 0;
  for (const auto& [number, name] : groups) {
    if (!valid.empty() && number < static_cast<int64_t>(valid.size()) && valid[static_cast<size_t>(number)] == 0) {
      ++skipped;
      continue;
    }
    if (episodes_.size() >= kMaxTrajectories) return Status::Corrupt(info_.root + ": more than 10000000 trajectories");
    const std::string where = ref.path + ": /" + name;
    Hid traj(H5Gopen2(file.get(), name.c_str(), H5P_DEFAULT));
    if (!traj.ok()) return Status::Corrupt(where + ": not a group");
    if (!HasLink(traj.get(), "obs/agent/qpos")) return Status::Corrupt(where + "/obs/agent/qpos: missing");
    DEMIAN_ASSIGN_OR_RETURN(Shape qs, DatasetShape(traj.get(), "obs/agent/qpos", where + "/obs/agent/qpos"));
    if (qs.dims.empty() || qs.dims[0] > kMaxSteps) {
      return Status::Corrupt(where + "/obs/agent/qpos: bad shape " + DimsText(qs.dims));
    }
    const hsize_t steps = qs.dims[0];
    DEMIAN_RETURN_IF_ERROR(CheckByteRows(qs, steps, where + "/obs/agent/qpos"));
    if (steps < 2) {
      return Status::Corrupt(where + ": " + std::to_string(steps) +
                             " recorded steps; a trajectory needs at least 2 (the first action is a dummy)");
    }
    DEMIAN_RETURN_IF_ERROR(CheckTrajectory(traj.get(), where, steps, trajs_.empty()));
    DEMIAN_ASSIGN_OR_RETURN(json scene_json, ReadObsScene(traj.get(), where));
    molmobot::SceneInfo scene = molmobot::ParseObsScene(scene_json);

    double fps = molmobot::FpsFromPolicyDt(scene.policy_dt_ms);
    if (trajs_.empty()) {
      info_.robot_type = scene.robot_type;
      if (fps > 0) {
        info_.fps = fps;
      } else {
        spdlog::warn("{}/obs_scene: no policy_dt_ms; assuming {} fps", where, kDefaultFps);
        info_.fps = kDefaultFps;
      }
    } else if (fps > 0 && std::fabs(fps - info_.fps) > 1e-6 && !*warned_fps) {
      spdlog::warn("{}: {} fps (policy_dt_ms {}), the first trajectory's is {}; using {}", where, fps,
                   scene.policy_dt_ms, info_.fps, info_.fps);
      *warned_fps = true;
    }

    Episode ep;
    ep.index = single_file_ ? number : static_cast<int64_t>(episodes_.size());
    ep.length = static_cast<int64_t>(steps) - 1;
    ep.global_from = info_.total_frames;
    info_.total_frames += ep.length;
    ep.task = scene.task;
    if (!ep.task.empty()) {
      ep.tasks.push_back(ep.task);
      tasks->insert(ep.task);
    }
    episodes_.push_back(std::move(ep));
    trajs_.push_back({file_index, number, static_cast<int64_t>(steps)});
  }
  if (skipped > 0) spdlog::info("{}: skipped {} trajectories marked invalid by valid_traj_mask", ref.path, skipped);
  return Status::Ok();
}

Result<std::unique_ptr<Dataset>> MolmoBotDataset::Open(const std::string& path) {
  std::error_code ec;
  auto ds = std::make_unique<MolmoBotDataset>();
  fs::path root = fs::absolute(path, ec);
  if (ec) root = path;
  ds->info_.format = Format::kMolmoBot;
  ds->info_.root = root.string();
  if (fs::is_directory(root, ec)) {
    ds->single_file_ = false;
    std::vector<std::string> rel;
    for (auto it = fs::recursive_directory_iterator(root, fs::directory_options::skip_permission_denied, ec);
         !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
      const auto& e = *it;
      std::string name = e.path().filename().string();
      if (name.rfind("traj", 0) != 0 || e.path().extension() != ".h5" || !e.is_regular_file(ec)) continue;
      if (rel.size() >= kMaxFiles) return Status::Corrupt(root.string() + ": more than 1000000 .h5 files");
      rel.push_back(fs::relative(e.path(), root, ec).string());
    }
    std::sort(rel.begin(), rel.end());
    if (rel.empty())
      return Status::NotFound(root.string() +
                              ": no traj*.h5 files (a MolmoBot directory holds trajectories_batch_<k>_of_<n>.h5)");
    for (auto& r : rel) ds->files_.push_back({(root / r).string(), r});
  } else {
    ds->files_.push_back({root.string(), root.filename().string()});
  }

  std::set<std::string> tasks;
  bool warned_fps = false;
  for (uint32_t i = 0; i < ds->files_.size(); ++i) DEMIAN_RETURN_IF_ERROR(ds->AddFile(i, &tasks, &warned_fps));
  if (ds->episodes_.empty())
    return Status::Corrupt(root.string() + ": every trajectory is marked invalid by valid_traj_mask");

  Info& info = ds->info_;
  info.total_episodes = static_cast<int64_t>(ds->episodes_.size());
  info.total_tasks = static_cast<int64_t>(tasks.size());
  info.raw_info = json::object();
  info.raw_info["file_count"] = ds->files_.size();
  json files = json::array();
  for (size_t i = 0; i < ds->files_.size() && i < 100; ++i) files.push_back(ds->files_[i].relative);
  info.raw_info["files"] = files;
  info.raw_info["action_field"] = ds->layout_.action_field;
  // A camera is present when the first episode's mp4 exists.
  // Codec and size come from that mp4's boxes (the .h5 does not record them).
  for (auto& cam : info.cameras) {
    auto v = ds->Video(ds->episodes_.front().index, cam.key);
    cam.present = v.ok();
    if (!v.ok()) {
      spdlog::warn("{}", v.status().message());
      continue;
    }
    auto probe = ProbeMp4(v->path);
    if (probe.ok()) {
      cam.codec = probe->codec;
      cam.width = probe->width;
      cam.height = probe->height;
    } else {
      spdlog::warn("{}: codec and size unknown", probe.status().message());
    }
  }
  std::string names;
  for (const auto& f : ds->files_) names += f.relative + "\n";
  ds->id_ = Hex64(
      Fnv1a64("molmobot\n" + names + std::to_string(info.total_episodes) + "\n" + std::to_string(info.total_frames)));
  return std::unique_ptr<Dataset>(std::move(ds));
}

Result<MolmoBotDataset::OpenTraj> MolmoBotDataset::OpenTrajectory(size_t at) const {
  const Traj& t = trajs_[at];
  OpenTraj o;
  DEMIAN_ASSIGN_OR_RETURN(o.file, OpenFile(files_[t.file].path));
  const std::string name = "traj_" + std::to_string(t.number);
  o.where = files_[t.file].path + ": /" + name;
  o.group = Hid(H5Gopen2(o.file.get(), name.c_str(), H5P_DEFAULT));
  if (!o.group.ok()) return Status::Corrupt(o.where + ": cannot open (the file changed since it was opened?)");
  return o;
}

Result<FrameData> MolmoBotDataset::ReadFrames(int64_t episode_index) const {
  DEMIAN_ASSIGN_OR_RETURN(size_t at, Position(episode_index));
  DEMIAN_ASSIGN_OR_RETURN(OpenTraj o, OpenTrajectory(at));
  const hsize_t steps = static_cast<hsize_t>(trajs_[at].steps);
  const int64_t frames = episodes_[at].length;  // steps - 1
  FrameData f;
  f.frames = frames;
  f.state_dim = info_.state_dim;
  f.action_dim = info_.action_dim;
  f.state.assign(static_cast<size_t>(frames) * f.state_dim, 0.0);
  f.action.assign(static_cast<size_t>(frames) * f.action_dim, 0.0);

  int offset = 0;
  if (layout_.tcp_pose) {
    DEMIAN_ASSIGN_OR_RETURN(std::vector<double> tcp,
                            ReadMatrix(o.group.get(), "obs/extra/tcp_pose", steps, 7, o.where + "/obs/extra/tcp_pose"));
    for (int64_t r = 0; r < frames; ++r) {
      std::copy_n(tcp.begin() + r * 7, 7, f.state.begin() + r * f.state_dim);
    }
    offset = 7;
  }
  {
    const std::string w = o.where + "/obs/agent/qpos";
    DEMIAN_ASSIGN_OR_RETURN(ByteRows rows, ReadByteRows(o.group.get(), "obs/agent/qpos", steps, w));
    for (int64_t r = 0; r < frames; ++r) {
      const std::string rw = w + " row " + std::to_string(r);
      auto j = molmobot::ParseLenientJson(molmobot::TrimNul(rows.Row(static_cast<size_t>(r))));
      if (!j.ok()) return j.status().WithContext(rw);
      Status s = molmobot::Flatten(*j, layout_.qpos, f.state.data() + r * f.state_dim + offset);
      if (!s.ok()) return s.WithContext(rw);
    }
  }
  {
    // Frame r's action is row r + 1. A group a row does not command keeps its previous value
    // (before its first command: the first value commanded); `{}` in the last row is the done
    // sentinel, read as every command still holding.
    const std::string p = "actions/" + layout_.action_field;
    const std::string w = o.where + "/" + p;
    if (!HasLink(o.group.get(), p)) return Status::Corrupt(w + ": missing");
    DEMIAN_ASSIGN_OR_RETURN(ByteRows rows, ReadByteRows(o.group.get(), p, steps, w));
    const size_t groups = layout_.action.groups.size();
    std::vector<int> group_offset;
    for (int at = 0; const auto& g : layout_.action.groups) {
      group_offset.push_back(at);
      at += g.second;
    }
    std::vector<int64_t> first_seen(groups, -1);
    std::vector<bool> present;
    for (hsize_t r = 1; r < steps; ++r) {  // row 0 is the dummy first action
      const std::string rw = w + " row " + std::to_string(r);
      auto j = molmobot::ParseLenientJson(molmobot::TrimNul(rows.Row(static_cast<size_t>(r))));
      if (!j.ok()) return j.status().WithContext(rw);
      const int64_t frame = static_cast<int64_t>(r) - 1;
      double* out = f.action.data() + frame * f.action_dim;
      if (j->is_object() && j->empty()) {
        if (r + 1 != steps)
          return Status::Corrupt(rw + ": empty action {}; only the last row may be the done sentinel");
        present.assign(groups, false);
      } else {
        Status s = molmobot::FlattenPresent(*j, layout_.action, out, &present);
        if (!s.ok()) return s.WithContext(rw);
      }
      for (size_t g = 0; g < groups; ++g) {
        const int at = group_offset[g], width = layout_.action.groups[g].second;
        if (present[g]) {
          if (first_seen[g] < 0) first_seen[g] = frame;
        } else if (frame > 0) {
          std::copy_n(out - f.action_dim + at, width, out + at);
        }
      }
    }
    for (size_t g = 0; g < groups; ++g) {
      const int at = group_offset[g], width = layout_.action.groups[g].second;
      for (int64_t r = 0; r < frames && (first_seen[g] < 0 || r < first_seen[g]); ++r) {
        double* out = f.action.data() + r * f.action_dim + at;
        if (first_seen[g] < 0) {
          std::fill_n(out, width, std::numeric_limits<double>::quiet_NaN());
        } else {
          std::copy_n(f.action.data() + first_seen[g] * f.action_dim + at, width, out);
        }
      }
    }
  }
  f.timestamp.resize(static_cast<size_t>(frames));
  for (int64_t r = 0; r < frames; ++r) f.timestamp[static_cast<size_t>(r)] = static_cast<double>(r) / info_.fps;
  return f;
}

Result<VideoSource> MolmoBotDataset::Video(int64_t episode_index, const std::string& camera) const {
  DEMIAN_ASSIGN_OR_RETURN(size_t at, Position(episode_index));
  auto cam = std::find_if(info_.cameras.begin(), info_.cameras.end(), [&](const Camera& c) { return c.key == camera; });
  if (cam == info_.cameras.end()) return Status::NotFound(info_.root + ": no camera '" + camera + "'");
  DEMIAN_ASSIGN_OR_RETURN(OpenTraj o, OpenTrajectory(at));
  const std::string entry = "obs/sensor_data/" + camera;
  std::string name;
  std::string how;
  if (HasLink(o.group.get(), entry)) {
    DEMIAN_ASSIGN_OR_RETURN(name, ReadText(o.group.get(), entry, o.where + "/" + entry));
    how = "named by /" + ("traj_" + std::to_string(trajs_[at].number)) + "/" + entry;
    if (name.empty()) return Status::Corrupt(o.where + "/" + entry + ": empty file name");
    if (fs::path(name).is_absolute() || name.find("..") != std::string::npos) {
      return Status::Corrupt(o.where + "/" + entry + ": file name '" + name + "' is not a plain name beside the .h5");
    }
  } else {
    name = ConventionalVideoName(trajs_[at].number, camera, fs::path(files_[trajs_[at].file].path).filename().string());
    how = "by the naming convention; /traj_" + std::to_string(trajs_[at].number) + "/" + entry +
          " is absent (the authors' scripts/data/repair_video_paths.py writes it)";
  }
  // Beside the real file, so a directory of symlinked .h5 files still finds its videos.
  std::error_code ec;
  fs::path h5 = fs::canonical(files_[trajs_[at].file].path, ec);
  if (ec) h5 = files_[trajs_[at].file].path;
  fs::path mp4 = h5.parent_path() / name;
  if (!fs::is_regular_file(mp4, ec)) {
    return Status::NotFound(o.where + ": camera '" + camera + "' video " + mp4.string() + " (" + how + ") not found");
  }
  VideoSource v;
  v.camera = camera;
  v.frames = episodes_[at].length;
  v.fps = info_.fps;
  v.path = mp4.string();
  v.from_timestamp = 0;
  return v;
}

Result<std::vector<LabelSpan>> MolmoBotDataset::Labels(int64_t episode_index) const {
  DEMIAN_ASSIGN_OR_RETURN(size_t at, Position(episode_index));
  DEMIAN_ASSIGN_OR_RETURN(OpenTraj o, OpenTrajectory(at));
  const std::string phase = PhasePath(o.group.get());
  if (phase.empty()) return std::vector<LabelSpan>{};
  DEMIAN_ASSIGN_OR_RETURN(std::vector<int64_t> ids,
                          ReadIds(o.group.get(), phase, static_cast<hsize_t>(trajs_[at].steps), o.where + "/" + phase));
  DEMIAN_ASSIGN_OR_RETURN(json scene, ReadObsScene(o.group.get(), o.where));
  return molmobot::PhaseSpans(ids, episodes_[at].length, molmobot::ParseObsScene(scene).phases);
}

Result<std::optional<EpisodeMeta>> MolmoBotDataset::Metadata(int64_t episode_index) const {
  DEMIAN_ASSIGN_OR_RETURN(size_t at, Position(episode_index));
  DEMIAN_ASSIGN_OR_RETURN(OpenTraj o, OpenTrajectory(at));
  DEMIAN_ASSIGN_OR_RETURN(json scene, ReadObsScene(o.group.get(), o.where));
  EpisodeMeta m;
  m.objects = molmobot::ParseObsScene(scene).objects;
  m.raw = std::move(scene);
  const std::string ti = "obs/extra/task_info";
  if (HasLink(o.group.get(), ti)) {
    const std::string w = o.where + "/" + ti;
    auto row = ReadByteRow(o.group.get(), ti, static_cast<hsize_t>(trajs_[at].steps - 1), w);
    auto j = row.ok() ? molmobot::ParseLenientJson(molmobot::TrimNul(*row)) : Result<json>(row.status());
    if (j.ok()) {
      m.raw["task_info"] = std::move(j).value();
    } else {
      spdlog::warn("{} (last row): {}; task_info left out of the metadata", w, j.status().message());
    }
  }
  return std::optional<EpisodeMeta>(std::move(m));
}

}  // namespace

Result<std::unique_ptr<Dataset>> OpenMolmoBot(const std::string& path) { return MolmoBotDataset::Open(path); }

bool IsMolmoBotFile(const std::string& path) {
  QuietHdf5();
  if (H5Fis_hdf5(path.c_str()) <= 0) return false;
  if (!RegisterLzfFilter().ok()) return false;
  Hid f(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
  return f.ok() && !TrajGroups(f.get()).empty();
}

bool IsMolmoBotDirectory(const std::string& path) {
  std::error_code ec;
  fs::recursive_directory_iterator it(path, fs::directory_options::skip_permission_denied, ec), end;
  for (int seen = 0; !ec && it != end && seen < 100000; it.increment(ec), ++seen) {
    if (it.depth() > 2) {
      it.disable_recursion_pending();
      continue;
    }
    std::string name = it->path().filename().string();
    if (name.rfind("traj", 0) == 0 && it->path().extension() == ".h5" && it->is_regular_file(ec)) {
      return IsMolmoBotFile(it->path().string());
    }
  }
  return false;
}

}  // namespace demian::dataset
