#include "rollout/episodes.h"

#include <algorithm>
#include <cctype>
#include <sstream>

#include <fmt/format.h>

#include "backend/backend.h"
#include "common/hash.h"

namespace demian::rollout {

namespace {

// Evaluation layouts draw from their own stream, so they never coincide with the layouts of
// `demian sample --seed S` (training data).
constexpr uint64_t kEvalSalt = 0x6576616C5EEDULL;

// FNV-1a from this basis (one digit short of the standard 14695981039346656037, kept so that the
// evaluation layouts stay the ones every earlier result was measured on).
uint64_t Fnv1a(const std::string& s) { return Fnv1a64(s, 1469598103934665603ULL); }

Result<Condition> ParseCondition(const std::string& c, const std::string& label) {
  Condition out;
  if (c == "baseline" || c == "instructor") {
    out.results_name = c;
  } else if (c.starts_with("fixed:")) {
    out.kind = PromptKind::kFixed;
    out.aspect = c.substr(6);
    const auto& all = backend::AllAspects();
    if (std::find(all.begin(), all.end(), out.aspect) == all.end())
      return Status::InvalidArgument("--condition " + c + ": the aspect must be one of physical_motion, "
                                     "scene_composition, arm_pose, reasoning");
    out.results_name = out.aspect;
  } else if (c == "random") {
    out.kind = PromptKind::kRandom;
    out.results_name = "random";
  } else if (c == "fix" || c == "dynamic" || c == "dynamic-instructor") {
    out.kind = PromptKind::kComposite;
    out.composite = true;
    out.results_name = label + "-" + c;
  } else {
    return Status::InvalidArgument("--condition '" + c + "': expected baseline, fixed:ASPECT, instructor, random, "
                                   "fix, dynamic or dynamic-instructor");
  }
  return out;
}

std::string FileSafe(const std::string& s) {
  std::string out;
  for (char c : s) out += std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' ? c : '_';
  return out;
}

// The tasks of condition `c`'s kind named by --tasks (a name of the other kind is skipped when
// another condition of the run takes it), or every task of that kind.
Result<std::vector<int>> ChosenTasks(const EvalOptions& o, const sample::TaskSuite& suite, const Condition& c,
                                     const std::vector<Condition>& all) {
  std::vector<int> chosen;
  for (const auto& t : o.tasks) {
    int k = c.composite ? suite.FindComposite(t) : suite.FindAtomic(t);
    if (k >= 0) {
      chosen.push_back(k);
      continue;
    }
    const bool other_kind = c.composite ? suite.FindAtomic(t) >= 0 : suite.FindComposite(t) >= 0;
    const bool taken = other_kind && std::any_of(all.begin(), all.end(), [&](const Condition& x) {
                         return x.composite != c.composite;
                       });
    if (taken) continue;
    return Status::InvalidArgument("--tasks: '" + t + "' is not " + (c.composite ? "a composite" : "an atomic") +
                                   " task of " + suite.path +
                                   (c.composite ? " (atomic tasks need --condition baseline|fixed:ASPECT|random|instructor)"
                                                : " (composite tasks need --condition fix|dynamic|dynamic-instructor)"));
  }
  const size_t count = c.composite ? suite.composite.size() : suite.atomic.size();
  if (o.tasks.empty())
    for (size_t k = 0; k < count; ++k) chosen.push_back(static_cast<int>(k));
  if (chosen.empty())
    return Status::InvalidArgument(suite.path + ": no " + (c.composite ? "composite" : "atomic") +
                                   " task selected for --condition " + c.results_name);
  return chosen;
}

}  // namespace

Result<std::vector<Condition>> ParseConditions(const std::string& list, const std::string& label) {
  std::vector<Condition> out;
  std::stringstream ss(list);
  for (std::string item; std::getline(ss, item, ',');) {
    if (item.empty()) continue;
    DEMIAN_ASSIGN_OR_RETURN(Condition c, ParseCondition(item, label));
    for (const auto& x : out)
      if (x.results_name == c.results_name)
        return Status::InvalidArgument("--condition lists '" + c.results_name + "' twice");
    out.push_back(std::move(c));
  }
  if (out.empty()) return Status::InvalidArgument("--condition is empty");
  return out;
}

Result<std::vector<EpisodeSpec>> MakeSpecs(const EvalOptions& o, const sample::TaskSuite& suite,
                                           const std::vector<Condition>& conditions) {
  const int seeds = o.seeds > 0 ? o.seeds : suite.seeds;
  const int episodes = o.episodes > 0 ? o.episodes : suite.episodes;
  std::vector<EpisodeSpec> specs;
  for (size_t ci = 0; ci < conditions.size(); ++ci) {
    const Condition& c = conditions[ci];
    DEMIAN_ASSIGN_OR_RETURN(std::vector<int> chosen, ChosenTasks(o, suite, c, conditions));
    if (o.training_layouts && c.composite)
      return Status::InvalidArgument("--training-layouts applies to atomic tasks (demian sample records no composite)");
    for (size_t position = 0; position < chosen.size(); ++position) {
      const int k = chosen[position];
      for (int seed = o.first_seed; seed < o.first_seed + seeds; ++seed) {
        for (int e = 0; e < episodes; ++e) {
          EpisodeSpec s;
          s.index = static_cast<int>(specs.size());
          s.condition = static_cast<int>(ci);
          s.composite = c.composite;
          s.task_index = k;
          if (c.composite) {
            s.name = suite.composite[k].name;
            s.text = suite.composite[k].text;
            s.phases = suite.composite[k].phases;
            s.step_limit = suite.composite[k].step_limit;
          } else {
            s.name = suite.atomic[k].name;
            s.text = suite.atomic[k].text;
            s.phases = {k};
            s.step_limit = suite.atomic[k].step_limit;
          }
          if (o.step_limit > 0) s.step_limit = o.step_limit;
          s.seed = seed;
          s.episode = e;
          // demian sample cycles through its --tasks: episode i does the (i mod K)-th of K.
          if (o.training_layouts) s.sample_episode = e * static_cast<int>(chosen.size()) + static_cast<int>(position);
          s.id = fmt::format("{}_{}_s{}_e{:03d}", FileSafe(s.name), FileSafe(c.results_name), seed, e);
          specs.push_back(std::move(s));
        }
      }
    }
  }
  return specs;
}

sample::Layout LayoutFor(const sample::TaskSuite& suite, const EpisodeSpec& s) {
  std::vector<const sample::AtomicTask*> tasks;
  for (int p : s.phases) tasks.push_back(&suite.atomic[p]);
  // `demian sample --seed SEED` lays out its episode i, the k-th of its task, with
  // MakeLayout(SEED, i, needs of its task, rows BalancedRows(SEED, task, k)).
  if (s.sample_episode >= 0) {
    sample::LayoutNeeds needs = sample::NeedsOf(tasks);
    needs.rows = sample::BalancedRows(static_cast<uint64_t>(s.seed), s.task_index, s.episode);
    return sample::MakeLayout(static_cast<uint64_t>(s.seed), s.sample_episode, needs);
  }
  sample::Rng mix(kEvalSalt ^ static_cast<uint64_t>(s.seed));
  return sample::MakeLayout(mix.Next() ^ Fnv1a(s.name), s.episode, sample::NeedsOf(tasks));
}

const std::string& RandomAspect(const EpisodeSpec& s) {
  sample::Rng rng(Fnv1a(s.name) ^ (static_cast<uint64_t>(s.seed) << 32) ^ static_cast<uint64_t>(s.episode));
  return backend::AllAspects()[rng.Next() % backend::AllAspects().size()];
}

}  // namespace demian::rollout
