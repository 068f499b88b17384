#include "sample/sample.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/file.h"
#include "common/log.h"
#include "sample/render.h"
#include "sample/scene.h"
#include "sample/sim.h"
#include "sample/tasks.h"
#include "sql/duck.h"
#include "video/encoder.h"

namespace demian::sample {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

namespace {

constexpr double kMotionThreshold = 0.02;  // metres: an axis "moves" in a phase beyond this

Status Validate(const SampleOptions& o) {
  if (o.out.empty()) return Status::InvalidArgument("--out is required");
  if (o.episodes < 1 || o.episodes > 5000) {
    return Status::InvalidArgument(fmt::format("--episodes {} must be in [1, 5000]", o.episodes));
  }
  if (o.width < 16 || o.height < 16 || o.width > 1024 || o.height > 1024 || o.width % 2 || o.height % 2) {
    return Status::InvalidArgument(
        fmt::format("--size {}x{}: width and height must be even and in [16, 1024]", o.width, o.height));
  }
  if (o.fps < 5 || o.fps > 60) return Status::InvalidArgument(fmt::format("--fps {} must be in [5, 60]", o.fps));
  if (!(o.noise >= 0 && o.noise <= 0.05)) return Status::InvalidArgument(fmt::format("--noise {} must be in [0, 0.05] m", o.noise));
  return Status::Ok();
}

// DART's perturbation for one episode draw: an Ornstein-Uhlenbeck process per axis with
// stationary standard deviation `sigma` and a 0.5 s time constant, starting at 0.
std::vector<Vec3> Perturbation(uint64_t seed, int episode, int draw, int frames, int fps, double sigma) {
  Rng rng(seed * 0x9E3779B97F4A7C15ull ^ (static_cast<uint64_t>(episode) << 20) ^ static_cast<uint64_t>(draw) ^
          0xD1B54A32D192ED03ull);
  const double rho = std::exp(-1.0 / (0.5 * fps)), kick = sigma * std::sqrt(1 - rho * rho);
  std::vector<Vec3> out(static_cast<size_t>(frames));
  Vec3 x{0, 0, 0};
  for (auto& v : out) {
    for (int k = 0; k < 3; ++k) {
      // Box-Muller from two uniforms in (0, 1].
      double u1 = 1.0 - rng.Uniform(0, 1), u2 = rng.Uniform(0, 1);
      double g = std::sqrt(-2.0 * std::log(u1)) * std::cos(2 * M_PI * u2);
      x[k] = rho * x[k] + kick * g;
    }
    v = x;
  }
  return out;
}

Status WriteText(const fs::path& path, const std::string& text) { return WriteFileAtomically(path, text); }

Status MakeDirs(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return Status::Io(dir.string() + ": cannot create directory: " + ec.message());
  return Status::Ok();
}

// Summary statistics of one feature, LeRobot's stats.json shape (one entry per dimension).
class NumericStats {
 public:
  explicit NumericStats(int dims) : values_(dims) {}
  void Add(int dim, double v) { values_[dim].push_back(v); }
  Json ToJson() {
    Json j;
    const char* keys[] = {"min", "max", "mean", "std", "q01", "q10", "q50", "q90", "q99"};
    std::map<std::string, Json> out;
    for (const char* k : keys) out[k] = Json::array();
    for (auto& v : values_) {
      std::sort(v.begin(), v.end());
      double mean = 0, sq = 0;
      for (double x : v) mean += x;
      mean /= std::max<size_t>(1, v.size());
      for (double x : v) sq += (x - mean) * (x - mean);
      double stddev = std::sqrt(sq / std::max<size_t>(1, v.size()));
      auto quantile = [&](double q) {  // linear interpolation, as numpy's default
        if (v.empty()) return 0.0;
        double pos = q * (v.size() - 1);
        size_t lo = static_cast<size_t>(std::floor(pos));
        size_t hi = std::min(lo + 1, v.size() - 1);
        return v[lo] + (pos - lo) * (v[hi] - v[lo]);
      };
      out["min"].push_back(v.empty() ? 0 : v.front());
      out["max"].push_back(v.empty() ? 0 : v.back());
      out["mean"].push_back(mean);
      out["std"].push_back(stddev);
      out["q01"].push_back(quantile(0.01));
      out["q10"].push_back(quantile(0.10));
      out["q50"].push_back(quantile(0.50));
      out["q90"].push_back(quantile(0.90));
      out["q99"].push_back(quantile(0.99));
    }
    for (const char* k : {"min", "max", "mean", "std"}) j[k] = out[k];
    j["count"] = Json::array({values_.empty() ? 0 : values_[0].size()});
    for (const char* k : {"q01", "q10", "q50", "q90", "q99"}) j[k] = out[k];
    return j;
  }

