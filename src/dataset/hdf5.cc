#include "dataset/hdf5.h"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <set>

#include <hdf5.h>

#include "common/hash.h"
#include "common/log.h"
#include "dataset/ep_meta.h"
#include "dataset/hdf5_lzf.h"
#include "dataset/hdf5_util.h"

namespace demian::dataset {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr hsize_t kMaxDemos = 1'000'000;
constexpr hsize_t kMaxWidth = 4096;
constexpr hsize_t kMaxImageSide = 4096;
constexpr hsize_t kMaxReadElements = hsize_t{1} << 27;  // one ReadFrames call: 1 GiB of doubles
constexpr double kDefaultFps = 20;  // RoboCasa's control frequency

// The state vector's parts, in concatenation order.
struct StatePart {
  const char* key;
  std::vector<const char*> suffixes;  // names when the width is the expected one
};
const StatePart kStateParts[] = {
    {"robot0_eef_pos", {"x", "y", "z"}},
    {"robot0_eef_quat", {"x", "y", "z", "w"}},
    {"robot0_gripper_qpos", {}},
};

// A numeric [rows, cols] dataset's width, checking its rank, type and length.
Result<int> MatrixWidth(hid_t loc, const std::string& name, hsize_t rows, const std::string& where) {
  DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(loc, name, where));
  if (s.type_class != H5T_FLOAT && s.type_class != H5T_INTEGER) return Status::Corrupt(where + ": not numeric");
  if (s.dims.size() != 2) {
    return Status::Corrupt(where + ": expected shape [frames, width], got " + DimsText(s.dims));
  }
  if (s.dims[0] != rows) {
    return Status::Corrupt(where + ": has " + std::to_string(s.dims[0]) + " rows, the demo has " +
                           std::to_string(rows) + " frames");
  }
  if (s.dims[1] == 0 || s.dims[1] > kMaxWidth) return Status::Corrupt(where + ": width " + std::to_string(s.dims[1]) + " out of range");
  return static_cast<int>(s.dims[1]);
}

Status ReadMatrix(hid_t loc, const std::string& name, hsize_t rows, hsize_t cols, const std::string& where,
                  std::vector<double>* out) {
  if (rows * cols > kMaxReadElements) return Status::Corrupt(where + ": too large to read at once");
  Hid d(H5Dopen2(loc, name.c_str(), H5P_DEFAULT));
  if (!d.ok()) return Status::Corrupt(where + ": not a dataset");
  out->assign(static_cast<size_t>(rows * cols), 0.0);
  if (rows == 0) return Status::Ok();
  if (H5Dread(d.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, out->data()) < 0) {
    return Status::Corrupt(where + ": read failed (corrupt chunk or unavailable compression filter)");
  }
  return Status::Ok();
}

std::optional<int64_t> DemoNumber(const std::string& name) {
  if (name.rfind("demo_", 0) != 0 || name.size() == 5) return std::nullopt;
  int64_t n = 0;
  const char* b = name.data() + 5;
  const char* e = name.data() + name.size();
  auto [p, ec] = std::from_chars(b, e, n);
  if (ec != std::errc() || p != e || n < 0) return std::nullopt;
  return n;
}

std::string StringField(const json& j, const char* key) {
  auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : "";
}

// The shared read-only file; decoders handed out by Video() keep it open.
struct File {
  Hid id;
};

struct Demo {
  std::string name;  // "demo_3"
  json ep_meta;      // null when absent
};

struct Layout {
  std::vector<std::pair<std::string, int>> state_parts;  // obs key, width
  int action_dim = 0;
};

class Hdf5Dataset final : public Dataset {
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
  Status CheckDemo(hid_t demo, const std::string& where, hsize_t frames, bool first);

  Info info_;
  std::vector<Episode> episodes_;
  std::vector<Demo> demos_;  // parallel to episodes_
  Layout layout_;
  std::string id_;
  std::shared_ptr<File> file_;
};

