#include "rollout/outcome_files.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>

#include <fmt/format.h>

#include "common/file.h"

namespace demian::rollout {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

namespace {

constexpr const char* kHeader = "task,condition,seed,episode,success,phases_reached,steps\n";

// The second field of one of our CSV rows (every field but the numbers is quoted).
std::string ConditionOf(const std::string& row) {
  size_t i = 0;
  auto field = [&]() {
    std::string out;
    if (i < row.size() && row[i] == '"') {
      for (++i; i < row.size(); ++i) {
        if (row[i] == '"' && i + 1 < row.size() && row[i + 1] == '"') {
          out += '"';
          ++i;
        } else if (row[i] == '"') {
          ++i;
          break;
        } else {
          out += row[i];
        }
      }
    } else {
      while (i < row.size() && row[i] != ',') out += row[i++];
    }
    if (i < row.size() && row[i] == ',') ++i;
    return out;
  };
  field();
  return field();
}

std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}
std::string CsvRow(const EpisodeOutcome& o) {
  return fmt::format("{},{},{},{},{},{},{}\n", Quote(o.spec.text), Quote(o.condition), o.spec.seed, o.spec.episode,
                     o.success ? 1 : 0, o.spec.composite ? std::to_string(o.phases_reached) : "", o.steps);
}
Json JsonLine(const EpisodeOutcome& o) {
  Json j;
  j["task"] = o.spec.text;
  j["task_name"] = o.spec.name;
  j["condition"] = o.condition;
  j["seed"] = o.spec.seed;
  j["episode"] = o.spec.episode;
  j["success"] = o.success;
  j["phases"] = o.spec.phases.size();
  j["phases_reached"] = o.phases_reached;
  j["steps"] = o.steps;
  j["step_limit"] = o.spec.step_limit;
  j["prompts"] = Json::array();
  for (const auto& [step, p] : o.prompts) j["prompts"].push_back({{"step", step}, {"prompt", p}});
  j["wall_s"] = std::round(o.wall_s * 1e4) / 1e4;
  j["requests"] = o.latency_ms.size();
  std::vector<double> l = o.latency_ms;
  std::sort(l.begin(), l.end());
  double mean = 0;
  for (double v : l) mean += v;
  if (!l.empty()) mean /= l.size();
  auto r3 = [](double v) { return std::round(v * 1000) / 1000; };
  j["latency_ms"] = {{"mean", r3(mean)}, {"p50", r3(l.empty() ? 0 : l[l.size() / 2])}, {"max", r3(l.empty() ? 0 : l.back())}};
  j["render_s"] = r3(o.render_s);
  j["physics_s"] = r3(o.physics_s);
  j["error"] = o.error.empty() ? Json(nullptr) : Json(o.error);
  j["attempts"] = o.attempts;
  j["progress"] = o.progress;
  j["layout"] = o.layout;
  if (!o.retry_reason.empty()) j["retry_reason"] = o.retry_reason;
  if (!o.video.empty()) j["video"] = o.video;
  return j;
}

}  // namespace

Result<std::unique_ptr<OutcomeFiles>> OutcomeFiles::Open(const std::string& csv, const std::string& jsonl, bool append,
                                          const std::vector<std::string>& conditions) {
  auto s = std::unique_ptr<OutcomeFiles>(new OutcomeFiles);
  s->csv_path_ = csv;
  s->jsonl_path_ = jsonl;
  if (append && fs::exists(csv)) DEMIAN_RETURN_IF_ERROR(s->ReadPrior(conditions));
  s->csv_.open(csv, std::ios::trunc);
  s->jsonl_.open(jsonl, std::ios::trunc);
  if (!s->csv_ || !s->jsonl_) return Status::Io("cannot create " + csv + " or " + jsonl);
  s->csv_ << kHeader << s->prior_csv_;
  s->csv_.flush();
  s->jsonl_ << s->prior_jsonl_;
  s->jsonl_.flush();
  return s;
}