 private:
  std::vector<std::vector<double>> values_;
};

// Per-channel pixel statistics in [0, 1], shaped [3, 1, 1] as LeRobot writes for images.
struct ImageStats {
  double sum[3] = {0, 0, 0};
  double sum_sq[3] = {0, 0, 0};
  double min[3] = {1, 1, 1};
  double max[3] = {0, 0, 0};
  int64_t pixels = 0;
  int64_t frames = 0;
  void Add(const Image& im) {
    const size_t n = im.rgb.size() / 3;
    for (size_t i = 0; i < n; ++i) {
      for (int c = 0; c < 3; ++c) {
        double v = im.rgb[3 * i + c] / 255.0;
        sum[c] += v;
        sum_sq[c] += v * v;
        min[c] = std::min(min[c], v);
        max[c] = std::max(max[c], v);
      }
    }
    pixels += static_cast<int64_t>(n);
    ++frames;
  }
  Json ToJson() const {
    auto nest = [](double a, double b, double c) {
      return Json::array({Json::array({Json::array({a})}), Json::array({Json::array({b})}),
                          Json::array({Json::array({c})})});
    };
    double mean[3], sd[3];
    for (int c = 0; c < 3; ++c) {
      mean[c] = pixels ? sum[c] / pixels : 0;
      sd[c] = pixels ? std::sqrt(std::max(0.0, sum_sq[c] / pixels - mean[c] * mean[c])) : 0;
    }
    Json j;
    j["min"] = nest(min[0], min[1], min[2]);
    j["max"] = nest(max[0], max[1], max[2]);
    j["mean"] = nest(mean[0], mean[1], mean[2]);
    j["std"] = nest(sd[0], sd[1], sd[2]);
    j["count"] = Json::array({frames});
    return j;
  }
};

Json Pos(const Vec3& p) {
  // Millimetre rounding keeps the sidecars readable; the exact values are not needed there.
  auto r = [](double v) { return std::round(v * 1000.0) / 1000.0; };
  return Json::array({r(p[0]), r(p[1]), r(p[2])});
}

}  // namespace

namespace {

// What stands in a layout, as ep_meta.json names it: the present cubes (objects) and the table,
// the present pads, the drawer handle and the button cap (fixtures).
struct Thing {
  const char* name;
  const char* category;
  const char* cls;
  const char* color;
  Vec3 pos;
};

std::vector<Thing> Objects(const Layout& l) {
  std::vector<Thing> objects;
  if (l.cube_present[kRed]) objects.push_back({"cube", "cube", "Box", "red", l.cube[kRed]});
  if (l.cube_present[kBlue]) objects.push_back({"blue_cube", "cube", "Box", "blue", l.cube[kBlue]});
  return objects;
}

std::vector<Thing> Fixtures(const Layout& l) {
  std::vector<Thing> fixtures = {{"table", "table", "Table", "brown", {0.525, 0.0, 0.0}}};
  if (l.pad_present[kGreen]) fixtures.push_back({"pad", "pad", "Pad", "green", {l.pad[kGreen][0], l.pad[kGreen][1], kPadTop}});
  if (l.pad_present[kYellow])
    fixtures.push_back({"yellow_pad", "pad", "Pad", "yellow", {l.pad[kYellow][0], l.pad[kYellow][1], kPadTop}});
  fixtures.push_back({"drawer", "drawer", "Drawer", "blue", l.HandleCentre(l.drawer_open)});
  fixtures.push_back({"button", "button", "Button", "orange", {l.button[0], l.button[1], kButtonTopRest}});
  return fixtures;
}

Json ThingJson(const Thing& t) {
  return {{"name", t.name}, {"category", t.category}, {"color", t.color}, {"pos", Pos(t.pos)}};
}

}  // namespace

nlohmann::ordered_json EpisodeMetaJson(int episode, int task_index, const AtomicTask& task, const Layout& l) {
  Json j;
  j["lang"] = task.text;
  j["episode_index"] = episode;
  j["task_index"] = task_index;
  j["layout_id"] = 0;
  j["style_id"] = 0;
  j["objects"] = Json::array();
  j["object_cfgs"] = Json::array();
  for (const auto& o : Objects(l)) {
    j["objects"].push_back(ThingJson(o));
    j["object_cfgs"].push_back({{"name", o.name},
                                {"info", {{"cat", o.category}, {"color", o.color}}},
                                {"placement", {{"pos", Pos(o.pos)}}}});
  }
  j["fixture_list"] = Json::array();
  j["fixtures"] = Json::object();
  for (const auto& f : Fixtures(l)) {
    j["fixture_list"].push_back(ThingJson(f));
    j["fixtures"][f.name] = {{"cls", f.cls}, {"category", f.category}, {"color", f.color}, {"pos", Pos(f.pos)}};
  }
  return j;
}

nlohmann::ordered_json LayoutJson(const Layout& l) {
  Json j = {{"objects", Json::array()}, {"fixtures", Json::array()}};
  for (const auto& o : Objects(l)) j["objects"].push_back(ThingJson(o));
  for (const auto& f : Fixtures(l)) j["fixtures"].push_back(ThingJson(f));
  return j;
}

namespace {

Json ScriptLine(int episode, int task_index, const AtomicTask& task, const Plan& plan, double noise, int draws) {
  Json phases = Json::array();
  Vec3 at = plan.start;
  double gripper = 1.0;  // every episode starts open
  int from = 0;
  const char* words[3][2] = {{"forward", "backward"}, {"left", "right"}, {"up", "down"}};
  for (const auto& p : plan.phases) {
    Json motion = Json::array();
    for (int k = 0; k < 3; ++k) {
      double d = p.target[k] - at[k];
      if (std::abs(d) > kMotionThreshold) motion.push_back(d > 0 ? words[k][0] : words[k][1]);
    }
    const char* g = p.gripper == gripper ? "none" : (p.gripper < 0.5 ? "close" : "open");
    phases.push_back({{"name", p.name},
                      {"from", from},
                      {"to", from + p.frames},
                      {"motion", motion},
                      {"gripper", g},
                      {"label", p.label},
                      {"target", Pos(p.target)}});
    from += p.frames;
    at = p.target;
    gripper = p.gripper;
  }
  Json j;
  j["episode_index"] = episode;
  j["task"] = task.text;
  j["task_index"] = task_index;
  j["length"] = plan.frames();
  j["phases"] = phases;
  if (draws > 0) {
    j["noise"] = noise;
    j["noise_draws"] = draws;
  }
  return j;
}

Json Feature(const char* dtype, int dim, std::optional<std::vector<std::string>> names) {
  Json f;
  f["dtype"] = dtype;
  f["shape"] = Json::array({dim});
  f["names"] = names ? Json(*names) : Json(nullptr);
  return f;
}


struct EpisodeRow {
  int index = 0;
  int task_index = 0;
  int64_t length = 0;
  int64_t from_index = 0;
  double from_ts = 0;
  double to_ts = 0;
};

// --- output directory ---
Result<fs::path> PrepareRoot(const SampleOptions& o) {
  std::error_code ec;
  fs::path root = fs::absolute(o.out, ec);
  if (ec) return Status::InvalidArgument(o.out + ": bad path: " + ec.message());
  if (fs::exists(root / "meta" / "info.json")) {
    if (!o.force) {
      return Status::InvalidArgument(root.string() + " already holds a dataset (meta/info.json); pass --force to replace it");
    }
    for (const char* sub : {"meta", "data", "videos", "extras"}) {
      fs::remove_all(root / sub, ec);
      if (ec) return Status::Io((root / sub).string() + ": cannot remove: " + ec.message());
    }
  }
  for (const char* sub : {"meta/episodes/chunk-000", "data/chunk-000"}) DEMIAN_RETURN_IF_ERROR(MakeDirs(root / sub));
  return root;
}

// The tasks episodes cycle through: the options' names in order, or every atomic task.
Result<std::vector<int>> SelectTasks(const TaskSuite& suite, const std::vector<std::string>& names) {
  std::vector<int> out;
  for (const auto& n : names) {
    int k = suite.FindAtomic(n);
    if (k < 0) return Status::InvalidArgument("--tasks: '" + n + "' is not an atomic task of " + suite.path);
    out.push_back(k);
  }
  if (out.empty())
    for (size_t k = 0; k < suite.atomic.size(); ++k) out.push_back(static_cast<int>(k));
  return out;
}

// --- rendering and recording the episodes: mp4 per camera, frame rows in DuckDB, stats ---
class Recorder {
 public:
  static Result<Recorder> Open(const fs::path& root, const SampleOptions& o) {
    Recorder r;
    r.fps_ = o.fps;
    for (const auto& cam : kCameras) {
      fs::path dir = root / "videos" / cam.feature_key / "chunk-000";
      DEMIAN_RETURN_IF_ERROR(MakeDirs(dir));
      DEMIAN_ASSIGN_OR_RETURN(auto w, video::Mp4Writer::Open((dir / "file-000.mp4").string(), o.width, o.height, o.fps));
      r.writers_.push_back(std::move(w));
    }
    r.image_stats_.resize(std::size(kCameras));
    DEMIAN_ASSIGN_OR_RETURN(auto db, sql::Connection::Open(":memory:"));
    r.db_ = std::make_unique<sql::Connection>(std::move(db));
    DEMIAN_RETURN_IF_ERROR(r.db_->Execute(
        "CREATE TABLE frames (a0 FLOAT, a1 FLOAT, a2 FLOAT, a3 FLOAT, s0 FLOAT, s1 FLOAT, s2 FLOAT, s3 FLOAT, "
        "timestamp FLOAT, frame_index BIGINT, episode_index BIGINT, \"index\" BIGINT, task_index BIGINT)"));
    DEMIAN_ASSIGN_OR_RETURN(auto insert, r.db_->Prepare(
        "INSERT INTO frames VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13)"));
    r.insert_ = std::make_unique<sql::Prepared>(std::move(insert));
    return r;
  }

