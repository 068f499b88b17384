#include "instruct/targets.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

namespace demian::instruct {

namespace {

int AspectRank(const std::string& a) {
  for (int i = 0; i < 4; ++i)
    if (results::kAspects[i] == a) return i;
  return 4;
}

}  // namespace

Result<RewardUnits> ParseRewardUnits(const std::string& name) {
  if (name == "fraction") return RewardUnits::kFraction;
  if (name == "percent") return RewardUnits::kPercent;
  return Status::InvalidArgument("reward units must be fraction or percent (got '" + name + "')");
}

std::string FoldTask(const std::string& text) {
  std::string out;
  bool space = false;
  for (unsigned char c : text) {
    if (std::isspace(c)) {
      space = !out.empty();
      continue;
    }
    if (space) out.push_back(' ');
    space = false;
    out.push_back(static_cast<char>(std::tolower(c)));
  }
  return out;
}

std::vector<std::string> BestAspects(const results::TaskRewards& rewards) {
  std::vector<std::string> best;
  const results::Ratio* top = nullptr;
  for (const auto& a : results::kAspects) {
    auto it = rewards.aspects.find(std::string(a));
    if (it == rewards.aspects.end()) continue;
    if (!top || it->second > *top) {
      top = &it->second;
      best = {std::string(a)};
    } else if (it->second == *top) {
      best.push_back(std::string(a));
    }
  }
  return best;
}

Result<TargetDistribution> Distribution(const results::TaskRewards& rewards, const TargetOptions& o) {
  if (!(o.temperature > 0) || !std::isfinite(o.temperature))
    return Status::InvalidArgument("temperature must be positive");
  if (o.top_k < 1 || o.top_k > 4) return Status::InvalidArgument("top-k must be 1..4");
  TargetDistribution d;
  if (rewards.abstain) {
    d.abstain = true;
    return d;
  }
  std::vector<std::pair<std::string, results::Ratio>> all;
  for (const auto& [a, w] : rewards.aspects) all.emplace_back(a, w);
  if (all.empty()) return Status::InvalidArgument("task '" + rewards.task + "' has no aspect rewards");
  std::stable_sort(all.begin(), all.end(), [](const auto& x, const auto& y) {
    if (x.second != y.second) return x.second > y.second;
    return AspectRank(x.first) < AspectRank(y.first);
  });
  size_t k = o.top1 ? 1 : std::min<size_t>(o.top_k, all.size());
  if (k < all.size() && all[k - 1].second == all[k].second) d.tie_at_cut = true;
  all.resize(k);
  const double scale = o.units == RewardUnits::kPercent ? 100.0 : 1.0;
  // Subtract the maximum before exp so large percent values / small T cannot overflow.
  const double top = all[0].second.ToDouble() * scale / o.temperature;
  double sum = 0;
  for (const auto& [a, w] : all) {
    double p = o.top1 ? 1.0 : std::exp(w.ToDouble() * scale / o.temperature - top);
    d.aspects.push_back({a, w.ToDouble(), p});
    sum += p;
  }
  for (auto& ap : d.aspects) ap.probability /= sum;
  return d;
}

const std::string& SampleAspect(const TargetDistribution& d, std::mt19937_64& rng) {
  // 53 random bits -> [0,1): the same on every platform, unlike uniform_real_distribution.
  double u = static_cast<double>(rng() >> 11) * 0x1.0p-53;
  double acc = 0;
  for (const auto& a : d.aspects) {
    acc += a.probability;
    if (u < acc) return a.aspect;
  }
  return d.aspects.back().aspect;
}

Result<TaskMatcher> TaskMatcher::Make(const results::RewardTable& table, const std::string& task_map_path) {
  TaskMatcher m;
  m.table_ = &table;
  for (const auto& t : table.tasks) m.folded_.emplace(FoldTask(t.task), t.task);
  if (task_map_path.empty()) return m;
  std::ifstream in(task_map_path, std::ios::binary);
  if (!in) return Status::NotFound("task map not found: " + task_map_path);
  std::stringstream ss;
  ss << in.rdbuf();
  nlohmann::json j = nlohmann::json::parse(ss.str(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object())
    return Status::Corrupt(task_map_path + ": expected a JSON object {results_task: dataset_task_text}");
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!it.value().is_string())
      return Status::Corrupt(task_map_path + ": value of '" + it.key() + "' is not a string");
    if (!table.Find(it.key()))
      return Status::InvalidArgument(task_map_path + ": task '" + it.key() + "' is not in the reward table");
    m.mapped_[FoldTask(it.value().get<std::string>())] = it.key();
  }
  return m;
}

const results::TaskRewards* TaskMatcher::Match(const std::string& dataset_task) const {
  const std::string folded = FoldTask(dataset_task);
  if (auto it = mapped_.find(folded); it != mapped_.end()) return table_->Find(it->second);
  if (const auto* exact = table_->Find(dataset_task)) return exact;
  if (auto it = folded_.find(folded); it != folded_.end()) return table_->Find(it->second);
  return nullptr;
}

}  // namespace demian::instruct
