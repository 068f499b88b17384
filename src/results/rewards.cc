#include "results/rewards.h"

#include <algorithm>
#include <fstream>
#include <sstream>

namespace demian::results {
namespace {

// Fills the derived fields (oracle, abstain, best fixed, gap) from the per-task rates.
Status Derive(RewardTable& t) {
  t.abstain.clear();
  t.warnings.clear();
  std::map<std::string, std::pair<Ratio, int>> sums;  // aspect -> (sum, tasks)
  Ratio oracle_sum;
  int oracle_tasks = 0;
  for (TaskRewards& task : t.tasks) {
    task.oracle.clear();
    if (task.aspects.empty() && !task.baseline) continue;
    if (!task.baseline) t.warnings.push_back("task " + task.task + " has no baseline row: it can never abstain");
    std::vector<std::string> missing;
    for (auto a : kAspects)
      if (!task.aspects.count(std::string(a))) missing.push_back(std::string(a));
    if (!missing.empty()) {
      std::string m;
      for (auto& x : missing) m += (m.empty() ? "" : ", ") + x;
      t.warnings.push_back("task " + task.task + " is missing " + m);
    }
    // Oracle over the training-time conditions present, in row order so ties list stably.
    bool first = true;
    auto consider = [&](const std::string& name, const Ratio& v) {
      if (first || v > task.oracle_value) {
        task.oracle_value = v;
        task.oracle = {name};
        first = false;
      } else if (v == task.oracle_value) {
        task.oracle.push_back(name);
      }
    };
    if (task.baseline) consider("baseline", *task.baseline);
    for (auto a : kAspects) {
      auto it = task.aspects.find(std::string(a));
      if (it != task.aspects.end()) consider(it->first, it->second);
    }
    oracle_sum = oracle_sum + task.oracle_value;
    ++oracle_tasks;
    task.abstain = task.baseline && !task.aspects.empty() &&
                   std::all_of(task.aspects.begin(), task.aspects.end(),
                               [&](const auto& kv) { return kv.second < *task.baseline; });
    if (task.abstain) t.abstain.push_back(task.task);
    for (const auto& [a, v] : task.aspects) {
      sums[a].first = sums[a].first + v;
      sums[a].second += 1;
    }
  }
  if (sums.empty()) return Status::InvalidArgument("the results have no aspect rows (physical_motion, scene_composition, arm_pose, reasoning)");
  t.best_fixed.clear();
  bool first = true;
  for (auto a : kAspects) {
    auto it = sums.find(std::string(a));
    if (it == sums.end()) continue;
    // An aspect measured on fewer tasks is averaged over those it has; warned above.
    Ratio mean = it->second.first / Ratio(it->second.second, 1);
    if (first || mean > t.best_fixed_mean) {
      t.best_fixed_mean = mean;
      t.best_fixed = {it->first};
      first = false;
    } else if (mean == t.best_fixed_mean) {
      t.best_fixed.push_back(it->first);
    }
  }
  t.oracle_mean = oracle_tasks ? oracle_sum / Ratio(oracle_tasks, 1) : Ratio();
  t.gap = t.oracle_mean - t.best_fixed_mean;
  return Status::Ok();
}

Result<Ratio> RatioFromJson(const nlohmann::json& v, const std::string& what) {
  if (!v.is_number()) return Status::InvalidArgument(what + " must be a number");
  return ParseDecimal(v.dump(), what);
}

}  // namespace

const TaskRewards* RewardTable::Find(const std::string& task) const {
  for (const auto& t : tasks)
    if (t.task == task) return &t;
  return nullptr;
}

Result<RewardTable> ComputeRewards(const Results& results, const std::string& architecture) {
  std::vector<std::string> archs = results.Architectures();
  std::string arch = architecture;
  if (arch.empty()) {
    if (archs.size() > 1) {
      std::string list;
      for (auto& a : archs) list += (list.empty() ? "" : ", ") + (a.empty() ? std::string("(none)") : a);
      return Status::InvalidArgument("the results hold several architectures (" + list + "): choose one with --architecture");
    }
    if (!archs.empty()) arch = archs.front();
  } else if (std::find(archs.begin(), archs.end(), arch) == archs.end()) {
    return Status::InvalidArgument("architecture '" + arch + "' is not in the results");
  }
  RewardTable table;
  table.architecture = arch;
  for (const std::string& key : results.TaskKeys(arch)) {
    TaskRewards t;
    t.task = key;
    if (const Record* b = results.Find(arch, key, "baseline")) t.baseline = b->sr;
    for (auto a : kAspects)
      if (const Record* r = results.Find(arch, key, a)) t.aspects[std::string(a)] = r->sr;
    if (!t.baseline && t.aspects.empty()) continue;  // a task with only instructor/random rows
    table.tasks.push_back(std::move(t));
  }
  DEMIAN_RETURN_IF_ERROR(Derive(table));
  return table;
}

nlohmann::json RewardsToJson(const RewardTable& t) {
  nlohmann::json j;
  j["units"] = "fraction";
  j["architecture"] = t.architecture;
  nlohmann::json tasks = nlohmann::json::object();
  nlohmann::json oracle = nlohmann::json::object();
  for (const auto& task : t.tasks) {
    nlohmann::json e;
    e["baseline"] = task.baseline ? nlohmann::json(task.baseline->ToDouble()) : nlohmann::json(nullptr);
    nlohmann::json aspects = nlohmann::json::object();
    for (auto a : kAspects) {
      auto it = task.aspects.find(std::string(a));
      if (it != task.aspects.end()) aspects[it->first] = it->second.ToDouble();
    }
    e["aspects"] = aspects;
    tasks[task.task] = e;
    oracle[task.task] = {{"conditions", task.oracle}, {"value", task.oracle_value.ToDouble()}};
  }
  j["tasks"] = tasks;
  j["abstain"] = t.abstain;
  j["oracle"] = oracle;
  j["best_fixed"] = {{"aspects", t.best_fixed}, {"mean", t.best_fixed_mean.ToDouble()}};
  j["oracle_mean"] = t.oracle_mean.ToDouble();
  j["gap"] = t.gap.ToDouble();
  j["warnings"] = t.warnings;
  return j;
}

Result<RewardTable> RewardsFromJson(const nlohmann::json& j, const std::string& name) {
  if (!j.is_object() || !j.contains("tasks") || !j["tasks"].is_object())
    return Status::Corrupt(name + ": not a rewards file (expected an object with \"tasks\")");
  if (j.contains("units") && j["units"] != "fraction")
    return Status::InvalidArgument(name + ": units must be \"fraction\"");
  RewardTable t;
  if (j.contains("architecture") && j["architecture"].is_string()) t.architecture = j["architecture"].get<std::string>();
  for (auto it = j["tasks"].begin(); it != j["tasks"].end(); ++it) {
    const std::string what = name + ": tasks." + it.key();
    if (!it.value().is_object()) return Status::Corrupt(what + " must be an object");
    TaskRewards task;
    task.task = it.key();
    const auto& e = it.value();
    if (e.contains("baseline") && !e["baseline"].is_null()) {
      DEMIAN_ASSIGN_OR_RETURN(Ratio b, RatioFromJson(e["baseline"], what + ".baseline"));
      task.baseline = b;
    }
    if (e.contains("aspects")) {
      if (!e["aspects"].is_object()) return Status::Corrupt(what + ".aspects must be an object");
      for (auto a = e["aspects"].begin(); a != e["aspects"].end(); ++a) {
        std::string aspect = CanonicalCondition(a.key());
        if (!IsAspect(aspect)) return Status::InvalidArgument(what + ".aspects: unknown aspect '" + a.key() + "'");
        DEMIAN_ASSIGN_OR_RETURN(Ratio w, RatioFromJson(a.value(), what + ".aspects." + a.key()));
        if (w < Ratio(0, 1) || w > Ratio(1, 1)) return Status::InvalidArgument(what + ".aspects." + a.key() + " is outside [0,1]");
        task.aspects[aspect] = w;
      }
    }
    t.tasks.push_back(std::move(task));
  }
  // nlohmann orders object keys alphabetically; that is the order of a loaded table.
  DEMIAN_RETURN_IF_ERROR(Derive(t).WithContext(name));
  return t;
}

Result<RewardTable> LoadRewards(const std::string& path, const LoadOptions& options, const std::string& architecture) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path + ": cannot open");
  std::string head(64, '\0');
  in.read(head.data(), head.size());
  head.resize(static_cast<size_t>(in.gcount()));
  size_t first = head.find_first_not_of(" \t\r\n");
  bool json_object = first != std::string::npos && head[first] == '{';
  if (json_object && path.ends_with(".json")) {
    in.clear();
    in.seekg(0);
    std::stringstream ss;
    ss << in.rdbuf();
    if (ss.str().size() > options.max_bytes) return Status::InvalidArgument(path + ": too large");
    nlohmann::json j = nlohmann::json::parse(ss.str(), nullptr, false);
    // A JSONL RESULTS file does not parse as one document; it falls through to LoadResults.
    if (!j.is_discarded() && j.is_object() && j.contains("tasks")) return RewardsFromJson(j, path);
  }
  DEMIAN_ASSIGN_OR_RETURN(Results results, LoadResults(path, options));
  return ComputeRewards(results, architecture);
}