Status Hdf5Dataset::CheckDemo(hid_t demo, const std::string& where, hsize_t frames, bool first) {
  if (!HasLink(demo, "actions")) return Status::Corrupt(where + "/actions: missing");
  DEMIAN_ASSIGN_OR_RETURN(int action_dim, MatrixWidth(demo, "actions", frames, where + "/actions"));
  bool has_obs = HasLink(demo, "obs");
  Hid obs(has_obs ? H5Gopen2(demo, "obs", H5P_DEFAULT) : H5I_INVALID_HID);
  if (has_obs && !obs.ok()) return Status::Corrupt(where + "/obs: not a group");
  if (first) {
    layout_.action_dim = action_dim;
    for (const auto& part : kStateParts) {
      if (!obs.ok() || !HasLink(obs.get(), part.key)) continue;
      DEMIAN_ASSIGN_OR_RETURN(int w, MatrixWidth(obs.get(), part.key, frames, where + "/obs/" + part.key));
      layout_.state_parts.emplace_back(part.key, w);
      for (int i = 0; i < w; ++i) {
        bool named = part.suffixes.size() == static_cast<size_t>(w);
        info_.state_names.push_back(std::string(part.key) + "." + (named ? part.suffixes[i] : std::to_string(i)));
      }
      info_.state_dim += w;
    }
    info_.action_dim = action_dim;
    if (obs.ok()) {
      H5G_info_t gi;
      if (H5Gget_info(obs.get(), &gi) < 0) return Status::Corrupt(where + "/obs: unreadable group");
      for (hsize_t i = 0; i < std::min<hsize_t>(gi.nlinks, 1024); ++i) {
        char name[256];
        ssize_t n = H5Lget_name_by_idx(obs.get(), ".", H5_INDEX_NAME, H5_ITER_INC, i, name, sizeof name, H5P_DEFAULT);
        if (n <= 0 || n >= static_cast<ssize_t>(sizeof name)) continue;
        std::string key(name);
        if (key.size() < 7 || key.compare(key.size() - 6, 6, "_image") != 0) continue;
        auto s = DatasetShape(obs.get(), key, where + "/obs/" + key);
        if (!s.ok()) continue;
        const auto& d = s->dims;
        bool rgb = d.size() == 4 && d[3] == 3 && s->type_class == H5T_INTEGER && s->type_size == 1 && d[0] == frames &&
                   d[1] > 0 && d[2] > 0 && d[1] <= kMaxImageSide && d[2] <= kMaxImageSide;
        if (!rgb) {
          spdlog::warn("{}/obs/{}: shape {} is not [frames, H, W, 3] uint8: not a camera", where, key, DimsText(d));
          continue;
        }
        info_.cameras.push_back({key, "raw", static_cast<int>(d[2]), static_cast<int>(d[1]), true});
      }
    }
    return Status::Ok();
  }
  if (action_dim != layout_.action_dim) {
    return Status::Corrupt(where + "/actions: width " + std::to_string(action_dim) + ", the first demo's is " +
                           std::to_string(layout_.action_dim));
  }
  for (const auto& [key, width] : layout_.state_parts) {
    if (!obs.ok() || !HasLink(obs.get(), key)) return Status::Corrupt(where + "/obs/" + key + ": missing (the first demo has it)");
    DEMIAN_ASSIGN_OR_RETURN(int w, MatrixWidth(obs.get(), key, frames, where + "/obs/" + key));
    if (w != width) {
      return Status::Corrupt(where + "/obs/" + key + ": width " + std::to_string(w) + ", the first demo's is " +
                             std::to_string(width));
    }
  }
  return Status::Ok();
}