  // Simulates and records episode `e` (the task at suite index `task_index`).
  Status Episode(int e, int task_index, const Layout& layout, const Plan& plan, Simulator& sim, Renderer& renderer,
                 const std::vector<Vec3>* perturbation) {
    EpisodeRow row;
    row.index = e;
    row.task_index = task_index;
    row.from_index = global_;
    row.from_ts = static_cast<double>(global_) / fps_;
    DEMIAN_RETURN_IF_ERROR(sim.Run(layout, plan, fps_, [&](const FrameRecord& r, mjData* data) -> Status {
      for (size_t c = 0; c < std::size(kCameras); ++c) {
        DEMIAN_ASSIGN_OR_RETURN(Image im, renderer.Render(data, kCameras[c].mjcf_name));
        image_stats_[c].Add(im);
        DEMIAN_RETURN_IF_ERROR(writers_[c].Write(im));
      }
      return Row(r, e, task_index);
    }, perturbation));
    row.length = global_ - row.from_index;
    row.to_ts = static_cast<double>(global_) / fps_;
    episodes_.push_back(row);
    return Status::Ok();
  }

  // Closes the videos; returns the codec name.
  Result<std::string> CloseVideos() {
    std::string codec;
    for (auto& w : writers_) {
      codec = w.codec_name();
      DEMIAN_RETURN_IF_ERROR(w.Close());
    }
    return codec;
  }

