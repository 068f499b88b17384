// egoverse.cc — EgoVerse episode groups (Zarr v3) as a Dataset. Layout and rules: egoverse.h.

#include "dataset/egoverse.h"

#include <turbojpeg.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <set>
#include <system_error>

#include "common/hash.h"
#include "common/log.h"
#include "dataset/zarr.h"

namespace demian::dataset {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr size_t kMaxEpisodes = 1'000'000;
constexpr int64_t kMaxSpans = 100'000;
constexpr int kMaxJpegSide = 16384;
constexpr double kMissingAbove = 1e8;  // the writers' "not tracked" sentinel is 1e9

// The state layout: three poses of 7 values, in this order.
constexpr const char* kPoseArrays[] = {"left.obs_ee_pose", "right.obs_ee_pose", "obs_head_pose"};
constexpr const char* kPoseFields[] = {"x", "y", "z", "qw", "qx", "qy", "qz"};
constexpr int kPoseWidth = 7;
constexpr int kStateDim = 3 * kPoseWidth;

struct EpisodeGroup {
  std::string dir;
  std::string name;  // directory name
  json attrs;
  int64_t total_frames = 0;
  double fps = 0;
  std::string task;
};

Status Bad(const std::string& where, const std::string& what) { return Status::Corrupt(where + ": " + what); }

// A JSON value for an error message: never throws (invalid UTF-8 is replaced), at most 80 chars.
std::string Dump(const json& j) {
  std::string s = j.dump(-1, ' ', false, json::error_handler_t::replace);
  return s.size() > 80 ? s.substr(0, 77) + "..." : s;
}

bool IsEpisodeGroup(const zarr::NodeMeta& m) { return m.node_type == "group" && m.attributes.contains("total_frames"); }

Result<EpisodeGroup> ReadEpisode(const std::string& dir, const zarr::NodeMeta& m) {
  const std::string where = dir + "/zarr.json";
  EpisodeGroup ep;
  ep.dir = dir;
  ep.name = fs::path(dir).filename().string();
  ep.attrs = m.attributes;
  const json& a = ep.attrs;
  const json& tf = a["total_frames"];
  if (!tf.is_number_integer() && !tf.is_number_unsigned()) return Bad(where, "attribute total_frames is " + Dump(tf) + ", not an integer");
  if (tf.is_number_unsigned() && tf.get<uint64_t>() > static_cast<uint64_t>(kMaxEpisodeFrames)) {
    return Bad(where, "attribute total_frames " + Dump(tf) + " is above 10000000");
  }
  ep.total_frames = tf.get<int64_t>();
  if (ep.total_frames < 0 || ep.total_frames > kMaxEpisodeFrames) return Bad(where, "attribute total_frames " + Dump(tf) + " is outside [0, 10000000]");
  auto fps = a.find("fps");
  if (fps == a.end()) return Bad(where, "no attribute fps");
  if (!fps->is_number() || !(fps->get<double>() > 0) || !std::isfinite(fps->get<double>()) || fps->get<double>() > 10000) {
    return Bad(where, "attribute fps is " + Dump(*fps) + ", not a positive frame rate");
  }
  ep.fps = fps->get<double>();
  for (const char* key : {"task_description", "task", "task_name"}) {
    auto it = a.find(key);
    if (it != a.end() && it->is_string() && !it->get<std::string>().empty()) {
      ep.task = it->get<std::string>();
      break;
    }
  }
  if (auto emb = a.find("embodiment"); emb != a.end() && !emb->is_string()) return Bad(where, "attribute embodiment is not a string");
  return ep;
}

Result<Image> DecodeJpegBytes(const std::string& bytes, const std::string& where) {
  tjhandle tj = tjInitDecompress();
  if (!tj) return Status::Internal(where + ": tjInitDecompress failed");
  auto* data = reinterpret_cast<const unsigned char*>(bytes.data());
  int w = 0, h = 0, subsamp = 0, colorspace = 0;
  Status status;
  Image img;
  if (tjDecompressHeader3(tj, data, static_cast<unsigned long>(bytes.size()), &w, &h, &subsamp, &colorspace) != 0) {
    status = Bad(where, std::string("not a JPEG: ") + tjGetErrorStr2(tj));
  } else if (w <= 0 || h <= 0 || w > kMaxJpegSide || h > kMaxJpegSide) {
    status = Bad(where, "JPEG of " + std::to_string(w) + " x " + std::to_string(h) + " pixels (at most 16384 a side)");
  } else {
    img.width = w;
    img.height = h;
    img.rgb.resize(static_cast<size_t>(w) * static_cast<size_t>(h) * 3);
    // Warnings (a truncated scan still yields a picture) are errors here: a cut-off frame is damage.
    if (tjDecompress2(tj, data, static_cast<unsigned long>(bytes.size()), img.rgb.data(), w, w * 3, h, TJPF_RGB, 0) != 0) {
      status = Bad(where, std::string("JPEG does not decode: ") + tjGetErrorStr2(tj));
    }
  }
  tjDestroy(tj);
  if (!status.ok()) return status;
  return img;
}

// Opens <episode>/<name>, or nullptr when the array does not exist.
Result<std::shared_ptr<const zarr::Array>> OpenArray(const EpisodeGroup& ep, const std::string& name, bool required) {
  auto a = zarr::Array::Open(ep.dir + "/" + name);
  if (!a.ok()) {
    if (a.status().code() == StatusCode::kNotFound && !required) return std::shared_ptr<const zarr::Array>();
    if (a.status().code() == StatusCode::kNotFound) {
      return Status::NotFound(ep.dir + "/" + name + ": no such array in the episode");
    }
    return a.status();
  }
  const auto& m = (*a)->meta();
  if (m.shape.empty() || m.shape[0] < ep.total_frames) {
    return Bad(ep.dir + "/" + name, "has " + std::to_string(m.shape.empty() ? 0 : m.shape[0]) +
                                        " rows, fewer than the episode's total_frames " + std::to_string(ep.total_frames));
  }
  return std::move(a).value();
}

class EgoVerseDataset final : public Dataset {
 public:
  const Info& info() const override { return info_; }
  const std::vector<Episode>& episodes() const override { return episodes_; }
  std::string id() const override { return id_; }

