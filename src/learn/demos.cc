#include "learn/demos.h"

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <map>
#include <mutex>
#include <thread>

#include <spdlog/spdlog.h>

#include "dataset/dataset.h"
#include "sql/duck.h"
#include "video/frames.h"

namespace demian::learn {

namespace fs = std::filesystem;

namespace {

// task_index -> text from meta/tasks.parquet (v3.0) or meta/tasks.jsonl (v2.x).
Result<std::map<int64_t, std::string>> TaskTexts(const std::string& root, bool v3) {
  std::map<int64_t, std::string> out;
  DEMIAN_ASSIGN_OR_RETURN(auto con, sql::Connection::Open(":memory:"));
  std::string path = (fs::path(root) / (v3 ? "meta/tasks.parquet" : "meta/tasks.jsonl")).string();
  std::error_code ec;
  if (!fs::exists(path, ec)) return Status::NotFound(path + ": the prompt table is missing");
  std::string query;
  if (v3) {
    auto cols = con.Query("SELECT column_name FROM (DESCRIBE SELECT * FROM read_parquet(" + sql::Quote(path) + "))");
    if (!cols.ok()) return cols.status().WithContext(path);
    std::string text;
    for (size_t r = 0; r < cols->rows(); ++r) {
      const std::string& n = cols->String(0, r);
      if (n == "task" || (n == "__index_level_0__" && text.empty())) text = n;
    }
    if (text.empty()) return Status::Corrupt(path + ": no task text column (task or __index_level_0__)");
    query = "SELECT CAST(task_index AS BIGINT), CAST(" + sql::QuoteIdent(text) + " AS VARCHAR) FROM read_parquet(" +
            sql::Quote(path) + ")";
  } else {
    query = "SELECT task_index, task FROM read_json(" + sql::Quote(path) +
            ", format = 'newline_delimited', columns = {task_index: 'BIGINT', task: 'VARCHAR'})";
  }
  auto t = con.Query(query);
  if (!t.ok()) return t.status().WithContext(path);
  for (size_t r = 0; r < t->rows(); ++r)
    if (!t->IsNull(0, r)) out[t->Int(0, r)] = t->IsNull(1, r) ? "" : t->String(1, r);
  return out;
}

// The episode's task text: ep_meta "lang", else the shortest prompt every other one starts with.
std::string EpisodeTask(const dataset::Dataset& ds, int64_t episode, const std::vector<std::string>& prompts) {
  auto meta = ds.Metadata(episode);
  if (meta.ok() && meta->has_value() && (*meta)->raw.is_object() && (*meta)->raw.contains("lang") &&
      (*meta)->raw["lang"].is_string())
    return (*meta)->raw["lang"].get<std::string>();
  if (prompts.empty()) return "";
  std::string best = *std::min_element(prompts.begin(), prompts.end(),
                                       [](const auto& a, const auto& b) { return a.size() < b.size(); });
  for (const auto& p : prompts)
    if (p.compare(0, best.size(), best) != 0) return "";
  return best;
}

struct Loaded {
  int64_t length = 0;
  std::vector<uint8_t> images;  // length x cameras x S x S x 3
  std::vector<float> state, action;
  std::vector<int64_t> task_index;
  Status status;
};

}  // namespace

Image DownscaleImage(const demian::Image& in, int size) {
  Image out;
  out.width = out.height = size;
  out.rgb.assign(static_cast<size_t>(size) * size * 3, 0);
  if (in.width <= 0 || in.height <= 0 || in.rgb.size() < static_cast<size_t>(in.width) * in.height * 3) return out;
  for (int y = 0; y < size; ++y) {
    int y0 = static_cast<int>(static_cast<int64_t>(y) * in.height / size);
    int y1 = std::max(y0 + 1, static_cast<int>(static_cast<int64_t>(y + 1) * in.height / size));
    for (int x = 0; x < size; ++x) {
      int x0 = static_cast<int>(static_cast<int64_t>(x) * in.width / size);
      int x1 = std::max(x0 + 1, static_cast<int>(static_cast<int64_t>(x + 1) * in.width / size));
      uint32_t sum[3] = {0, 0, 0};
      for (int yy = y0; yy < y1; ++yy)
        for (int xx = x0; xx < x1; ++xx) {
          const uint8_t* p = in.pixel(xx, yy);
          sum[0] += p[0], sum[1] += p[1], sum[2] += p[2];
        }
      uint32_t n = static_cast<uint32_t>((y1 - y0) * (x1 - x0));
      uint8_t* o = out.rgb.data() + (static_cast<size_t>(y) * size + x) * 3;
      for (int c = 0; c < 3; ++c) o[c] = static_cast<uint8_t>((sum[c] + n / 2) / n);
    }
  }
  return out;
}

std::vector<std::string> CameraObservationKeys(const std::vector<std::string>& cameras) {
  std::vector<std::string> keys;
  int others = 0;
  bool wrist_used = false;
  for (const auto& c : cameras) {
    std::string lower = c;
    std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char ch) { return std::tolower(ch); });
    if (!wrist_used && lower.find("wrist") != std::string::npos) {
      keys.push_back("observation/wrist_image");
      wrist_used = true;
    } else {
      ++others;
      keys.push_back(others == 1 ? "observation/image" : "observation/image_" + std::to_string(others));
    }
  }
  return keys;
}

