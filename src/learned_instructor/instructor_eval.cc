// Offline evaluation of the learned instructor (learned_instructor/instructor.h
// EvaluateInstructor), plus the text measures it uses. Plain C++: inference goes through LearnedInstructor.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "learn/vocab.h"
#include "learned_instructor/instructor.h"

namespace demian::learned_instructor {

using learn::Words;  // learn/vocab.h: the VLA's word splitting, for ROUGE-L

namespace fs = std::filesystem;

double RougeL(const std::string& candidate, const std::string& reference) {
  auto a = Words(candidate), b = Words(reference);
  if (a.empty() && b.empty()) return 1.0;
  if (a.empty() || b.empty()) return 0.0;
  std::vector<int> prev(b.size() + 1, 0), cur(b.size() + 1, 0);
  for (size_t i = 1; i <= a.size(); ++i) {
    for (size_t j = 1; j <= b.size(); ++j)
      cur[j] = a[i - 1] == b[j - 1] ? prev[j - 1] + 1 : std::max(prev[j], cur[j - 1]);
    std::swap(prev, cur);
  }
  const double lcs = prev[b.size()];
  if (lcs == 0) return 0.0;
  const double p = lcs / a.size(), r = lcs / b.size();
  return 2 * p * r / (p + r);
}

std::string ParaphraseTask(const std::string& task) {
  static const std::vector<std::pair<std::string, std::string>> kSwaps = {
      {"pick up", "grab"},  {"pick", "grab"},      {"place", "put"},       {"put", "set"},    {"move", "shift"},
      {"push", "shove"},    {"open", "pull open"}, {"close", "shut"},      {"cube", "block"}, {"bowl", "dish"},
      {"table", "surface"}, {"left", "left-hand"}, {"right", "right-hand"}};
  std::string out = " " + task + " ";
  for (auto& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  std::string result;
  for (size_t i = 0; i < out.size();) {
    bool swapped = false;
    for (const auto& [from, to] : kSwaps) {
      const bool word_start = i > 0 && !std::isalnum(static_cast<unsigned char>(out[i - 1]));
      const size_t end = i + from.size();
      if (word_start && out.compare(i, from.size(), from) == 0 && end < out.size() &&
          !std::isalnum(static_cast<unsigned char>(out[end]))) {
        result += to;
        i = end;
        swapped = true;
        break;
      }
    }
    if (!swapped) result += out[i++];
  }
  return "please " + std::string(result.begin() + 1, result.end() - 1);
}

namespace {

struct Scored {
  int64_t n = 0, should_abstain = 0, abstained = 0, abstained_correctly = 0;
  int64_t aspect_n = 0, aspect_agree = 0, exact = 0;
  double rouge = 0;
  std::vector<double> ms;
  std::map<std::string, int64_t> chosen;  // aspect the answers matched ("" = abstain)

  nlohmann::json ToJson() const {
    std::vector<double> s = ms;
    std::sort(s.begin(), s.end());
    auto q = [&](double p) { return s.empty() ? 0.0 : s[std::min(s.size() - 1, static_cast<size_t>(p * s.size()))]; };
    auto ratio = [](int64_t a, int64_t b) { return b > 0 ? static_cast<double>(a) / b : 0.0; };
    return {{"examples", n},
            {"aspect_agreement", ratio(aspect_agree, aspect_n)},
            {"aspect_questions", aspect_n},
            {"abstain_precision", ratio(abstained_correctly, abstained)},
            {"abstain_recall", ratio(abstained_correctly, should_abstain)},
            {"abstained", abstained},
            {"should_abstain", should_abstain},
            {"exact_match", ratio(exact, n)},
            {"rouge_l", n > 0 ? rouge / n : 0.0},
            {"answer_aspects", chosen},
            {"latency_ms", {{"p50", q(0.5)}, {"p99", q(0.99)}}}};
  }
};

struct EvalExample {
  InstructorExample ex;
  bool abstain = false;
  std::set<std::string> best;
  std::map<std::string, std::string> captions;
};

void Score(Scored& s, const EvalExample& e, const Generation& g) {
  ++s.n;
  s.ms.push_back(g.ms);
  const bool abstained = g.text.empty();
  if (e.abstain) ++s.should_abstain;
  if (abstained) {
    ++s.abstained;
    if (e.abstain) ++s.abstained_correctly;
  }
  if (g.text == e.ex.target) ++s.exact;
  s.rouge += RougeL(g.text, e.ex.target);
  std::string aspect;
  if (!abstained) {
    double best = -1;
    for (const auto& [a, text] : e.captions) {
      const double r = RougeL(g.text, text);
      if (r > best) best = r, aspect = a;
    }
  }
  s.chosen[aspect]++;
  if (!e.abstain) {
    ++s.aspect_n;
    if (!abstained && e.best.count(aspect)) ++s.aspect_agree;
  }
}

Result<std::vector<Image>> LoadImages(const std::vector<std::string>& paths) {
  std::vector<Image> out;
  for (const auto& p : paths) {
    DEMIAN_ASSIGN_OR_RETURN(auto img, ReadImageFile(p));
    out.push_back(std::move(img));
  }
  return out;
}

}  // namespace

Result<nlohmann::json> EvaluateInstructor(const InstructorEvalOptions& o) {
  InstructorOptions io;
  io.threads = o.threads;
  DEMIAN_ASSIGN_OR_RETURN(auto ins, LearnedInstructor::Load(o.checkpoint, io));
  const auto& train = ins->train_info();
  const std::string sft = !o.sft.empty() ? o.sft : train.value("sft", "");
  if (sft.empty()) return Status::InvalidArgument("--sft is required (the checkpoint does not name its SFT directory)");
  DEMIAN_ASSIGN_OR_RETURN(auto examples, ReadInstructorExamples(sft, false));
  std::ifstream meta_in(fs::path(sft) / "examples.jsonl");
  if (!meta_in)
    return Status::InvalidArgument(sft + "/examples.jsonl is missing (written by demian sft --recipe softmax|top1)");
  std::set<int64_t> held;
  if (train.contains("held_out_episodes") && train["held_out_episodes"].is_array())
    for (const auto& e : train["held_out_episodes"]) held.insert(e.get<int64_t>());
  const bool same_sft =
      fs::weakly_canonical(sft) == fs::weakly_canonical(train.value("sft", std::string("/nonexistent")));
  std::vector<EvalExample> eval;
  std::string line;
  size_t n = 0;
  while (std::getline(meta_in, line)) {
    if (line.empty()) continue;
    if (n >= examples.size()) return Status::Corrupt(sft + "/examples.jsonl has more lines than messages.jsonl");
    auto j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.is_object()) return Status::Corrupt(sft + "/examples.jsonl:" + std::to_string(n + 1));
    EvalExample e;
    e.ex = examples[n++];
    e.abstain = j.value("abstain", false);
    for (const auto& a : j.value("best_aspects", nlohmann::json::array())) e.best.insert(a.get<std::string>());
    if (j.contains("captions") && j["captions"].is_object())
      for (auto& [a, t] : j["captions"].items()) e.captions[a] = t.get<std::string>();
    // A different SFT directory (other episodes) is all held out; the training one only its
    // held-out episodes, unless --all.
    if (o.all_examples || !same_sft || held.count(e.ex.episode)) eval.push_back(std::move(e));
  }
  if (eval.empty())
    return Status::InvalidArgument("nothing to evaluate: the checkpoint holds out no episode of " + sft +
                                   " (train with --holdout-every N, or pass --all or another --sft)");
  Scored seen, para;
  for (const auto& e : eval) {
    DEMIAN_ASSIGN_OR_RETURN(auto images, LoadImages(e.ex.images));
    DEMIAN_ASSIGN_OR_RETURN(auto g, ins->Answer(e.ex.task, images));
    Score(seen, e, g);
    DEMIAN_ASSIGN_OR_RETURN(auto gp, ins->Answer(ParaphraseTask(e.ex.task), images));
    Score(para, e, gp);
  }
  nlohmann::json out = seen.ToJson();
  out["paraphrased"] = para.ToJson();
  out["checkpoint"] = o.checkpoint;
  out["step"] = ins->step();
  out["sft"] = sft;
  out["held_out_episodes"] = held.size();
  out["recipe"] = train.value("recipe", "");
  return out;
}

}  // namespace demian::learned_instructor