  Result<FrameData> ReadFrames(int64_t episode_index) const override {
    DEMIAN_ASSIGN_OR_RETURN(const EpisodeGroup* ep, Group(episode_index));
    FrameData f;
    f.frames = ep->total_frames;
    f.timestamp.resize(static_cast<size_t>(f.frames));
    for (int64_t i = 0; i < f.frames; ++i) f.timestamp[i] = static_cast<double>(i) / ep->fps;
    f.state_dim = kStateDim;
    f.state.assign(static_cast<size_t>(f.frames) * kStateDim, std::numeric_limits<double>::quiet_NaN());
    int hands = 0;
    for (int k = 0; k < 3; ++k) {
      DEMIAN_ASSIGN_OR_RETURN(std::shared_ptr<const zarr::Array> a, OpenArray(*ep, kPoseArrays[k], false));
      if (!a) continue;
      const auto& m = a->meta();
      if (m.shape.size() != 2 || m.shape[1] != kPoseWidth || m.data_type == zarr::DataType::kVariableLengthBytes) {
        return Bad(a->dir(), "shape " + json(m.shape).dump() + " of " + zarr::DataTypeName(m.data_type) +
                                 " is not a (T, 7) numeric pose (x, y, z, qw, qx, qy, qz)");
      }
      DEMIAN_ASSIGN_OR_RETURN(std::vector<double> v, a->ReadDoubles(f.frames));
      for (int64_t i = 0; i < f.frames; ++i) {
        const double* row = v.data() + i * kPoseWidth;
        bool missing = false;
        for (int c = 0; c < kPoseWidth; ++c) missing = missing || !std::isfinite(row[c]) || std::fabs(row[c]) >= kMissingAbove;
        if (missing) continue;  // the whole pose stays NaN: a sentinel is not a position
        std::copy(row, row + kPoseWidth, f.state.begin() + i * kStateDim + k * kPoseWidth);
      }
      if (k < 2) ++hands;
    }
    if (hands == 0) {
      return Status::NotFound(ep->dir + ": neither left.obs_ee_pose nor right.obs_ee_pose exists (an EgoVerse episode "
                              "needs at least one hand or end-effector pose)");
    }
    return f;
  }