Result<Demos> LoadDemos(const std::string& root, const DemoOptions& o) {
  if (o.image_size < 8 || o.image_size > 512)
    return Status::InvalidArgument("image size must be in [8, 512] (got " + std::to_string(o.image_size) + ")");
  DEMIAN_ASSIGN_OR_RETURN(auto ds, dataset::Dataset::Open(root));
  const auto& info = ds->info();
  if (info.format != dataset::Format::kLeRobot)
    return Status::InvalidArgument(root + ": training reads LeRobot datasets (demian mix / demian sample write one)");
  Demos d;
  d.image_size = o.image_size;
  d.fps = info.fps;
  d.state_names = info.state_names;
  d.action_names = info.action_names;
  for (const auto& c : info.cameras)
    if (c.present) d.cameras.push_back(c.key);
  if (d.cameras.empty()) return Status::InvalidArgument(root + ": no camera with video files");
  DEMIAN_ASSIGN_OR_RETURN(auto texts, TaskTexts(info.root, info.codebase_version == "v3.0"));

  std::vector<const dataset::Episode*> episodes;
  for (const auto& e : ds->episodes()) {
    if (o.max_episodes > 0 && static_cast<int>(episodes.size()) >= o.max_episodes) break;
    if (e.length > 0) episodes.push_back(&e);
  }
  if (episodes.empty()) return Status::InvalidArgument(root + ": no episode with frames");

  const size_t per_image = static_cast<size_t>(o.image_size) * o.image_size * 3;
  std::vector<Loaded> loaded(episodes.size());
  std::atomic<size_t> next{0};
  auto work = [&] {
    for (size_t i = next++; i < episodes.size(); i = next++) {
      Loaded& l = loaded[i];
      const auto& ep = *episodes[i];
      auto fd = ds->ReadFrames(ep.index);
      if (!fd.ok()) {
        l.status = fd.status();
        continue;
      }
      l.length = std::min<int64_t>(fd->frames, ep.length);
      if (fd->state_dim <= 0 || fd->action_dim <= 0) {
        l.status = Status::InvalidArgument(root + ": episode " + std::to_string(ep.index) + " has no state or action");
        continue;
      }
      l.state.resize(static_cast<size_t>(l.length) * fd->state_dim);
      l.action.resize(static_cast<size_t>(l.length) * fd->action_dim);
      for (size_t k = 0; k < l.state.size(); ++k) l.state[k] = static_cast<float>(fd->state[k]);
      for (size_t k = 0; k < l.action.size(); ++k) l.action[k] = static_cast<float>(fd->action[k]);
      l.task_index = fd->task_index;
      l.task_index.resize(static_cast<size_t>(l.length), -1);
      l.images.resize(static_cast<size_t>(l.length) * d.cameras.size() * per_image);
      std::vector<int64_t> all(static_cast<size_t>(l.length));
      for (int64_t f = 0; f < l.length; ++f) all[static_cast<size_t>(f)] = f;
      for (size_t c = 0; c < d.cameras.size() && l.status.ok(); ++c) {
        auto src = ds->Video(ep.index, d.cameras[c]);
        if (!src.ok()) {
          l.status = src.status();
          break;
        }
        auto frames = video::SampleFrames(*src, all);
        if (!frames.ok()) {
          l.status = frames.status();
          break;
        }
        for (int64_t f = 0; f < l.length; ++f) {
          Image small = DownscaleImage((*frames)[static_cast<size_t>(f)], o.image_size);
          std::copy(small.rgb.begin(), small.rgb.end(),
                    l.images.begin() + (static_cast<size_t>(f) * d.cameras.size() + c) * per_image);
        }
      }
    }
  };
  int threads = std::max(1, std::min<int>(o.threads, static_cast<int>(episodes.size())));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();

  size_t total = 0;
  for (const auto& l : loaded) total += l.images.size();
  d.images.reserve(total);
  std::map<int64_t, int32_t> prompt_id;  // task_index -> prompt id
  std::map<std::string, size_t> task_seen;
  for (size_t i = 0; i < episodes.size(); ++i) {
    Loaded& l = loaded[i];
    if (!l.status.ok()) return l.status;
    const int sd = static_cast<int>(l.state.size() / std::max<int64_t>(1, l.length));
    const int ad = static_cast<int>(l.action.size() / std::max<int64_t>(1, l.length));
    if (d.state_dim == 0) d.state_dim = sd, d.action_dim = ad;
    if (sd != d.state_dim || ad != d.action_dim)
      return Status::Corrupt(root + ": episode " + std::to_string(episodes[i]->index) + " has state/action widths " +
                             std::to_string(sd) + "/" + std::to_string(ad) + ", others " +
                             std::to_string(d.state_dim) + "/" + std::to_string(d.action_dim));
    // This episode's prompts, for its task text.
    std::vector<std::string> ep_prompts;
    for (int64_t ti : l.task_index) {
      auto it = texts.find(ti);
      if (it == texts.end())
        return Status::Corrupt(root + ": episode " + std::to_string(episodes[i]->index) + " has a frame with task_index " +
                               std::to_string(ti) + " that meta/tasks does not list");
      if (std::find(ep_prompts.begin(), ep_prompts.end(), it->second) == ep_prompts.end())
        ep_prompts.push_back(it->second);
    }
    std::string task = EpisodeTask(*ds, episodes[i]->index, ep_prompts);
    if (!task.empty() && task_seen.emplace(task, d.tasks.size()).second) d.tasks.push_back(task);
    d.episode_start.push_back(d.frames);
    d.episode_length.push_back(l.length);
    for (int64_t f = 0; f < l.length; ++f) {
      int64_t ti = l.task_index[static_cast<size_t>(f)];
      auto [it, inserted] = prompt_id.emplace(ti, static_cast<int32_t>(d.prompts.size()));
      if (inserted) {
        d.prompts.push_back(texts[ti]);
        d.prompt_parts.push_back({});
      }
      d.prompt.push_back(it->second);
      d.episode_of.push_back(static_cast<int64_t>(d.episode_start.size() - 1));
    }
    d.frames += l.length;
    d.state.insert(d.state.end(), l.state.begin(), l.state.end());
    d.action.insert(d.action.end(), l.action.begin(), l.action.end());
    d.images.insert(d.images.end(), l.images.begin(), l.images.end());
    std::vector<uint8_t>().swap(l.images);
  }
  for (size_t p = 0; p < d.prompts.size(); ++p) d.prompt_parts[p] = SplitPrompt(d.prompts[p], d.tasks);
  spdlog::info("{}: {} episodes, {} frames, {} cameras at {}x{}, {} prompts over {} tasks", root,
               d.episode_start.size(), d.frames, d.cameras.size(), o.image_size, o.image_size, d.prompts.size(),
               d.tasks.size());
  return d;
}

}  // namespace demian::learn
