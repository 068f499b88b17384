#include "results/frontier.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "annotate/cost.h"
#include "common/text.h"
#include "store/store.h"

namespace demian::results {
namespace {

Result<double> ParseNumber(const std::string& text, const std::string& what) {
  // FLOPs span 1e15..1e25: a double, not an exact Ratio (whose range ends near 9e18).
  char* end = nullptr;
  double v = std::strtod(text.c_str(), &end);
  while (end && (*end == ' ' || *end == '\t' || *end == '\r')) ++end;
  if (text.empty() || end == text.c_str() || *end != '\0' || !std::isfinite(v))
    return Status::InvalidArgument(what + ": '" + text + "' is not a number");
  return v;
}

Status AddPoint(std::map<std::string, Curve>& by_condition, std::vector<std::string>& order,
                const std::map<std::string, std::string>& row, const std::string& where, Units units) {
  auto get = [&](std::initializer_list<const char*> keys) -> std::string {
    for (const char* k : keys) {
      auto it = row.find(k);
      if (it != row.end() && !it->second.empty()) return it->second;
    }
    return "";
  };
  std::string condition = get({"condition"});
  std::string flops_text = get({"training_flops", "flops", "compute"});
  std::string success_text = get({"success", "sr"});
  if (condition.empty() || flops_text.empty() || success_text.empty())
    return Status::InvalidArgument(where + ": needs condition, training_flops and success");
  DEMIAN_ASSIGN_OR_RETURN(double flops, ParseNumber(flops_text, where + ": training_flops"));
  DEMIAN_ASSIGN_OR_RETURN(double success, ParseNumber(success_text, where + ": success"));
  if (units == Units::kPercent) success /= 100.0;
  if (flops <= 0) return Status::InvalidArgument(where + ": training_flops must be positive (plotted on a log axis)");
  if (success < 0 || success > 1)
    return Status::InvalidArgument(where + ": success " + success_text +
                                   " is outside [0,1] (pass --units percent if the file holds percent)");
  std::string c = CanonicalCondition(condition);
  if (!by_condition.count(c)) order.push_back(c);
  Curve& curve = by_condition[c];
  curve.condition = c;
  for (const auto& p : curve.points)
    if (p.flops == flops) return Status::InvalidArgument(where + ": a second point for " + c + " at " + flops_text + " FLOPs");
  curve.points.push_back({flops, success});
  return Status::Ok();
}

Curves Finish(std::map<std::string, Curve>& by_condition, const std::vector<std::string>& order) {
  Curves out;
  for (const auto& c : order) {
    Curve curve = by_condition[c];
    std::sort(curve.points.begin(), curve.points.end(), [](auto& a, auto& b) { return a.flops < b.flops; });
    out.curves.push_back(curve);
  }
  return out;
}

}  // namespace

Result<Curves> ParseCurvesCsv(std::string_view text, std::string_view name, Units units) {
  DEMIAN_ASSIGN_OR_RETURN(CsvTable table, ParseCsv(text, name));
  if (table.rows.size() < 2) return Status::InvalidArgument(std::string(name) + ": no data rows");
  std::vector<std::string> header;
  for (const auto& h : table.rows[0]) header.push_back(Lower(h));
  std::map<std::string, Curve> by_condition;
  std::vector<std::string> order;
  for (size_t r = 1; r < table.rows.size(); ++r) {
    std::string where = std::string(name) + ":" + std::to_string(table.line_of_row[r]);
    if (table.rows[r].size() != header.size())
      return Status::Corrupt(where + ": " + std::to_string(table.rows[r].size()) + " fields, the header has " +
                             std::to_string(header.size()));
    std::map<std::string, std::string> row;
    for (size_t c = 0; c < header.size(); ++c) row[header[c]] = table.rows[r][c];
    DEMIAN_RETURN_IF_ERROR(AddPoint(by_condition, order, row, where, units));
  }
  return Finish(by_condition, order);
}

Result<Curves> LoadCurves(const std::string& path, Units units) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path + ": cannot open curves file");
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  if (text.size() > (64u << 20)) return Status::InvalidArgument(path + ": larger than 64 MiB");
  if (!path.ends_with(".jsonl") && !path.ends_with(".json")) return ParseCurvesCsv(text, path, units);
  std::map<std::string, Curve> by_condition;
  std::vector<std::string> order;
  std::istringstream lines(text);
  std::string line;
  size_t n = 0;
  while (std::getline(lines, line)) {
    ++n;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::string where = path + ":" + std::to_string(n);
    nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.is_object()) return Status::Corrupt(where + ": expected one JSON object per line");
    std::map<std::string, std::string> row;
    for (auto it = j.begin(); it != j.end(); ++it)
      row[Lower(it.key())] = it.value().is_string() ? it.value().get<std::string>() : it.value().dump();
    DEMIAN_RETURN_IF_ERROR(AddPoint(by_condition, order, row, where, units));
  }
  if (order.empty()) return Status::InvalidArgument(path + ": no data rows");
  return Finish(by_condition, order);
}