Result<std::unique_ptr<Dataset>> Hdf5Dataset::Open(const std::string& path) {
  QuietHdf5();
  DEMIAN_RETURN_IF_ERROR(RegisterLzfFilter());
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return Status::NotFound(path + ": no such file");
  if (H5Fis_hdf5(path.c_str()) <= 0) return Status::Corrupt(path + ": not an HDF5 file");
  auto ds = std::make_unique<Hdf5Dataset>();
  ds->file_ = std::make_shared<File>();
  ds->file_->id = Hid(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
  if (!ds->file_->id.ok()) return Status::Corrupt(path + ": libhdf5 cannot open it (truncated or damaged)");
  hid_t file = ds->file_->id.get();
  if (!HasLink(file, "data")) {
    return Status::Corrupt(path + ": no /data group (expected the robomimic layout /data/demo_N)");
  }
  Hid data(H5Gopen2(file, "data", H5P_DEFAULT));
  if (!data.ok()) return Status::Corrupt(path + ": /data is not a group");

  Info& info = ds->info_;
  info.format = Format::kHdf5;
  info.root = fs::absolute(path, ec).string();
  info.fps = kDefaultFps;
  info.raw_info = json::object();
  std::string env_name;
  if (auto env = StringAttribute(data.get(), "env_args")) {
    json j = json::parse(*env, nullptr, false);
    if (j.is_discarded()) {
      spdlog::warn("{}: /data attribute env_args is not JSON; ignored", path);
      info.raw_info["env_args"] = *env;
    } else {
      info.raw_info["env_args"] = j;
      if (j.is_object()) {
        env_name = StringField(j, "env_name");
        auto kw = j.find("env_kwargs");
        if (kw != j.end() && kw->is_object()) {
          if (auto f = kw->find("control_freq"); f != kw->end() && f->is_number() && f->get<double>() > 0 &&
                                                 f->get<double>() <= 10000) {
            info.fps = f->get<double>();
          }
          if (auto r = kw->find("robots"); r != kw->end()) {
            if (r->is_string()) info.robot_type = r->get<std::string>();
            if (r->is_array() && !r->empty() && (*r)[0].is_string()) info.robot_type = (*r)[0].get<std::string>();
          }
        }
      }
    }
  }
  if (auto total = IntAttribute(data.get(), "total")) info.raw_info["total"] = *total;

  H5G_info_t gi;
  if (H5Gget_info(data.get(), &gi) < 0) return Status::Corrupt(path + ": /data is unreadable");
  if (gi.nlinks > kMaxDemos) return Status::Corrupt(path + ": /data has more than 1000000 entries");
  std::vector<std::pair<int64_t, std::string>> names;
  for (hsize_t i = 0; i < gi.nlinks; ++i) {
    char name[256];
    ssize_t n = H5Lget_name_by_idx(data.get(), ".", H5_INDEX_NAME, H5_ITER_INC, i, name, sizeof name, H5P_DEFAULT);
    if (n <= 0 || n >= static_cast<ssize_t>(sizeof name)) continue;
    if (auto num = DemoNumber(name)) names.emplace_back(*num, name);
  }
  if (names.empty()) return Status::Corrupt(path + ": /data holds no demo_N groups");
  std::sort(names.begin(), names.end());

  std::set<std::string> tasks;
  int64_t global = 0;
  for (const auto& [number, name] : names) {
    const std::string where = path + ": /data/" + name;
    Hid demo(H5Gopen2(data.get(), name.c_str(), H5P_DEFAULT));
    if (!demo.ok()) return Status::Corrupt(where + ": not a group");
    hsize_t frames = 0;
    if (auto ns = IntAttribute(demo.get(), "num_samples")) {
      if (*ns < 0 || static_cast<hsize_t>(*ns) > static_cast<hsize_t>(kMaxEpisodeFrames)) {
        return Status::Corrupt(where + ": num_samples " + std::to_string(*ns) + " out of range");
      }
      frames = static_cast<hsize_t>(*ns);
    } else if (HasLink(demo.get(), "actions")) {
      DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(demo.get(), "actions", where + "/actions"));
      if (s.dims.empty() || s.dims[0] > static_cast<hsize_t>(kMaxEpisodeFrames)) return Status::Corrupt(where + "/actions: bad shape " + DimsText(s.dims));
      frames = s.dims[0];
    }
    DEMIAN_RETURN_IF_ERROR(ds->CheckDemo(demo.get(), where, frames, ds->demos_.empty()));

    Demo d;
    d.name = name;
    if (auto meta = StringAttribute(demo.get(), "ep_meta")) {
      d.ep_meta = json::parse(*meta, nullptr, false);
      if (d.ep_meta.is_discarded()) {
        spdlog::warn("{}: ep_meta is not JSON; ignored", where);
        d.ep_meta = nullptr;
      }
    }
    Episode ep;
    ep.index = number;
    ep.length = static_cast<int64_t>(frames);
    ep.global_from = global;
    global += ep.length;
    if (d.ep_meta.is_object()) ep.task = StringField(d.ep_meta, "lang");
    if (ep.task.empty()) ep.task = env_name;
    if (!ep.task.empty()) {
      ep.tasks.push_back(ep.task);
      tasks.insert(ep.task);
    }
    ds->episodes_.push_back(std::move(ep));
    ds->demos_.push_back(std::move(d));
  }
  info.total_episodes = static_cast<int64_t>(ds->episodes_.size());
  info.total_frames = global;
  info.total_tasks = static_cast<int64_t>(tasks.size());
  ds->id_ = Hex64(Fnv1a64("hdf5\n" + fs::path(path).filename().string() + "\n" + std::to_string(info.total_episodes) +
                          "\n" + std::to_string(info.total_frames) + "\n" + info.robot_type));
  return std::unique_ptr<Dataset>(std::move(ds));
}

