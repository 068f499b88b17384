// `demian report RESULTS [--suite NAME|FILE] [--format md|latex|csv|json] [--svg DIR]`:
// paper-style success-rate tables and plots (see results/report.h, results/suite.h, results/svg.h).
// `demian report --attention FILE [--attention FILE2] [--svg DIR]`: the seed's Figure 3
// (results/attention.h).
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "cli/command.h"
#include "common/file.h"
#include "results/attention.h"
#include "results/composite.h"
#include "results/report.h"
#include "results/svg.h"

namespace demian::cli {
namespace {

std::string FileSafe(const std::string& s) {
  std::string out;
  for (char c : s) out += std::isalnum(static_cast<unsigned char>(c)) || c == '-' ? c : '_';
  return out.empty() ? "all" : out;
}

// demian evaluate-instructor's figures (learned_instructor/instructor.h EvaluateInstructor) as
// Markdown.
Result<std::string> InstructorOfflineMarkdown(const std::string& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) return Status::NotFound(path + ": " + ec.message());
  if (size > (16u << 20)) return Status::InvalidArgument(path + ": too large for instructor figures");
  std::ifstream in(path, std::ios::binary);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("examples"))
    return Status::Corrupt(path + ": not the JSON of demian evaluate-instructor");
  const nlohmann::json empty = nlohmann::json::object();
  const nlohmann::json& para = j.contains("paraphrased") ? j["paraphrased"] : empty;
  auto num = [](const nlohmann::json& o, const char* key, int digits) -> std::string {
    if (!o.contains(key) || !o[key].is_number()) return "—";
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.*f", digits, o[key].get<double>());
    return buf;
  };
  auto ms = [&](const nlohmann::json& o, const char* key) -> std::string {
    return o.contains("latency_ms") ? num(o["latency_ms"], key, 1) : "—";
  };
  auto aspects = [](const nlohmann::json& o) {
    std::string s;
    if (o.contains("answer_aspects") && o["answer_aspects"].is_object())
      for (const auto& [k, v] : o["answer_aspects"].items()) s += (s.empty() ? "" : ", ") + k + " " + v.dump();
    return s.empty() ? std::string("—") : s;
  };
  std::string md = "| Figure | Held-out episodes | Paraphrased task texts |\n|---|---:|---:|\n";
  auto row = [&](const std::string& name, const std::string& a, const std::string& b) {
    md += "| " + name + " | " + a + " | " + b + " |\n";
  };
  row("examples", num(j, "examples", 0), num(para, "examples", 0));
  row("aspect agreement with the reward table's per-task argmax", num(j, "aspect_agreement", 2),
      num(para, "aspect_agreement", 2));
  row("examples that should abstain / abstained", num(j, "should_abstain", 0) + " / " + num(j, "abstained", 0),
      num(para, "should_abstain", 0) + " / " + num(para, "abstained", 0));
  row("abstain precision / recall", num(j, "abstain_precision", 2) + " / " + num(j, "abstain_recall", 2),
      num(para, "abstain_precision", 2) + " / " + num(para, "abstain_recall", 2));
  row("caption exact match", num(j, "exact_match", 2), num(para, "exact_match", 2));
  row("caption ROUGE-L", num(j, "rouge_l", 2), num(para, "rouge_l", 2));
  row("answer latency p50 / p99 (ms)", ms(j, "p50") + " / " + ms(j, "p99"), ms(para, "p50") + " / " + ms(para, "p99"));
  row("answers per aspect", aspects(j), aspects(para));
  md += "\nCheckpoint step " + num(j, "step", 0) + ", recipe " + (j.value("recipe", std::string("?"))) +
        ". With no abstain task in the reward table, abstain precision and recall are undefined (printed 0); "
        "where every aspect ties (e.g. all rewards 0), any choice agrees with the argmax.\n";
  return md;
}