  Result<VideoSource> Video(int64_t episode_index, const std::string& camera) const override {
    DEMIAN_ASSIGN_OR_RETURN(const EpisodeGroup* ep, Group(episode_index));
    if (!camera_keys_.count(camera)) {
      return Status::NotFound(ep->dir + ": '" + camera + "' is not a camera of this dataset (its features dtype is not "
                              "jpeg and its name does not start with images.)");
    }
    if (camera.find('/') != std::string::npos || camera.find("..") != std::string::npos) {
      return Status::NotFound(ep->dir + ": '" + camera + "' is not an array name");
    }
    DEMIAN_ASSIGN_OR_RETURN(std::shared_ptr<const zarr::Array> a, OpenArray(*ep, camera, true));
    const auto& m = a->meta();
    if (m.data_type != zarr::DataType::kVariableLengthBytes || m.shape.size() != 1) {
      return Bad(a->dir(), "an image array must be one-dimensional variable_length_bytes (one JPEG per frame), not " +
                               std::string(zarr::DataTypeName(m.data_type)) + " of shape " + json(m.shape).dump());
    }
    VideoSource src;
    src.camera = camera;
    src.frames = ep->total_frames;
    src.fps = ep->fps;
    const int64_t frames = ep->total_frames;
    src.decode = [a, frames](int64_t frame) -> Result<Image> {
      if (frame < 0 || frame >= frames) {
        return Status::InvalidArgument(a->dir() + ": frame " + std::to_string(frame) + " outside the episode's " +
                                       std::to_string(frames) + " frames");
      }
      std::string where = a->dir() + " frame " + std::to_string(frame);
      DEMIAN_ASSIGN_OR_RETURN(std::optional<std::string> bytes, a->ReadBytes(frame));
      if (!bytes || bytes->empty()) return Bad(where, "no JPEG was written for this frame");
      return DecodeJpegBytes(*bytes, where);
    };
    return src;
  }

  Result<std::vector<LabelSpan>> Labels(int64_t episode_index) const override {
    DEMIAN_ASSIGN_OR_RETURN(const EpisodeGroup* ep, Group(episode_index));
    std::vector<LabelSpan> spans;
    auto opened = zarr::Array::Open(ep->dir + "/annotations");
    if (!opened.ok()) {
      if (opened.status().code() == StatusCode::kNotFound) {  // annotations are optional
        std::error_code ec;
        if (fs::exists(ep->dir + "/language_annotations/zarr.json", ec)) {
          spdlog::warn("{}: language_annotations (an older writer's structured array) is not read; only "
                       "'annotations' JSON spans are",
                       ep->dir);
        }
        return spans;
      }
      return opened.status();
    }
    std::shared_ptr<const zarr::Array> a = std::move(opened).value();
    const auto& m = a->meta();
    const std::string where = a->dir();
    if (m.data_type != zarr::DataType::kVariableLengthBytes || m.shape.size() != 1) {
      return Bad(where, "annotations must be a one-dimensional variable_length_bytes array of JSON strings, not " +
                            std::string(zarr::DataTypeName(m.data_type)) + " of shape " + json(m.shape).dump());
    }
    if (m.shape[0] > kMaxSpans) return Bad(where, std::to_string(m.shape[0]) + " annotations (at most 100000)");
    DEMIAN_ASSIGN_OR_RETURN(std::vector<std::string> items, a->ReadAllBytes(m.shape[0]));
    const int64_t total = ep->total_frames;
    for (size_t k = 0; k < items.size(); ++k) {
      const std::string at = where + ": annotation " + std::to_string(k);
      json j = json::parse(items[k], nullptr, false);
      if (j.is_discarded() || !j.is_object()) return Status::Corrupt(at + " is not a JSON object: " + items[k].substr(0, 80));
      auto text = j.find("text");
      auto start = j.find("start_idx");
      auto end = j.find("end_idx");
      if (text == j.end() || !text->is_string()) return Status::Corrupt(at + " has no string 'text'");
      if (start == j.end() || !start->is_number_integer()) return Status::Corrupt(at + " has no integer 'start_idx'");
      if (end == j.end() || !end->is_number_integer()) return Status::Corrupt(at + " has no integer 'end_idx'");
      int64_t s = start->get<int64_t>(), e = end->get<int64_t>();
      // end_idx inclusive (the training loader's rule, egoverse.h); end_idx == total_frames is an
      // exclusive end written by the contribution guide's rule, and means the same last frame.
      if (e == total) e = total - 1;
      if (s < 0 || s > e || e >= total) {
        return Status::Corrupt(at + " ('" + text->get<std::string>().substr(0, 60) + "', start_idx " + Dump(*start) +
                               ", end_idx " + Dump(*end) + ") lies outside the episode's frames [0, " +
                               std::to_string(total - 1) + "] (end_idx is inclusive)");
      }
      spans.push_back({s, e + 1, text->get<std::string>()});
    }
    std::stable_sort(spans.begin(), spans.end(), [](const LabelSpan& x, const LabelSpan& y) { return x.from < y.from; });
    return spans;
  }

