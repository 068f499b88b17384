#include "instruct/sft.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "common/file.h"
#include "common/log.h"
#include "instruct/corpus.h"
#include "video/frames.h"

namespace demian::instruct {

namespace fs = std::filesystem;

namespace {

nlohmann::json LengthStats(std::vector<size_t> v) {
  if (v.empty()) return {{"count", 0}};
  std::sort(v.begin(), v.end());
  double sum = 0;
  for (size_t x : v) sum += static_cast<double>(x);
  return {{"count", v.size()}, {"min", v.front()}, {"p50", v[v.size() / 2]},
          {"p90", v[std::min(v.size() - 1, v.size() * 9 / 10)]}, {"max", v.back()}, {"mean", sum / v.size()}};
}

struct Example {
  std::string task;
  std::vector<std::string> images;  // paths relative to DIR
  int64_t episode = -1;
};

nlohmann::json OpenAiUser(const Example& e) {
  nlohmann::json content = nlohmann::json::array();
  for (const auto& img : e.images) content.push_back({{"type", "image_url"}, {"image_url", {{"url", img}}}});
  content.push_back({{"type", "text"}, {"text", e.task}});
  return {{"role", "user"}, {"content", content}};
}

std::string ImageTokens(const Example& e) {
  std::string s;
  for (size_t i = 0; i < e.images.size(); ++i) s += "<image>";
  return s + e.task;
}

// What BuildSft accumulates over the corpus before writing the files.
struct SftOutput {
  std::string messages_jsonl, examples_jsonl, trl_jsonl;
  nlohmann::json sharegpt = nlohmann::json::array(), dpo_sharegpt = nlohmann::json::array();
  std::map<std::string, std::map<std::string, int64_t>> histogram;  // results task -> aspect|"" -> n
  std::vector<size_t> chosen_len, rejected_len;
  int64_t examples = 0, abstains = 0, missing = 0, pairs_dropped = 0;
  std::string frames_note;
};

// Per-task distributions, computed once and shown to the user.
Status TaskDistributions(const std::vector<CorpusEpisode>& corpus, const TaskMatcher& matcher,
                         const TargetOptions& target, std::map<std::string, TargetDistribution>& dist,
                         std::set<std::string>& unmatched) {
  for (const auto& ep : corpus) {
    const auto* tr = matcher.Match(ep.task);
    if (!tr) {
      unmatched.insert(ep.task);
      continue;
    }
    if (!dist.count(tr->task)) {
      DEMIAN_ASSIGN_OR_RETURN(dist[tr->task], Distribution(*tr, target));
    }
  }
  return Status::Ok();
}

// The initial frames of one segment, written as JPEG under out/images.
Result<Example> WriteImages(const dataset::Dataset& ds, const CorpusEpisode& ep, const CorpusSegment& seg,
                            const SftOptions& o, const fs::path& out, std::string* frames_note) {
  Example ex{ep.task, {}, ep.episode};
  std::string note;
  DEMIAN_ASSIGN_OR_RETURN(auto frames,
                          InitialFrames(ds, ep.episode, seg.from, seg.to, o.frame_width, o.frame_height, &note));
  if (frames_note->empty()) *frames_note = note;
  for (size_t k = 0; k < frames.size(); ++k) {
    char name[96];
    std::snprintf(name, sizeof name, "images/ep%06lld_f%06lld_%zu.jpg", static_cast<long long>(ep.episode),
                  static_cast<long long>(seg.from), k);
    DEMIAN_ASSIGN_OR_RETURN(auto jpeg, video::EncodeJpeg(frames[k], o.jpeg_quality));
    DEMIAN_RETURN_IF_ERROR(WriteFileAtomically(out / name, jpeg));
    ex.images.push_back(name);
  }
  return ex;
}

// One SFT example: the user turn and the caption of `aspect` ("" = abstain).
void AddSftExample(SftOutput& acc, const Example& ex, const results::TaskRewards* tr, const CorpusSegment& seg,
                   const std::string& aspect) {
  const std::string text = aspect.empty() ? "" : seg.captions.at(aspect);
  nlohmann::json msgs = {OpenAiUser(ex), {{"role", "assistant"}, {"content", text}}};
  acc.messages_jsonl += nlohmann::json{{"messages", msgs}}.dump() + "\n";
  // What an offline evaluation needs to score an answer (demian evaluate-instructor).
  acc.examples_jsonl += nlohmann::json{{"episode", ex.episode},       {"task", ex.task},
                                       {"reward_task", tr->task},     {"aspect", aspect},
                                       {"abstain", tr->abstain},      {"best_aspects", BestAspects(*tr)},
                                       {"captions", seg.captions}}
                            .dump() + "\n";
  acc.sharegpt.push_back({{"messages", {{{"role", "user"}, {"content", ImageTokens(ex)}},
                                        {{"role", "assistant"}, {"content", text}}}},
                          {"images", ex.images}});
  acc.histogram[tr->task][aspect]++;
  ++acc.examples;
  if (aspect.empty()) ++acc.abstains;
}

// DPO: ordered pairs by w; abstain tasks prefer silence over any caption.
void AddDpoPairs(SftOutput& acc, const Example& ex, const results::TaskRewards* tr, const CorpusSegment& seg,
                 const SftOptions& o) {
  std::vector<std::pair<std::string, std::string>> pairs;  // chosen text, rejected text
  if (tr->abstain) {
    for (const auto& [a, text] : seg.captions) pairs.emplace_back("", text);
  } else {
    for (const auto& [a, ta] : seg.captions)
      for (const auto& [b, tb] : seg.captions) {
        auto wa = tr->aspects.find(a), wb = tr->aspects.find(b);
        if (wa == tr->aspects.end() || wb == tr->aspects.end()) continue;
        if (wa->second > wb->second) pairs.emplace_back(ta, tb);
      }
  }
  for (const auto& [chosen, rejected] : pairs) {
    double lc = std::max<size_t>(1, chosen.size()), lr = std::max<size_t>(1, rejected.size());
    if (o.length_balance >= 1 && std::max(lc, lr) / std::min(lc, lr) > o.length_balance) {
      ++acc.pairs_dropped;
      continue;
    }
    acc.chosen_len.push_back(chosen.size());
    acc.rejected_len.push_back(rejected.size());
    nlohmann::json prompt_parts = nlohmann::json::array();
    for (size_t k = 0; k < ex.images.size(); ++k) prompt_parts.push_back({{"type", "image"}});
    prompt_parts.push_back({{"type", "text"}, {"text", ex.task}});
    acc.trl_jsonl += nlohmann::json{
        {"images", ex.images},
        {"prompt", {{{"role", "user"}, {"content", prompt_parts}}}},
        {"chosen", {{{"role", "assistant"}, {"content", {{{"type", "text"}, {"text", chosen}}}}}}},
        {"rejected", {{{"role", "assistant"}, {"content", {{{"type", "text"}, {"text", rejected}}}}}}}}
                     .dump() + "\n";
    acc.dpo_sharegpt.push_back({{"conversations", {{{"from", "human"}, {"value", ImageTokens(ex)}}}},
                                {"chosen", {{"from", "gpt"}, {"value", chosen}}},
                                {"rejected", {{"from", "gpt"}, {"value", rejected}}},
                                {"images", ex.images}});
    acc.histogram[tr->task][chosen.empty() ? "" : "pairs"]++;
    ++acc.examples;
    if (chosen.empty()) ++acc.abstains;
  }
}

// The training files and dataset_info.json (LLaMA-Factory's registry) for the recipe.
Status WriteTrainingFiles(const fs::path& out, const SftOptions& o, const SftOutput& acc) {
  nlohmann::json info;
  if (o.recipe == Recipe::kDpo) {
    DEMIAN_RETURN_IF_ERROR(WriteFileAtomically(out / "dpo_trl.jsonl", acc.trl_jsonl));
    DEMIAN_RETURN_IF_ERROR(WriteFileAtomically(out / "dpo_sharegpt.json", acc.dpo_sharegpt.dump(1) + "\n"));
    info["demian_instructor_dpo"] = {
        {"file_name", "dpo_sharegpt.json"}, {"formatting", "sharegpt"}, {"ranking", true},
        {"columns", {{"messages", "conversations"}, {"chosen", "chosen"}, {"rejected", "rejected"}, {"images", "images"}}}};
  } else {
    DEMIAN_RETURN_IF_ERROR(WriteFileAtomically(out / "messages.jsonl", acc.messages_jsonl));
    DEMIAN_RETURN_IF_ERROR(WriteFileAtomically(out / "examples.jsonl", acc.examples_jsonl));
    DEMIAN_RETURN_IF_ERROR(WriteFileAtomically(out / "sharegpt.json", acc.sharegpt.dump(1) + "\n"));
    info["demian_instructor"] = {
        {"file_name", "sharegpt.json"}, {"formatting", "sharegpt"},
        {"columns", {{"messages", "messages"}, {"images", "images"}}},
        {"tags", {{"role_tag", "role"}, {"content_tag", "content"}, {"user_tag", "user"}, {"assistant_tag", "assistant"}}}};
  }
  return WriteFileAtomically(out / "dataset_info.json", info.dump(2) + "\n");
}

// stats.json's content; `dist_table` gets the human-readable distribution table.
nlohmann::json SftStats(const SftOptions& o, const TargetOptions& target, const SftOutput& acc,
                        const std::map<std::string, TargetDistribution>& dist, const std::set<std::string>& unmatched,
                        std::string* dist_table) {
  *dist_table = "task | abstain | target distribution (aspect p)\n";
  const char* recipe = o.recipe == Recipe::kDpo ? "dpo" : o.recipe == Recipe::kTop1 ? "top1" : "softmax";
  nlohmann::json stats = {{"recipe", recipe}, {"temperature", target.temperature}, {"top_k", target.top_k},
                          {"reward_units", target.units == RewardUnits::kPercent ? "percent" : "fraction"},
                          {"seed", o.seed}, {"examples", acc.examples}, {"abstains", acc.abstains},
                          {"missing_caption", acc.missing}, {"frames", acc.frames_note},
                          {"unmatched_tasks", std::vector<std::string>(unmatched.begin(), unmatched.end())}};
  for (const auto& [task, d] : dist) {
    nlohmann::json probs = nlohmann::json::object();
    std::string row = task + " | " + (d.abstain ? "yes" : "no") + " |";
    for (const auto& a : d.aspects) {
      probs[a.aspect] = a.probability;
      char cell[96];
      std::snprintf(cell, sizeof cell, " %s %.3f", a.aspect.c_str(), a.probability);
      row += cell;
    }
    if (d.tie_at_cut) row += " (tie at the top-k cut, broken by aspect order)";
    *dist_table += row + "\n";
    nlohmann::json hist = nlohmann::json::object();
    if (auto h = acc.histogram.find(task); h != acc.histogram.end())
      for (const auto& [a, n] : h->second) hist[a.empty() ? "(abstain)" : a] = n;
    stats["tasks"][task] = {{"abstain", d.abstain}, {"distribution", probs}, {"histogram", hist}};
  }
  if (o.recipe == Recipe::kDpo) {
    stats["pairs_dropped_by_length_balance"] = acc.pairs_dropped;
    stats["length_balance"] = o.length_balance;
    stats["chosen_length"] = LengthStats(acc.chosen_len);
    stats["rejected_length"] = LengthStats(acc.rejected_len);
  }
  return stats;
}

}  // namespace

Result<SftSummary> BuildSft(const SftOptions& o) {
  if (o.out.empty()) return Status::InvalidArgument("--out is required");
  if (o.length_balance != 0 && !(o.length_balance >= 1))
    return Status::InvalidArgument("--length-balance must be a ratio >= 1 (or 0 for off)");
  TargetOptions target = o.target;
  target.top1 = o.recipe == Recipe::kTop1;

  results::LoadOptions lo;
  lo.units = o.target.units == RewardUnits::kPercent ? results::Units::kPercent : results::Units::kFraction;
  DEMIAN_ASSIGN_OR_RETURN(auto table, results::LoadRewards(o.rewards, lo));
  DEMIAN_ASSIGN_OR_RETURN(auto matcher, TaskMatcher::Make(table, o.task_map));
  std::string root = o.dataset;
  if (root.empty()) {
    DEMIAN_ASSIGN_OR_RETURN(root, StoreDatasetRoot(o.store));
  }
  DEMIAN_ASSIGN_OR_RETURN(auto ds, dataset::Dataset::Open(root));
  DEMIAN_ASSIGN_OR_RETURN(auto corpus, LoadCorpus(o.store, *ds));

  fs::path out = o.out;
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_empty(out, ec))
    return Status::InvalidArgument("output directory exists and is not empty: " + out.string());
  fs::create_directories(out / "images", ec);
  if (ec) return Status::Io("cannot create " + (out / "images").string() + ": " + ec.message());