std::string RewardsToMarkdown(const RewardTable& t) {
  std::ostringstream out;
  out << "| task | baseline |";
  for (auto a : kAspects) out << " " << DisplayCondition(a) << " |";
  out << " oracle | abstain |\n|---|---|";
  for (size_t i = 0; i < 4; ++i) out << "---|";
  out << "---|---|\n";
  for (const auto& task : t.tasks) {
    out << "| " << task.task << " | " << (task.baseline ? FormatFixed(*task.baseline) : "—") << " |";
    for (auto a : kAspects) {
      auto it = task.aspects.find(std::string(a));
      if (it == task.aspects.end()) {
        out << " — |";
        continue;
      }
      bool best = std::find(task.oracle.begin(), task.oracle.end(), it->first) != task.oracle.end();
      out << " " << (best ? "**" + FormatFixed(it->second) + "**" : FormatFixed(it->second)) << " |";
    }
    std::string names;
    for (auto& o : task.oracle) names += (names.empty() ? "" : " = ") + o;
    out << " " << FormatFixed(task.oracle_value) << " (" << names << ") | " << (task.abstain ? "yes" : "") << " |\n";
  }
  std::string best;
  for (auto& b : t.best_fixed) best += (best.empty() ? "" : " = ") + b;
  out << "\nBest fixed aspect: " << best << " (mean " << FormatFixed(t.best_fixed_mean) << "); oracle mean "
      << FormatFixed(t.oracle_mean) << "; gap oracle - best fixed " << FormatSigned(t.gap) << "\n";
  out << "Abstain (" << t.abstain.size() << "):";
  for (auto& a : t.abstain) out << " " << a;
  out << "\n";
  return out.str();
}

}  // namespace demian::results