void OutcomeFiles::Add(EpisodeOutcome o) {
  std::lock_guard lock(mu_);
  csv_ << CsvRow(o);
  csv_.flush();
  jsonl_ << JsonLine(o).dump() << "\n";
  jsonl_.flush();
  done_.push_back(std::move(o));
}

Status OutcomeFiles::Finish() {
  std::lock_guard lock(mu_);
  csv_.close();
  jsonl_.close();
  std::sort(done_.begin(), done_.end(),
            [](const EpisodeOutcome& a, const EpisodeOutcome& b) { return a.spec.index < b.spec.index; });
  std::string csv = kHeader + prior_csv_, jsonl = prior_jsonl_;
  for (const auto& o : done_) {
    csv += CsvRow(o);
    jsonl += JsonLine(o).dump() + "\n";
  }
  DEMIAN_RETURN_IF_ERROR(WriteFileAtomically(csv_path_, csv));
  return WriteFileAtomically(jsonl_path_, jsonl);
}

std::vector<Json> OutcomeFiles::Lines() const {
  std::vector<Json> out;
  std::istringstream in(prior_jsonl_);
  for (std::string line; std::getline(in, line);) {
    Json j = Json::parse(line, nullptr, false);
    if (j.is_object()) out.push_back(std::move(j));
  }
  for (const auto& o : done_) out.push_back(JsonLine(o));
  return out;
}

Status OutcomeFiles::ReadPrior(const std::vector<std::string>& conditions) {
  std::ifstream in(csv_path_);
  std::string line;
  if (!std::getline(in, line) || line + "\n" != kHeader)
    return Status::InvalidArgument(csv_path_ + ": --append needs a results file written by demian eval (header " +
                                   std::string(kHeader, std::strlen(kHeader) - 1) + ")");
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    const std::string c = ConditionOf(line);
    if (std::find(conditions.begin(), conditions.end(), c) != conditions.end())
      return Status::InvalidArgument(csv_path_ + " already holds condition '" + c +
                                     "'; --append adds other conditions (write to another --out to rerun it)");
    prior_csv_ += line + "\n";
  }
  std::ifstream log(jsonl_path_);
  for (std::string l; std::getline(log, l);)
    if (!l.empty()) prior_jsonl_ += l + "\n";
  return Status::Ok();
}

std::string JsonlPathFor(const std::string& csv) {
  fs::path p(csv);
  return (p.parent_path() / (p.stem().string() + ".jsonl")).string();
}

std::string AttentionPathFor(const std::string& csv) {
  fs::path p(csv);
  return (p.parent_path() / (p.stem().string() + ".attention.json")).string();
}

Json AttentionJson(const EvalOptions& o, const std::vector<EpisodeOutcome>& outcomes) {
  Json episodes = Json::array();
  for (const auto& out : outcomes) {
    Json e = {{"task", out.spec.text}, {"task_name", out.spec.name}, {"condition", out.condition},
              {"seed", out.spec.seed}, {"episode", out.spec.episode}, {"success", out.success}};
    e["step"] = out.attention_step >= 0 ? Json(out.attention_step) : Json(nullptr);
    e["prompt"] = out.attention_step >= 0 ? Json(out.attention_prompt) : Json(nullptr);
    if (!out.attention) {
      e["attention"] = nullptr;
    } else {
      const AttentionReply& a = *out.attention;
      const size_t n = a.tokens.size();
      Json per_head = Json::array();
      for (int l = 0; l < a.layers; ++l) {
        Json layer = Json::array();
        for (int h = 0; h < a.heads; ++h) {
          const size_t at = (static_cast<size_t>(l) * a.heads + h) * n;
          layer.push_back(std::vector<float>(a.per_head.begin() + at, a.per_head.begin() + at + n));
        }
        per_head.push_back(layer);
      }
      e["attention"] = {{"tokens", a.tokens}, {"kinds", a.kinds}, {"layers", a.layers},
                        {"heads", a.heads},   {"mean", a.mean},   {"per_head", per_head}};
    }
    episodes.push_back(e);
  }
  return {{"attention_at", o.attention_at}, {"policy", o.policy}, {"episodes", episodes}};
}

}  // namespace demian::rollout