Result<FrameData> Hdf5Dataset::ReadFrames(int64_t episode_index) const {
  QuietHdf5();
  DEMIAN_ASSIGN_OR_RETURN(size_t at, Position(episode_index));
  const Episode& ep = episodes_[at];
  const std::string where = info_.root + ": /data/" + demos_[at].name;
  Hid demo(H5Gopen2(file_->id.get(), ("data/" + demos_[at].name).c_str(), H5P_DEFAULT));
  if (!demo.ok()) return Status::Corrupt(where + ": cannot open");
  const hsize_t rows = static_cast<hsize_t>(ep.length);
  FrameData f;
  f.frames = ep.length;
  f.action_dim = layout_.action_dim;
  DEMIAN_RETURN_IF_ERROR(ReadMatrix(demo.get(), "actions", rows, static_cast<hsize_t>(layout_.action_dim),
                                    where + "/actions", &f.action));
  f.state_dim = info_.state_dim;
  if (rows * static_cast<hsize_t>(f.state_dim) > kMaxReadElements) return Status::Corrupt(where + ": state too large");
  f.state.assign(static_cast<size_t>(rows) * f.state_dim, 0.0);
  int offset = 0;
  std::vector<double> part;
  for (const auto& [key, width] : layout_.state_parts) {
    DEMIAN_RETURN_IF_ERROR(ReadMatrix(demo.get(), "obs/" + key, rows, static_cast<hsize_t>(width),
                                      where + "/obs/" + key, &part));
    for (hsize_t r = 0; r < rows; ++r) {
      std::copy_n(part.begin() + static_cast<std::ptrdiff_t>(r * width), width,
                  f.state.begin() + static_cast<std::ptrdiff_t>(r * f.state_dim + offset));
    }
    offset += width;
  }
  f.timestamp.resize(static_cast<size_t>(rows));
  for (hsize_t r = 0; r < rows; ++r) f.timestamp[r] = static_cast<double>(r) / info_.fps;
  return f;
}