  Result<std::optional<EpisodeMeta>> Metadata(int64_t episode_index) const override {
    DEMIAN_ASSIGN_OR_RETURN(const EpisodeGroup* ep, Group(episode_index));
    (void)ep;
    return std::optional<EpisodeMeta>();
  }

  static Result<std::unique_ptr<Dataset>> Make(const std::string& root, std::vector<EpisodeGroup> groups);

 private:
  Result<const EpisodeGroup*> Group(int64_t episode_index) const {
    DEMIAN_ASSIGN_OR_RETURN(size_t at, Position(episode_index));
    return &groups_[at];
  }

  Info info_;
  std::set<std::string> camera_keys_;  // the image arrays (see Open)
  std::vector<Episode> episodes_;
  std::vector<EpisodeGroup> groups_;
  std::string id_;
};

Result<std::unique_ptr<Dataset>> EgoVerseDataset::Make(const std::string& root, std::vector<EpisodeGroup> groups) {
  auto ds = std::make_unique<EgoVerseDataset>();
  Info& info = ds->info_;
  info.format = Format::kEgoVerse;
  info.root = root;
  const EpisodeGroup& first = groups.front();
  // Nested, not the attributes themselves: they describe one episode (its total_frames is not
  // the dataset's).
  info.raw_info = {{"first_episode", first.name}, {"attributes", first.attrs}};
  if (auto e = first.attrs.find("embodiment"); e != first.attrs.end() && e->is_string()) info.robot_type = e->get<std::string>();
  else if (auto r = first.attrs.find("robot_type"); r != first.attrs.end() && r->is_string()) info.robot_type = r->get<std::string>();
  info.fps = first.fps;
  info.state_dim = kStateDim;
  for (const char* a : kPoseArrays) {
    for (const char* f : kPoseFields) info.state_names.push_back(std::string(a) + "." + f);
  }
  std::set<std::string> tasks;
  std::string names;
  int64_t frames = 0;
  for (size_t i = 0; i < groups.size(); ++i) {
    const EpisodeGroup& g = groups[i];
    if (g.fps != first.fps) {
      spdlog::warn("{}: fps {} differs from the first episode's {}; each episode keeps its own", g.dir, g.fps, first.fps);
    }
    Episode ep;
    ep.index = static_cast<int64_t>(i);
    ep.length = g.total_frames;
    ep.task = g.task;
    if (!g.task.empty()) ep.tasks.push_back(g.task);
    ep.global_from = frames;
    frames += g.total_frames;
    tasks.insert(g.task);
    names += g.name + "\n";
    ds->episodes_.push_back(std::move(ep));
  }
  info.total_episodes = static_cast<int64_t>(groups.size());
  info.total_frames = frames;
  info.total_tasks = static_cast<int64_t>(tasks.size());

  // Cameras: as the authors' loader finds them, the arrays whose `features` entry has dtype
  // "jpeg" (the writer records one per image key, whatever its name: images.front_1,
  // observations.images.front, ...); plus, for files without `features`, the images.* arrays.
  const json* features = first.attrs.contains("features") && first.attrs["features"].is_object() ? &first.attrs["features"] : nullptr;
  std::set<std::string> cam_set;
  std::error_code ec;
  for (fs::directory_iterator it(first.dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::string n = it->path().filename().string();
    if (!it->is_directory(ec)) continue;
    if (features && features->contains(n) && (*features)[n].is_object() && (*features)[n].value("dtype", "") == "jpeg") {
      cam_set.insert(n);
    } else if (n.rfind("images.", 0) == 0) {
      cam_set.insert(n);
    }
  }
  std::vector<std::string> cams(cam_set.begin(), cam_set.end());
  ds->camera_keys_ = std::move(cam_set);
  ds->groups_ = std::move(groups);
  for (const auto& key : cams) {
    Camera cam;
    cam.key = key;
    cam.codec = "jpeg";
    if (features && features->contains(key)) {
      const json& sh = (*features)[key].is_object() ? (*features)[key].value("shape", json()) : json();
      if (sh.is_array() && sh.size() == 3 && sh[0].is_number_integer() && sh[1].is_number_integer()) {
        cam.height = sh[0].get<int>();
        cam.width = sh[1].get<int>();
      }
    }
    auto src = ds->Video(0, key);
    if (src.ok()) {
      cam.present = true;
      if ((cam.width <= 0 || cam.height <= 0) && src->frames > 0) {
        auto img = src->decode(0);
        if (img.ok()) {
          cam.width = img->width;
          cam.height = img->height;
        } else {
          spdlog::warn("{}", img.status().message());
        }
      }
    } else {
      spdlog::warn("{}", src.status().message());
    }
    info.cameras.push_back(std::move(cam));
  }
  ds->id_ = Hex64(Fnv1a64("egoverse\n" + fs::path(root).filename().string() + "\n" + names + std::to_string(frames)));
  return std::unique_ptr<Dataset>(std::move(ds));
}

}  // namespace

bool LooksLikeEgoVerse(const std::string& dir) {
  std::error_code ec;
  if (fs::exists(fs::path(dir) / "zarr.json", ec)) return true;
  size_t seen = 0;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end && seen < 64; it.increment(ec), ++seen) {
    if (it->is_directory(ec) && fs::exists(it->path() / "zarr.json", ec)) return true;
  }
  return false;
}