  std::map<std::string, TargetDistribution> dist;  // results task -> distribution
  std::set<std::string> unmatched;
  DEMIAN_RETURN_IF_ERROR(TaskDistributions(corpus, matcher, target, dist, unmatched));
  if (dist.empty())
    return Status::InvalidArgument("no task of " + root + " matches a task of " + o.rewards +
                                   " (exact or case-insensitive); pass --task-map FILE");
  for (const auto& t : unmatched) spdlog::warn("sft: task '{}' has no rewards; its episodes are skipped", t);

  std::mt19937_64 rng(o.seed);
  SftOutput acc;
  for (const auto& ep : corpus) {
    const auto* tr = matcher.Match(ep.task);
    if (!tr) continue;
    const TargetDistribution& d = dist.at(tr->task);
    size_t nseg = o.segment_policy == SegmentPolicy::kAll ? ep.segments.size() : std::min<size_t>(1, ep.segments.size());
    for (size_t si = 0; si < nseg; ++si) {
      const auto& seg = ep.segments[si];
      // The aspect is drawn before anything can be dropped, so the draw sequence (and hence
      // every other example) does not depend on which captions exist.
      std::string aspect;
      if (!d.abstain && o.recipe != Recipe::kDpo) aspect = SampleAspect(d, rng);
      if (!aspect.empty() && !seg.captions.count(aspect)) {
        ++acc.missing;
        continue;
      }
      DEMIAN_ASSIGN_OR_RETURN(Example ex, WriteImages(*ds, ep, seg, o, out, &acc.frames_note));
      if (o.recipe == Recipe::kDpo) AddDpoPairs(acc, ex, tr, seg, o);
      else AddSftExample(acc, ex, tr, seg, aspect);
    }
  }
  DEMIAN_RETURN_IF_ERROR(WriteTrainingFiles(out, o, acc));
  std::string dist_table;
  nlohmann::json stats = SftStats(o, target, acc, dist, unmatched, &dist_table);
  DEMIAN_RETURN_IF_ERROR(WriteFileAtomically(out / "stats.json", stats.dump(2) + "\n"));
  SftSummary s;
  s.examples = acc.examples;
  s.abstains = acc.abstains;
  s.stats = std::move(stats);
  s.distribution_table = std::move(dist_table);
  return s;
}

}  // namespace demian::instruct