  sql::Connection& db() { return *db_; }
  const std::vector<EpisodeRow>& episodes() const { return episodes_; }
  int64_t frames() const { return global_; }

  Json Stats() {
    Json stats;
    stats["action"] = action_stats_.ToJson();
    stats["observation.state"] = state_stats_.ToJson();
    stats["timestamp"] = ts_stats_.ToJson();
    stats["frame_index"] = frame_stats_.ToJson();
    stats["episode_index"] = episode_stats_.ToJson();
    stats["index"] = index_stats_.ToJson();
    stats["task_index"] = task_stats_.ToJson();
    for (size_t c = 0; c < std::size(kCameras); ++c) stats[kCameras[c].feature_key] = image_stats_[c].ToJson();
    return stats;
  }

 private:
  Status Row(const FrameRecord& r, int e, int task_index) {
    // Values are stored as float32; stats are computed from the stored values.
    float action[4] = {static_cast<float>(r.target[0]), static_cast<float>(r.target[1]),
                       static_cast<float>(r.target[2]), static_cast<float>(r.command)};
    float state[4] = {static_cast<float>(r.eef[0]), static_cast<float>(r.eef[1]), static_cast<float>(r.eef[2]),
                      static_cast<float>(r.opening)};
    float ts = static_cast<float>(r.frame) / static_cast<float>(fps_);
    sql::Prepared& insert = *insert_;
    for (int k = 0; k < 4; ++k) {
      DEMIAN_RETURN_IF_ERROR(insert.BindDouble(1 + k, action[k]));
      DEMIAN_RETURN_IF_ERROR(insert.BindDouble(5 + k, state[k]));
      action_stats_.Add(k, action[k]);
      state_stats_.Add(k, state[k]);
    }
    DEMIAN_RETURN_IF_ERROR(insert.BindDouble(9, ts));
    DEMIAN_RETURN_IF_ERROR(insert.BindInt(10, r.frame));
    DEMIAN_RETURN_IF_ERROR(insert.BindInt(11, e));
    DEMIAN_RETURN_IF_ERROR(insert.BindInt(12, global_));
    DEMIAN_RETURN_IF_ERROR(insert.BindInt(13, task_index));
    DEMIAN_RETURN_IF_ERROR(insert.Execute());
    ts_stats_.Add(0, ts);
    frame_stats_.Add(0, r.frame);
    episode_stats_.Add(0, e);
    index_stats_.Add(0, static_cast<double>(global_));
    task_stats_.Add(0, task_index);
    ++global_;
    return Status::Ok();
  }