int RunReport(int argc, char** argv) {
  CLI::App app{"Paper-style success-rate tables (Markdown, LaTeX, CSV, JSON) and SVG plots from rollout results"};
  std::string results_path, suite_name, format = "md", svg_dir, units = "fraction";
  std::vector<std::string> attention_files;
  std::string offline_path;
  app.add_option("RESULTS", results_path, "rollout results (CSV or JSONL; per episode, counts or rates)");
  app.add_option("--instructor-offline", offline_path,
                 "instead of RESULTS: demian evaluate-instructor's JSON, as a Markdown table (held-out and "
                 "paraphrased task texts side by side)");
  app.add_option("--attention", attention_files,
                 "instead of RESULTS: attention files of demian eval --attention-at (repeat to compare policies); "
                 "writes attention.svg (the seed's Figure 3) into --svg and a Markdown table");
  app.add_option("--suite", suite_name,
                 "column rules: robocasa, molmospaces, molmospaces-detail, composite, or a suite file "
                 "(default: every task a column plus Avg.)");
  app.add_option("--format", format, "output format")->check(CLI::IsMember({"md", "latex", "csv", "json"}));
  app.add_option("--svg", svg_dir, "write heatmap_<arch>.svg and averages.svg (composite suites: composite_<arch>.svg) into this directory");
  app.add_option("--units", units, "unit of rate values in RESULTS")->check(CLI::IsMember({"fraction", "percent"}));
  DEMIAN_PARSE(app, argc, argv);
  if (!offline_path.empty()) {
    if (!results_path.empty() || !attention_files.empty())
      return Fail("report", Status::InvalidArgument("give one of RESULTS, --attention, --instructor-offline"));
    auto md = InstructorOfflineMarkdown(offline_path);
    if (!md.ok()) return Fail("report", md.status());
    std::fputs(md->c_str(), stdout);
    return 0;
  }
  if (!attention_files.empty()) {
    if (!results_path.empty()) return Fail("report", Status::InvalidArgument("give RESULTS or --attention, not both"));
    std::vector<results::AttentionPanel> panels;
    for (const auto& f : attention_files) {
      auto loaded = results::LoadAttention(f);
      if (!loaded.ok()) return Fail("report", loaded.status());
      panels.insert(panels.end(), loaded->begin(), loaded->end());
    }
    if (!svg_dir.empty()) {
      std::error_code ec;
      std::filesystem::create_directories(svg_dir, ec);
      if (ec) return Fail("report", Status::Io(svg_dir + ": cannot create: " + ec.message()));
      auto path = std::filesystem::path(svg_dir) / "attention.svg";
      Status s = WriteFileAtomically(path, results::AttentionSvg(panels));
      if (!s.ok()) return Fail("report", s);
      std::fprintf(stderr, "demian report: wrote %s\n", path.string().c_str());
    }
    std::fputs(results::AttentionMarkdown(panels).c_str(), stdout);
    return 0;
  }
  if (results_path.empty()) return Fail("report", Status::InvalidArgument("RESULTS is required (or --attention FILE)"));

  results::LoadOptions options;
  options.units = units == "percent" ? results::Units::kPercent : results::Units::kFraction;
  auto results = results::LoadResults(results_path, options);
  if (!results.ok()) return Fail("report", results.status());

  results::Suite suite = results::DefaultSuite();
  if (!suite_name.empty()) {
    auto loaded = results::LoadSuite(suite_name);
    if (!loaded.ok()) return Fail("report", loaded.status());
    suite = *loaded;
  } else {
    bool has_phases = false;
    for (const auto& r : results->records()) has_phases |= !r.phase_sr.empty();
    if (has_phases) {
      suite.kind = "composite";
      suite.name = "composite";
    }
  }
  if (!svg_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(svg_dir, ec);
    if (ec) return Fail("report", Status::Io(svg_dir + ": cannot create: " + ec.message()));
  }

  if (suite.kind == "composite") {
    auto report = results::BuildCompositeReport(*results, suite);
    if (!report.ok()) return Fail("report", report.status().WithContext(results_path));
    for (const auto& w : report->warnings) std::fprintf(stderr, "demian report: warning: %s\n", w.c_str());
    for (size_t b = 0; !svg_dir.empty() && b < report->blocks.size(); ++b) {
      auto path = std::filesystem::path(svg_dir) / ("composite_" + FileSafe(report->blocks[b].architecture) + ".svg");
      Status s = WriteFileAtomically(path, results::CompositeSvg(*report, b));
      if (!s.ok()) return Fail("report", s);
      std::fprintf(stderr, "demian report: wrote %s\n", path.string().c_str());
    }
    std::string text = format == "md" ? results::CompositeToMarkdown(*report)
                       : format == "latex" ? results::CompositeToLatex(*report)
                       : format == "csv" ? results::CompositeToCsv(*report)
                                         : results::CompositeToJson(*report).dump(2) + "\n";
    std::fputs(text.c_str(), stdout);
    return 0;
  }

  results::ReportOptions report_options;
  report_options.units = options.units;
  auto report = results::BuildReport(*results, suite, report_options);
  if (!report.ok()) return Fail("report", report.status().WithContext(results_path));
  for (const auto& w : report->warnings) std::fprintf(stderr, "demian report: warning: %s\n", w.c_str());
  if (!svg_dir.empty()) {
    for (size_t b = 0; b < report->blocks.size(); ++b) {
      auto path = std::filesystem::path(svg_dir) / ("heatmap_" + FileSafe(report->blocks[b].architecture) + ".svg");
      Status s = WriteFileAtomically(path, results::HeatmapSvg(*report, b));
      if (!s.ok()) return Fail("report", s);
      std::fprintf(stderr, "demian report: wrote %s\n", path.string().c_str());
    }
    auto path = std::filesystem::path(svg_dir) / "averages.svg";
    Status s = WriteFileAtomically(path, results::AveragesSvg(*report));
    if (!s.ok()) return Fail("report", s);
    std::fprintf(stderr, "demian report: wrote %s\n", path.string().c_str());
  }
  std::string text = format == "md" ? results::ReportToMarkdown(*report)
                     : format == "latex" ? results::ReportToLatex(*report)
                     : format == "csv" ? results::ReportToCsv(*report)
                                       : results::ReportToJson(*report).dump(2) + "\n";
  std::fputs(text.c_str(), stdout);
  return 0;
}

}  // namespace

DEMIAN_COMMAND("report", "paper-style success-rate tables (md, LaTeX, CSV, JSON) and SVG plots", RunReport);

}  // namespace demian::cli
