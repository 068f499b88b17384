#include "instruct/mix.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/file.h"
#include "dataset/dataset.h"
#include "instruct/corpus.h"
#include "results/results.h"
#include "sql/duck.h"

namespace demian::instruct {

namespace fs = std::filesystem;
using sql::Quote;
using sql::QuoteIdent;

namespace {

struct Range {
  int64_t episode, from, to, task_index;
};

// Columns of a parquet file with DuckDB's type names, in file order.
Result<std::vector<std::pair<std::string, std::string>>> Columns(sql::Connection& con, const std::string& file) {
  auto t = con.Query("SELECT column_name, column_type FROM (DESCRIBE SELECT * FROM read_parquet(" + Quote(file) + "))");
  if (!t.ok()) return t.status().WithContext(file);
  std::vector<std::pair<std::string, std::string>> cols;
  for (size_t r = 0; r < t->rows(); ++r) cols.emplace_back(t->String(0, r), t->String(1, r));
  return cols;
}

std::vector<fs::path> ParquetFiles(const fs::path& dir) {
  std::vector<fs::path> files;
  std::error_code ec;
  if (!fs::exists(dir, ec)) return files;
  for (auto it = fs::recursive_directory_iterator(dir); it != fs::recursive_directory_iterator(); ++it)
    if (it->is_regular_file() && it->path().extension() == ".parquet") files.push_back(it->path());
  std::sort(files.begin(), files.end());
  return files;
}

Status CopyTree(const fs::path& src, const fs::path& out) {
  std::error_code ec;
  fs::copy(src, out, fs::copy_options::recursive, ec);
  if (ec) return Status::Io("copying " + src.string() + ": " + ec.message());
  return Status::Ok();
}

// The prompt of every frame range, and the prompt table.
struct PromptPlan {
  std::vector<Range> ranges;
  std::vector<std::string> prompts;                             // task_index -> prompt
  std::map<int64_t, std::vector<std::string>> episode_tasks;    // episode -> its prompts
};

// Prompts per frame range; every listed episode is covered end to end. A segment's condition is
// drawn uniformly (or is options.condition); a missing caption falls back to the baseline.
PromptPlan PlanPrompts(const dataset::Dataset& ds, const std::vector<CorpusEpisode>& corpus, const MixOptions& o,
                       MixSummary& sum) {
  PromptPlan plan;
  auto& [ranges, prompts, episode_tasks] = plan;
  std::map<int64_t, const CorpusEpisode*> by_episode;
  for (const auto& e : corpus) by_episode[e.episode] = &e;
  std::map<std::string, int64_t> prompt_index;
  auto index_of = [&](const std::string& p) {
    auto [it, inserted] = prompt_index.emplace(p, static_cast<int64_t>(prompts.size()));
    if (inserted) prompts.push_back(p);
    return it->second;
  };
  std::mt19937_64 rng(o.seed);
  for (const auto& ep : ds.episodes()) {
    auto& tasks = episode_tasks[ep.index];
    auto use = [&](int64_t from, int64_t to, const std::string& prompt) {
      if (from >= to) return;
      int64_t ti = index_of(prompt);
      ranges.push_back({ep.index, from, to, ti});
      if (std::find(tasks.begin(), tasks.end(), prompt) == tasks.end()) tasks.push_back(prompt);
    };
    auto it = by_episode.find(ep.index);
    int64_t at = 0;
    if (it != by_episode.end()) {
      for (const auto& seg : it->second->segments) {
        use(at, std::min(seg.from, ep.length), ep.task);
        // Uniform over five from the top bits (no modulo bias worth the name, same everywhere).
        int c = static_cast<int>(((rng() >> 32) * 5) >> 32);
        std::string cond = o.condition.empty() ? std::string(results::kTrainingConditions[c]) : o.condition;
        std::string prompt = ep.task;
        if (cond != "baseline") {
          auto cap = seg.captions.find(cond);
          if (cap == seg.captions.end()) {
            ++sum.fallbacks;
            cond = "baseline";
          } else {
            prompt = ep.task + " " + cap->second;
          }
        }
        sum.conditions[cond]++;
        sum.segments++;
        use(std::max(at, seg.from), std::min(seg.to, ep.length), prompt);
        at = std::max(at, std::min(seg.to, ep.length));
      }
    }
    use(at, ep.length, ep.task);
  }
  return plan;
}

// The output skeleton: meta/ and extras/ copied, videos linked file by file.
Status CopySkeleton(const fs::path& src, const fs::path& out) {
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) return Status::Io("cannot create " + out.string() + ": " + ec.message());
  DEMIAN_RETURN_IF_ERROR(CopyTree(src / "meta", out / "meta"));
  if (fs::exists(src / "extras", ec)) {
    DEMIAN_RETURN_IF_ERROR(CopyTree(src / "extras", out / "extras"));
  }
  if (fs::exists(src / "videos", ec)) {
    for (auto it = fs::recursive_directory_iterator(src / "videos"); it != fs::recursive_directory_iterator(); ++it) {
      fs::path rel = fs::relative(it->path(), src);
      if (it->is_directory()) fs::create_directories(out / rel, ec);
      else fs::create_symlink(fs::absolute(it->path()), out / rel, ec);
      if (ec) return Status::Io("linking " + it->path().string() + ": " + ec.message());
    }
  }
  return Status::Ok();
}

Status LoadRanges(sql::Connection& con, const std::vector<Range>& ranges) {
  DEMIAN_RETURN_IF_ERROR(con.Execute("CREATE TEMP TABLE ranges(episode_index BIGINT, from_frame BIGINT, "
                                     "to_frame BIGINT, task_index BIGINT)"));
  for (size_t i = 0; i < ranges.size(); i += 1000) {
    std::string sql = "INSERT INTO ranges VALUES ";
    for (size_t j = i; j < std::min(ranges.size(), i + 1000); ++j) {
      const auto& r = ranges[j];
      sql += (j > i ? ",(" : "(") + std::to_string(r.episode) + "," + std::to_string(r.from) + "," +
             std::to_string(r.to) + "," + std::to_string(r.task_index) + ")";
    }
    DEMIAN_RETURN_IF_ERROR(con.Execute(sql));
  }
  return Status::Ok();
}

// meta/tasks.parquet, keeping the source's text column name and pandas metadata.
Status WriteTasks(sql::Connection& con, const fs::path& src, const fs::path& out, const std::vector<std::string>& prompts) {
  std::error_code ec;
  const std::string src_tasks = (src / "meta" / "tasks.parquet").string();
  std::string text_col = "task", kv;
  if (fs::exists(src_tasks, ec)) {
    DEMIAN_ASSIGN_OR_RETURN(auto cols, Columns(con, src_tasks));
    for (const auto& [n, t] : cols)
      if (n == "__index_level_0__") text_col = n;
    auto meta = con.Query("SELECT decode(value) FROM parquet_kv_metadata(" + Quote(src_tasks) +
                          ") WHERE decode(key) = 'pandas'");
    if (meta.ok() && meta->rows() == 1 && !meta->IsNull(0, 0)) kv = meta->String(0, 0);
  }
  DEMIAN_RETURN_IF_ERROR(con.Execute("CREATE TEMP TABLE new_tasks(task_index BIGINT, task VARCHAR)"));
  for (size_t i = 0; i < prompts.size(); ++i)
    DEMIAN_RETURN_IF_ERROR(
        con.Execute("INSERT INTO new_tasks VALUES (" + std::to_string(i) + ", " + Quote(prompts[i]) + ")"));
  const std::string out_tasks = (out / "meta" / "tasks.parquet").string();
  Status st = con.Execute("COPY (SELECT task_index, task AS " + QuoteIdent(text_col) +
                          " FROM new_tasks ORDER BY task_index) TO " + Quote(out_tasks) + " (FORMAT parquet" +
                          (kv.empty() ? "" : ", KV_METADATA {pandas: " + Quote(kv) + "}") + ")");
  if (!st.ok()) return st.WithContext("writing " + out_tasks);
  return Status::Ok();
}

// meta/episodes/*: the `tasks` lists.
Status WriteEpisodeTasks(sql::Connection& con, const fs::path& src, const fs::path& out,
                         const std::map<int64_t, std::vector<std::string>>& episode_tasks) {
  DEMIAN_RETURN_IF_ERROR(con.Execute("CREATE TEMP TABLE ep_tasks(episode_index BIGINT, tasks VARCHAR[])"));
  for (const auto& [ep, tasks] : episode_tasks) {
    std::string list = "[";
    for (size_t i = 0; i < tasks.size(); ++i) list += (i ? ", " : "") + Quote(tasks[i]);
    DEMIAN_RETURN_IF_ERROR(con.Execute("INSERT INTO ep_tasks VALUES (" + std::to_string(ep) + ", " + list +
                                       "]::VARCHAR[])"));
  }
  for (const auto& f : ParquetFiles(src / "meta" / "episodes")) {
    fs::path target = out / fs::relative(f, src);
    DEMIAN_ASSIGN_OR_RETURN(auto cols, Columns(con, f.string()));
    std::string select;
    for (const auto& [n, t] : cols) {
      select += select.empty() ? "" : ", ";
      if (n == "tasks") select += "CAST(COALESCE(m.tasks, e.tasks) AS " + t + ") AS tasks";
      else select += "e." + QuoteIdent(n);
    }
    Status s = con.Execute("COPY (SELECT " + select + " FROM read_parquet(" + Quote(f.string()) +
                           ") e LEFT JOIN ep_tasks m ON m.episode_index = e.episode_index ORDER BY e.episode_index) TO " +
                           Quote(target.string()) + " (FORMAT parquet)");
    if (!s.ok()) return s.WithContext("writing " + target.string());
  }
  return Status::Ok();
}

// Data files: only task_index changes.
Status WriteDataFiles(sql::Connection& con, const fs::path& src, const fs::path& out, MixSummary& sum) {
  std::error_code ec;
  for (const auto& f : ParquetFiles(src / "data")) {
    fs::path target = out / fs::relative(f, src);
    fs::create_directories(target.parent_path(), ec);
    DEMIAN_ASSIGN_OR_RETURN(auto cols, Columns(con, f.string()));
    bool has_frame = false, has_task = false;
    std::string select;
    for (const auto& [n, t] : cols) {
      if (n == "frame_index") has_frame = true;
      select += select.empty() ? "" : ", ";
      if (n == "task_index") {
        has_task = true;
        select += "CAST(r.task_index AS " + t + ") AS task_index";
      } else {
        select += "d." + QuoteIdent(n);
      }
    }
    if (!has_task) return Status::Corrupt(f.string() + ": data file has no task_index column");
    std::string frame = has_frame ? "frame_index"
                                  : "(\"index\" - min(\"index\") OVER (PARTITION BY episode_index))";
    Status s = con.Execute("COPY (SELECT " + select + " FROM (SELECT *, " + frame + " AS __frame FROM read_parquet(" +
                           Quote(f.string()) + ")) d LEFT JOIN ranges r ON r.episode_index = d.episode_index AND "
                           "d.__frame >= r.from_frame AND d.__frame < r.to_frame ORDER BY d.\"index\") TO " +
                           Quote(target.string()) + " (FORMAT parquet)");
    if (!s.ok()) return s.WithContext("writing " + target.string());
    DEMIAN_ASSIGN_OR_RETURN(auto nulls, con.Query("SELECT count(*) FROM read_parquet(" + Quote(target.string()) +
                                                  ") WHERE task_index IS NULL"));
    if (nulls.Int(0, 0) > 0)
      return Status::Corrupt(f.string() + ": " + std::to_string(nulls.Int(0, 0)) +
                             " frames lie outside every episode's length in the metadata");
    sum.data_files++;
  }
  return Status::Ok();
}

// meta/info.json: total_tasks.
Status WriteTotalTasks(const fs::path& out, size_t total_tasks) {
  const fs::path info_path = out / "meta" / "info.json";
  std::ifstream in(info_path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  nlohmann::json j = nlohmann::json::parse(ss.str(), nullptr, false);
  if (j.is_discarded() || !j.is_object()) return Status::Corrupt(info_path.string() + ": not a JSON object");
  j["total_tasks"] = total_tasks;
  return WriteFileAtomically(info_path, j.dump(4) + "\n");
}

}  // namespace

Result<MixSummary> BuildMix(const MixOptions& o) {
  if (o.out.empty()) return Status::InvalidArgument("--out is required");
  if (!o.condition.empty() && !results::IsTrainingCondition(o.condition))
    return Status::InvalidArgument("--condition must be baseline, physical_motion, scene_composition, arm_pose or "
                                   "reasoning (got '" + o.condition + "')");
  std::string root = o.dataset;
  if (root.empty()) {
    DEMIAN_ASSIGN_OR_RETURN(root, StoreDatasetRoot(o.store));
  }
  DEMIAN_ASSIGN_OR_RETURN(auto ds, dataset::Dataset::Open(root));
  const auto& info = ds->info();
  if (info.format != dataset::Format::kLeRobot || info.codebase_version != "v3.0")
    return Status::InvalidArgument(root + ": demian mix writes LeRobot v3.0 and needs a v3.0 source (found " +
                                   (info.codebase_version.empty() ? std::string(dataset::FormatName(info.format))
                                                                  : info.codebase_version) + ")");
  DEMIAN_ASSIGN_OR_RETURN(auto corpus, LoadCorpus(o.store, *ds));
  fs::path src = info.root, out = o.out;
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_empty(out, ec))
    return Status::InvalidArgument("output directory exists and is not empty: " + out.string());
  if (fs::exists(out, ec) && fs::equivalent(src, out, ec))
    return Status::InvalidArgument("output must differ from the source dataset");

  MixSummary sum;
  PromptPlan plan = PlanPrompts(*ds, corpus, o, sum);
  DEMIAN_RETURN_IF_ERROR(CopySkeleton(src, out));
  DEMIAN_ASSIGN_OR_RETURN(auto con, sql::Connection::Open(":memory:"));
  DEMIAN_RETURN_IF_ERROR(LoadRanges(con, plan.ranges));
  DEMIAN_RETURN_IF_ERROR(WriteTasks(con, src, out, plan.prompts));
  DEMIAN_RETURN_IF_ERROR(WriteEpisodeTasks(con, src, out, plan.episode_tasks));
  DEMIAN_RETURN_IF_ERROR(WriteDataFiles(con, src, out, sum));
  DEMIAN_RETURN_IF_ERROR(WriteTotalTasks(out, plan.prompts.size()));
  sum.tasks = static_cast<int64_t>(plan.prompts.size());
  return sum;
}

}  // namespace demian::instruct