Result<VideoSource> Hdf5Dataset::Video(int64_t episode_index, const std::string& camera) const {
  QuietHdf5();
  DEMIAN_ASSIGN_OR_RETURN(size_t at, Position(episode_index));
  auto cam = std::find_if(info_.cameras.begin(), info_.cameras.end(), [&](const Camera& c) { return c.key == camera; });
  if (cam == info_.cameras.end()) return Status::NotFound(info_.root + ": no camera '" + camera + "'");
  const std::string dset = "/data/" + demos_[at].name + "/obs/" + camera;
  const std::string where = info_.root + ": " + dset;
  const int64_t frames = episodes_[at].length;
  if (!HasLink(file_->id.get(), "data/" + demos_[at].name + "/obs") ||
      !HasLink(file_->id.get(), "data/" + demos_[at].name + "/obs/" + camera)) {
    return Status::NotFound(where + ": missing");
  }
  DEMIAN_ASSIGN_OR_RETURN(Shape s, DatasetShape(file_->id.get(), dset, where));
  if (s.dims.size() != 4 || s.dims[0] != static_cast<hsize_t>(frames) || s.dims[1] != static_cast<hsize_t>(cam->height) ||
      s.dims[2] != static_cast<hsize_t>(cam->width) || s.dims[3] != 3 || s.type_class != H5T_INTEGER || s.type_size != 1) {
    return Status::Corrupt(where + ": shape " + DimsText(s.dims) + ", expected [" + std::to_string(frames) + ", " +
                           std::to_string(cam->height) + ", " + std::to_string(cam->width) + ", 3] uint8");
  }
  VideoSource v;
  v.camera = camera;
  v.frames = frames;
  v.fps = info_.fps;
  const int width = cam->width, height = cam->height;
  std::shared_ptr<File> file = file_;
  v.decode = [file, dset, where, frames, width, height](int64_t frame) -> Result<Image> {
    QuietHdf5();
    if (frame < 0 || frame >= frames) {
      return Status::NotFound(where + ": no frame " + std::to_string(frame) + " (" + std::to_string(frames) + " frames)");
    }
    Hid d(H5Dopen2(file->id.get(), dset.c_str(), H5P_DEFAULT));
    Hid space(d.ok() ? H5Dget_space(d.get()) : H5I_INVALID_HID);
    if (!space.ok()) return Status::Corrupt(where + ": cannot open");
    hsize_t start[4] = {static_cast<hsize_t>(frame), 0, 0, 0};
    hsize_t count[4] = {1, static_cast<hsize_t>(height), static_cast<hsize_t>(width), 3};
    if (H5Sselect_hyperslab(space.get(), H5S_SELECT_SET, start, nullptr, count, nullptr) < 0) {
      return Status::Corrupt(where + ": bad selection");
    }
    Hid mem(H5Screate_simple(4, count, nullptr));
    Image img;
    img.width = width;
    img.height = height;
    img.rgb.resize(static_cast<size_t>(width) * height * 3);
    if (H5Dread(d.get(), H5T_NATIVE_UINT8, mem.get(), space.get(), H5P_DEFAULT, img.rgb.data()) < 0) {
      return Status::Corrupt(where + ": frame " + std::to_string(frame) + " unreadable");
    }
    return img;
  };
  return v;
}

Result<std::vector<LabelSpan>> Hdf5Dataset::Labels(int64_t episode_index) const {
  DEMIAN_RETURN_IF_ERROR(Position(episode_index).status());
  return std::vector<LabelSpan>{};
}

Result<std::optional<EpisodeMeta>> Hdf5Dataset::Metadata(int64_t episode_index) const {
  DEMIAN_ASSIGN_OR_RETURN(size_t at, Position(episode_index));
  if (demos_[at].ep_meta.is_null()) return std::optional<EpisodeMeta>();
  return std::optional<EpisodeMeta>(ParseRoboCasaEpMeta(demos_[at].ep_meta));
}

}  // namespace

Result<std::unique_ptr<Dataset>> OpenHdf5(const std::string& path) { return Hdf5Dataset::Open(path); }

}  // namespace demian::dataset