  int fps_ = 20;
  std::vector<video::Mp4Writer> writers_;
  std::vector<ImageStats> image_stats_;
  std::unique_ptr<sql::Connection> db_;
  std::unique_ptr<sql::Prepared> insert_;
  NumericStats state_stats_{4}, action_stats_{4}, ts_stats_{1}, frame_stats_{1}, episode_stats_{1}, index_stats_{1},
      task_stats_{1};
  std::vector<EpisodeRow> episodes_;
  int64_t global_ = 0;
};

// --- parquet through DuckDB ---
Status WriteParquet(Recorder& rec, const fs::path& root, const TaskSuite& suite, const std::vector<bool>& task_used) {
  sql::Connection& db = rec.db();
  const fs::path data_file = root / "data/chunk-000/file-000.parquet";
  DEMIAN_RETURN_IF_ERROR(db.Execute(
      "COPY (SELECT [a0, a1, a2, a3]::FLOAT[] AS action, [s0, s1, s2, s3]::FLOAT[] AS \"observation.state\", "
      "timestamp, frame_index, episode_index, \"index\", task_index FROM frames ORDER BY \"index\") TO " +
      sql::Quote(data_file.string()) + " (FORMAT parquet)"));

  // Task indices are suite indices, so the list holds only tasks that some episode uses.
  std::string task_values;
  for (size_t t = 0; t < suite.atomic.size(); ++t) {
    if (!task_used[t]) continue;
    task_values += fmt::format("{}({}::BIGINT, {})", task_values.empty() ? "" : ", ", t, sql::Quote(suite.atomic[t].text));
  }
  DEMIAN_RETURN_IF_ERROR(db.Execute("COPY (SELECT * FROM (VALUES " + task_values +
                                    ") AS t(task_index, task) ORDER BY task_index) TO " +
                                    sql::Quote((root / "meta/tasks.parquet").string()) + " (FORMAT parquet)"));

  std::string cols =
      "episode_index BIGINT, tasks VARCHAR[], length BIGINT, dataset_from_index BIGINT, dataset_to_index BIGINT, "
      "\"data/chunk_index\" BIGINT, \"data/file_index\" BIGINT";
  for (const auto& cam : kCameras) {
    std::string k = std::string("videos/") + cam.feature_key;
    cols += ", " + sql::QuoteIdent(k + "/chunk_index") + " BIGINT, " + sql::QuoteIdent(k + "/file_index") +
            " BIGINT, " + sql::QuoteIdent(k + "/from_timestamp") + " DOUBLE, " +
            sql::QuoteIdent(k + "/to_timestamp") + " DOUBLE";
  }
  cols += ", \"meta/episodes/chunk_index\" BIGINT, \"meta/episodes/file_index\" BIGINT";
  DEMIAN_RETURN_IF_ERROR(db.Execute("CREATE TABLE episodes (" + cols + ")"));
  for (const auto& ep : rec.episodes()) {
    std::string v = fmt::format("{}, [{}], {}, {}, {}, 0, 0", ep.index, sql::Quote(suite.atomic[ep.task_index].text),
                                ep.length, ep.from_index, ep.from_index + ep.length);
    for (size_t c = 0; c < std::size(kCameras); ++c) {
      v += fmt::format(", 0, 0, {:.17g}, {:.17g}", ep.from_ts, ep.to_ts);
    }
    v += ", 0, 0";
    DEMIAN_RETURN_IF_ERROR(db.Execute("INSERT INTO episodes VALUES (" + v + ")"));
  }
  return db.Execute("COPY (SELECT * FROM episodes ORDER BY episode_index) TO " +
                    sql::Quote((root / "meta/episodes/chunk-000/file-000.parquet").string()) + " (FORMAT parquet)");
}

// --- JSON metadata; info.json last, so a dataset with info.json is complete ---
Status WriteInfo(const fs::path& root, const SampleOptions& o, const std::string& codec, int64_t frames,
                 size_t tasks) {
  Json features;
  features["action"] = Feature("float32", 4, std::vector<std::string>{"target.x", "target.y", "target.z", "gripper.command"});
  features["observation.state"] =
      Feature("float32", 4, std::vector<std::string>{"eef.x", "eef.y", "eef.z", "gripper.opening"});
  features["timestamp"] = Feature("float32", 1, std::nullopt);
  features["frame_index"] = Feature("int64", 1, std::nullopt);
  features["episode_index"] = Feature("int64", 1, std::nullopt);
  features["index"] = Feature("int64", 1, std::nullopt);
  features["task_index"] = Feature("int64", 1, std::nullopt);
  for (const auto& cam : kCameras) {
    Json f;
    f["dtype"] = "video";
    f["shape"] = Json::array({o.height, o.width, 3});
    f["names"] = Json::array({"height", "width", "channels"});
    f["info"] = {{"video.height", o.height}, {"video.width", o.width}, {"video.codec", codec},
                 {"video.pix_fmt", "yuv420p"}, {"video.is_depth_map", false}, {"video.fps", o.fps},
                 {"video.channels", 3}, {"has_audio", false}};
    features[cam.feature_key] = f;
  }
  Json info;
  info["codebase_version"] = "v3.0";
  info["robot_type"] = kRobotType;
  info["total_episodes"] = o.episodes;
  info["total_frames"] = frames;
  info["total_tasks"] = tasks;
  info["chunks_size"] = 1000;
  info["data_files_size_in_mb"] = 100;
  info["video_files_size_in_mb"] = 200;
  info["fps"] = o.fps;
  info["splits"] = {{"train", fmt::format("0:{}", o.episodes)}};
  info["data_path"] = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
  info["video_path"] = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
  info["features"] = features;
  return WriteText(root / "meta/info.json", info.dump(4) + "\n");
}

}  // namespace

Result<SampleSummary> WriteSampleDataset(const SampleOptions& o) {
  DEMIAN_RETURN_IF_ERROR(Validate(o));
  DEMIAN_ASSIGN_OR_RETURN(TaskSuite suite, LoadTaskSuite(o.suite));
  DEMIAN_ASSIGN_OR_RETURN(std::vector<int> cycle, SelectTasks(suite, o.tasks));
  DEMIAN_ASSIGN_OR_RETURN(fs::path root, PrepareRoot(o));
  DEMIAN_ASSIGN_OR_RETURN(Simulator sim, Simulator::Create(o.width, o.height));
  DEMIAN_ASSIGN_OR_RETURN(Renderer renderer, Renderer::Create(sim.model(), o.width, o.height));
  DEMIAN_ASSIGN_OR_RETURN(Recorder rec, Recorder::Open(root, o));

  std::vector<bool> task_used(suite.atomic.size(), false);
  std::string script;
  for (int e = 0; e < o.episodes; ++e) {
    const int t = cycle[static_cast<size_t>(e) % cycle.size()];
    const AtomicTask& task = suite.atomic[t];
    task_used[t] = true;
    LayoutNeeds needs = NeedsOf({&task});
    needs.rows = BalancedRows(o.seed, t, e / static_cast<int>(cycle.size()));
    const Layout layout = MakeLayout(o.seed, e, needs);
    const Plan plan = MakePlan(task.goal, layout, layout.home, 1.0, o.fps);
    std::vector<Vec3> perturbation;
    int draws = 0;
    double noise = 0;
    if (o.noise > 0) {
      // A dry run (physics only) per draw: keep the first perturbation whose run succeeds.
      const auto ignore = [](const FrameRecord&, mjData*) { return Status::Ok(); };
      for (draws = 1; draws <= 8; ++draws) {
        perturbation = Perturbation(o.seed, e, draws - 1, plan.frames(), o.fps, o.noise);
        DEMIAN_RETURN_IF_ERROR(sim.Run(layout, plan, o.fps, ignore, &perturbation));
        if (Succeeded(task, sim.World())) break;
      }
      if (draws > 8) {
        draws = 8;
        perturbation.clear();
        spdlog::warn("sample: episode {}: every perturbed run failed; recorded without noise", e);
      } else {
        noise = o.noise;
      }
    }
    DEMIAN_RETURN_IF_ERROR(rec.Episode(e, t, layout, plan, sim, renderer, perturbation.empty() ? nullptr : &perturbation));
    fs::path extras = root / "extras" / fmt::format("episode_{:06d}", e);
    DEMIAN_RETURN_IF_ERROR(MakeDirs(extras));
    DEMIAN_RETURN_IF_ERROR(WriteText(extras / "ep_meta.json", EpisodeMetaJson(e, t, task, layout).dump(2) + "\n"));
    script += ScriptLine(e, t, task, plan, noise, draws).dump() + "\n";
    spdlog::info("sample: episode {}/{} \"{}\": {} frames", e + 1, o.episodes, task.text, rec.episodes().back().length);
  }
  DEMIAN_ASSIGN_OR_RETURN(std::string codec, rec.CloseVideos());
  DEMIAN_RETURN_IF_ERROR(WriteParquet(rec, root, suite, task_used));

  std::vector<std::string> task_texts;
  for (size_t t = 0; t < suite.atomic.size(); ++t)
    if (task_used[t]) task_texts.push_back(suite.atomic[t].text);
  DEMIAN_RETURN_IF_ERROR(WriteText(root / "meta/demian_script.jsonl", script));
  DEMIAN_RETURN_IF_ERROR(WriteText(root / "meta/stats.json", rec.Stats().dump(4) + "\n"));
  DEMIAN_RETURN_IF_ERROR(WriteInfo(root, o, codec, rec.frames(), task_texts.size()));

  SampleSummary summary;
  summary.root = root.string();
  summary.episodes = o.episodes;
  summary.frames = rec.frames();
  summary.tasks = task_texts;
  for (const auto& cam : kCameras) summary.cameras.push_back(cam.feature_key);
  summary.codec = codec;
  return summary;
}

}  // namespace demian::sample