Result<std::unique_ptr<Dataset>> OpenEgoVerse(const std::string& path) {
  std::error_code ec;
  fs::path root = fs::absolute(fs::path(path), ec);
  if (ec) root = fs::path(path);
  std::string r = root.lexically_normal().string();
  while (r.size() > 1 && r.back() == '/') r.pop_back();
  std::vector<EpisodeGroup> groups;
  if (fs::exists(fs::path(r) / "zarr.json", ec)) {
    DEMIAN_ASSIGN_OR_RETURN(zarr::NodeMeta m, zarr::ReadNodeMetadata(r));
    if (m.node_type == "array") return Status::InvalidArgument(r + ": a Zarr array, not an EgoVerse episode group or a directory of them");
    if (IsEpisodeGroup(m)) {
      DEMIAN_ASSIGN_OR_RETURN(EpisodeGroup g, ReadEpisode(r, m));
      groups.push_back(std::move(g));
      return EgoVerseDataset::Make(r, std::move(groups));
    }
  }
  std::vector<std::string> dirs;
  for (fs::directory_iterator it(r, ec), end; !ec && it != end; it.increment(ec)) {
    if (it->is_directory(ec) && fs::exists(it->path() / "zarr.json", ec)) dirs.push_back(it->path().string());
    if (dirs.size() > kMaxEpisodes) return Bad(r, "more than 1000000 episode groups");
  }
  if (ec) return Status::Io(r + ": " + ec.message());
  std::sort(dirs.begin(), dirs.end());
  for (const auto& d : dirs) {
    DEMIAN_ASSIGN_OR_RETURN(zarr::NodeMeta m, zarr::ReadNodeMetadata(d));
    if (!IsEpisodeGroup(m)) {
      spdlog::info("{}: a Zarr {} without total_frames, not an EgoVerse episode: skipped", d, m.node_type);
      continue;
    }
    DEMIAN_ASSIGN_OR_RETURN(EpisodeGroup g, ReadEpisode(d, m));
    groups.push_back(std::move(g));
  }
  if (groups.empty()) {
    return Status::NotFound(r + ": no EgoVerse episode group (a Zarr v3 group whose zarr.json attributes hold total_frames)");
  }
  return EgoVerseDataset::Make(r, std::move(groups));
}

}  // namespace demian::dataset