Result<FrontierResult> ComputeFrontier(const Curves& curves, const FrontierOptions& options) {
  if (!(options.annotation_flops >= 0) || !std::isfinite(options.annotation_flops))
    return Status::InvalidArgument("annotation FLOPs must be a non-negative number");
  const Curve* baseline = nullptr;
  const Curve* annotated = nullptr;
  std::string base_name = CanonicalCondition(options.baseline);
  std::vector<std::string> others;
  for (const auto& c : curves.curves) {
    if (c.condition == base_name) baseline = &c;
    else others.push_back(c.condition);
  }
  if (!baseline) return Status::InvalidArgument("the curves have no '" + base_name + "' condition");
  if (!options.annotated.empty()) {
    std::string want = CanonicalCondition(options.annotated);
    for (const auto& c : curves.curves)
      if (c.condition == want) annotated = &c;
    if (!annotated) return Status::InvalidArgument("the curves have no '" + want + "' condition");
  } else {
    if (others.size() != 1) {
      std::string list;
      for (auto& o : others) list += (list.empty() ? "" : ", ") + o;
      return Status::InvalidArgument("expected exactly one annotated condition besides the baseline, found " +
                                     std::to_string(others.size()) + (list.empty() ? "" : " (" + list + ")") +
                                     ": name it with --annotated");
    }
    for (const auto& c : curves.curves)
      if (c.condition == others.front()) annotated = &c;
  }
  FrontierResult r;
  r.baseline = *baseline;
  r.annotated = *annotated;
  r.annotation_flops = options.annotation_flops;
  for (auto& p : r.annotated.points) p.flops += options.annotation_flops;

  // The earliest point attaining the best success: where the baseline first gets there.
  r.baseline_best_flops = r.baseline.points.front().flops;
  r.baseline_best = r.baseline.points.front().success;
  for (const auto& p : r.baseline.points)
    if (p.success > r.baseline_best) {
      r.baseline_best = p.success;
      r.baseline_best_flops = p.flops;
    }
  r.annotated_best_flops = r.annotated.points.front().flops;
  r.annotated_best = r.annotated.points.front().success;
  for (const auto& p : r.annotated.points)
    if (p.success > r.annotated_best) {
      r.annotated_best = p.success;
      r.annotated_best_flops = p.flops;
    }

  // A tolerance of 1e-12 keeps a printed-equal value (0.40 vs 0.4000000000001) a match.
  const double target = r.baseline_best - 1e-12;
  const auto& pts = r.annotated.points;
  for (size_t i = 0; i < pts.size(); ++i) {
    if (pts[i].success < target) continue;
    r.matched = true;
    if (i == 0) {
      r.match_flops = pts[0].flops;
    } else {
      const auto& a = pts[i - 1];
      const auto& b = pts[i];
      double t = (r.baseline_best - a.success) / (b.success - a.success);
      t = std::clamp(t, 0.0, 1.0);
      r.match_flops = std::pow(10.0, std::log10(a.flops) + t * (std::log10(b.flops) - std::log10(a.flops)));
    }
    break;
  }
  if (r.matched) {
    r.saving_flops = r.baseline_best_flops - r.match_flops;
    r.saving_percent = 100.0 * r.saving_flops / r.baseline_best_flops;
  }
  return r;
}

nlohmann::json FrontierToJson(const FrontierResult& r) {
  auto curve = [](const Curve& c) {
    nlohmann::json pts = nlohmann::json::array();
    for (const auto& p : c.points) pts.push_back({{"flops", p.flops}, {"success", p.success}});
    return nlohmann::json{{"condition", c.condition}, {"points", pts}};
  };
  nlohmann::json j;
  j["baseline"] = curve(r.baseline);
  j["annotated_charged"] = curve(r.annotated);
  j["annotation_flops"] = r.annotation_flops;
  j["baseline_best"] = {{"success", r.baseline_best}, {"flops", r.baseline_best_flops}};
  j["annotated_best"] = {{"success", r.annotated_best}, {"flops", r.annotated_best_flops}};
  j["matched"] = r.matched;
  if (r.matched) {
    j["match_flops"] = r.match_flops;
    j["saving_flops"] = r.saving_flops;
    j["saving_percent"] = r.saving_percent;
  }
  j["summary"] = FrontierSummary(r);
  j["interpolation"] = "piecewise linear in log10(FLOPs) between measured points";
  return j;
}

std::string FrontierSummary(const FrontierResult& r) {
  char best[16];
  std::snprintf(best, sizeof best, "%.2f", r.baseline_best);
  std::string s = r.annotated.condition + " vs " + r.baseline.condition + ": baseline best " + best + " at " +
                  Sci(r.baseline_best_flops) + " FLOPs; ";
  if (!r.matched) {
    char ab[16];
    std::snprintf(ab, sizeof ab, "%.2f", r.annotated_best);
    return s + "the annotated run (incl. " + Sci(r.annotation_flops) + " annotation FLOPs) never reaches it (best " + ab +
           " at " + Sci(r.annotated_best_flops) + " FLOPs)";
  }
  char pct[32];
  std::snprintf(pct, sizeof pct, "%.0f%%", std::fabs(r.saving_percent));
  s += "the annotated run matches it at " + Sci(r.match_flops) + " FLOPs incl. " + Sci(r.annotation_flops) +
       " annotation FLOPs: ";
  if (r.saving_flops >= 0) return s + pct + " less compute, saving " + Sci(r.saving_flops) + " FLOPs";
  return s + pct + " more compute (" + Sci(-r.saving_flops) + " FLOPs more)";
}

double CallFlops(double active_params, double tokens_in, double tokens_out) {
  return 2.0 * active_params * (tokens_in + tokens_out);
}

Result<StoreFlops> AnnotationFlopsFromStore(const std::string& store_path, const std::string& models_json) {
  if (!std::filesystem::exists(store_path)) return Status::NotFound(store_path + ": no such annotation store");
  DEMIAN_ASSIGN_OR_RETURN(auto models, annotate::LoadModelTable(models_json));
  DEMIAN_ASSIGN_OR_RETURN(auto store, store::Store::OpenReadOnly(store_path));
  DEMIAN_ASSIGN_OR_RETURN(auto runs, store.TokenTotals());
  std::map<std::string, StoreFlops::PerModel> by_model;  // the same model under several backends adds up
  for (const auto& run : runs) {
    auto& m = by_model[run.model];
    m.model = run.model;
    m.calls += run.annotations;
    m.tokens_in += run.tokens_in;
    m.tokens_out += run.tokens_out;
  }
  StoreFlops out;
  for (auto& [name, m] : by_model) {
    if (m.tokens_in + m.tokens_out == 0) continue;  // e.g. the embedded kinematic backend spends no VLM tokens
    // A model is found by its key or one of its "aliases" (served names differ), case-insensitively.
    const annotate::ModelInfo* info = models.Find(m.model);
    if (!info)
      return Status::InvalidArgument("model '" + m.model + "' used in " + store_path + " has no active_params in " +
                                     models_json);
    m.active_params = info->active_params;
    m.flops = CallFlops(m.active_params, static_cast<double>(m.tokens_in), static_cast<double>(m.tokens_out));
    out.flops += m.flops;
    out.models.push_back(m);
  }
  return out;
}

}  // namespace demian::results
