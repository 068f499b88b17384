// composite.cc — see composite.h.
#include "results/composite.h"

#include <algorithm>
#include <cstdint>
#include <sstream>

#include "results/report_text.h"

namespace demian::results {

using text::AddCounts;
using text::CountsCell;
using text::CsvField;
using text::Display;
using text::LatexEscape;
using text::LegendLine;
using text::MdEscape;

Result<CompositeReport> BuildCompositeReport(const Results& results, const Suite& suite) {
  CompositeReport report;
  report.suite = suite;
  for (const auto& arch : results.Architectures()) {
    CompositeBlock b;
    b.architecture = arch;
    std::vector<std::string> present = results.Conditions(arch);
    for (const auto& c : suite.configurations)
      if (std::find(present.begin(), present.end(), c) != present.end()) b.configurations.push_back(c);
    for (const auto& c : present)
      if (std::find(b.configurations.begin(), b.configurations.end(), c) == b.configurations.end()) b.configurations.push_back(c);
    b.tasks = results.TaskKeys(arch);
    size_t max_phase = 0;
    for (const auto& r : results.records())
      if (r.architecture == arch) max_phase = std::max(max_phase, r.phase_sr.size());
    for (size_t k = 1; k <= max_phase; ++k) b.metrics.push_back("phase-" + std::to_string(k));
    b.metrics.push_back("full-task");
    std::string where = arch.empty() ? std::string() : arch + ": ";
    for (const auto& t : b.tasks)
      for (const auto& c : b.configurations)
        if (!results.Find(arch, t, c)) report.warnings.push_back(where + "task " + t + " has no '" + c + "' row");
    // Successes of metric m (index into phase_sr, or the full task) in a row with episode counts.
    auto successes = [](const Record& r, size_t m, bool full) -> std::optional<std::pair<int64_t, int64_t>> {
      if (!r.trials || *r.trials <= 0 || (!full && m >= r.phase_sr.size())) return std::nullopt;
      const Ratio k = (full ? r.sr : r.phase_sr[m]) * Ratio(*r.trials, 1);
      if (k.den() != 1) return std::nullopt;
      return std::make_pair(k.num(), *r.trials);
    };
    for (size_t m = 0; m < b.metrics.size(); ++m) {
      const bool full = m + 1 == b.metrics.size();
      std::vector<std::optional<std::pair<int64_t, int64_t>>> counts;
      for (const auto& c : b.configurations) {
        std::optional<std::pair<int64_t, int64_t>> pooled = std::make_pair(int64_t{0}, int64_t{0});
        bool any = false;
        for (const auto& t : b.tasks) {
          const Record* r = results.Find(arch, t, c);
          if (!r || (!full && m >= r->phase_sr.size())) continue;
          auto k = successes(*r, m, full);
          any = true;
          if (!k || !pooled) {
            pooled.reset();
            continue;
          }
          pooled->first += k->first;
          pooled->second += k->second;
        }
        counts.push_back(any ? pooled : std::nullopt);
      }
      b.counts.push_back(counts);
    }
    for (const auto& t : b.tasks) {
      std::vector<std::optional<std::pair<int64_t, int64_t>>> row;
      for (const auto& c : b.configurations) {
        const Record* r = results.Find(arch, t, c);
        row.push_back(r ? successes(*r, 0, true) : std::nullopt);
      }
      b.full_counts_by_task.push_back(row);
    }
    for (size_t m = 0; m < b.metrics.size(); ++m) {
      std::vector<std::optional<Ratio>> row;
      for (const auto& c : b.configurations) {
        Ratio sum;
        int64_t count = 0;
        for (const auto& t : b.tasks) {
          const Record* r = results.Find(arch, t, c);
          if (!r) continue;
          bool full = m + 1 == b.metrics.size();
          if (!full && m >= r->phase_sr.size()) continue;
          sum = sum + (full ? r->sr : r->phase_sr[m]);
          ++count;
        }
        row.push_back(count ? std::optional<Ratio>(sum / Ratio(count, 1)) : std::nullopt);
      }
      std::optional<int64_t> best;
      for (const auto& v : row)
        if (v) best = std::max(best.value_or(INT64_MIN), v->RoundedUnits(2));
      std::vector<bool> bold;
      size_t present = 0, at_best = 0;
      for (const auto& v : row) {
        present += v.has_value();
        at_best += v && v->RoundedUnits(2) == best;
      }
      const bool all_tie = present >= 2 && at_best == present;  // nothing stands out: mark none
      for (const auto& v : row) bold.push_back(!all_tie && v && v->RoundedUnits(2) == best);
      b.values.push_back(row);
      b.bold.push_back(bold);
    }
    for (const auto& t : b.tasks) {
      std::vector<std::optional<Ratio>> row;
      for (const auto& c : b.configurations) {
        const Record* r = results.Find(arch, t, c);
        row.push_back(r ? std::optional<Ratio>(r->sr) : std::nullopt);
      }
      b.full_by_task.push_back(row);
    }
    for (const auto& r : results.records())
      if (r.architecture == arch && r.phase_sr.empty())
        report.warnings.push_back(where + "task " + r.TaskKey() + " / " + r.condition +
                                  " has no phase data (phases_reached or phase1.. columns)");
    for (const auto& r : results.records())
      for (size_t k = 0; r.architecture == arch && k < r.phase_sr.size(); ++k) {
        bool ordered = (k == 0 || r.phase_sr[k] <= r.phase_sr[k - 1]);
        if (!ordered)
          report.warnings.push_back(where + r.TaskKey() + " / " + r.condition + ": phase-" + std::to_string(k + 1) +
                                    " success exceeds phase-" + std::to_string(k) + " (milestones are cumulative)");
      }
    report.blocks.push_back(std::move(b));
  }
  if (report.blocks.empty()) return Status::InvalidArgument("no composite results");
  return report;
}

namespace {
std::string MetricLabel(const std::string& m) {
  if (m == "full-task") return "Mean full-task SR";
  return "Mean " + m + " SR";
}
}  // namespace

std::string CompositeToMarkdown(const CompositeReport& report) {
  std::ostringstream out;
  if (!report.suite.title.empty()) out << "### " << report.suite.title << "\n\n";
  for (const auto& b : report.blocks) {
    // A table's header: the first column's name, then one right-aligned column per configuration.
    auto header = [&](const std::string& first) {
      out << "| " << first << " |";
      for (const auto& c : b.configurations) out << " " << MdEscape(c) << " |";
      out << "\n|---|";
      for (size_t i = 0; i < b.configurations.size(); ++i) out << "---:|";
      out << "\n";
    };
    if (!b.architecture.empty()) out << "**" << MdEscape(b.architecture) << "**\n\n";
    header("Metric");
    for (size_t m = 0; m < b.metrics.size(); ++m) {
      out << "| " << MetricLabel(b.metrics[m]) << " |";
      for (size_t c = 0; c < b.configurations.size(); ++c) {
        std::string s = Display(b.values[m][c]);
        out << " " << (b.bold[m][c] ? "**" + s + "**" : s) << " |";
      }
      out << "\n";
    }
    out << "\nFull-task success per task (" << b.tasks.size() << " tasks):\n\n";
    header("Task");
    std::vector<std::pair<std::string, std::string>> named;
    for (size_t t = 0; t < b.tasks.size(); ++t) {
      const std::string label = TaskLabel(report.suite, b.tasks[t]);
      if (label != b.tasks[t]) named.push_back({label, b.tasks[t]});
      out << "| " << MdEscape(label) << " |";
      for (const auto& v : b.full_by_task[t]) out << " " << Display(v) << " |";
      out << "\n";
    }
    out << LegendLine(named);
    out << "\n";
    bool any_counts = false;
    for (const auto& row : b.counts)
      for (const auto& v : row) any_counts |= v.has_value();
    if (any_counts) {
      auto cell = [](const std::optional<std::pair<int64_t, int64_t>>& v) {
        return v ? CountsCell(v->first, v->second) : std::string(" — |");
      };
      out << "Episodes and 95% Wilson intervals (successes/episodes [low, high]; the mean rows pool the tasks' "
             "episodes):\n\n";
      header("Metric");
      for (size_t m = 0; m < b.metrics.size(); ++m) {
        out << "| " << MetricLabel(b.metrics[m]) << " |";
        for (const auto& v : b.counts[m]) out << cell(v);
        out << "\n";
      }
      for (size_t t = 0; t < b.tasks.size(); ++t) {
        out << "| " << MdEscape(TaskLabel(report.suite, b.tasks[t])) << " (full task) |";
        for (const auto& v : b.full_counts_by_task[t]) out << cell(v);
        out << "\n";
      }
      out << "\n";
    }
  }
  if (!report.warnings.empty()) {
    out << "#### Warnings\n\n";
    for (const auto& w : report.warnings) out << "- " << MdEscape(w) << "\n";
  }
  return out.str();
}

std::string CompositeToLatex(const CompositeReport& report) {
  std::ostringstream out;
  out << "% generated by demian report (suite " << report.suite.name << "); needs \\usepackage{booktabs}\n";
  for (const auto& b : report.blocks) {
    if (!b.architecture.empty()) out << "% architecture " << b.architecture << "\n";
    out << "\\begin{tabular}{l *{" << b.configurations.size() << "}{c}}\n\\toprule\nMetric";
    for (const auto& c : b.configurations) out << " & \\texttt{" << LatexEscape(c) << "}";
    out << " \\\\\n\\midrule\n";
    for (size_t m = 0; m < b.metrics.size(); ++m) {
      out << MetricLabel(b.metrics[m]);
      for (size_t c = 0; c < b.configurations.size(); ++c) {
        std::string s = Display(b.values[m][c]);
        out << " & " << (b.bold[m][c] ? "\\textbf{" + s + "}" : s);
      }
      out << " \\\\\n";
    }
    out << "\\bottomrule\n\\end{tabular}\n";
  }
  return out.str();
}

std::string CompositeToCsv(const CompositeReport& report) {
  std::ostringstream out;
  out << "architecture,task,configuration,metric,value,display,bold\n";
  for (const auto& b : report.blocks) {
    for (size_t m = 0; m < b.metrics.size(); ++m)
      for (size_t c = 0; c < b.configurations.size(); ++c) {
        const auto& v = b.values[m][c];
        out << CsvField(b.architecture) << ",(mean)," << CsvField(b.configurations[c]) << "," << b.metrics[m] << ","
            << (v ? FormatFixed(*v, 6, true) : "") << "," << Display(v) << "," << (b.bold[m][c] ? 1 : 0) << "\n";
      }
    for (size_t t = 0; t < b.tasks.size(); ++t)
      for (size_t c = 0; c < b.configurations.size(); ++c) {
        const auto& v = b.full_by_task[t][c];
        out << CsvField(b.architecture) << "," << CsvField(b.tasks[t]) << "," << CsvField(b.configurations[c])
            << ",full-task," << (v ? FormatFixed(*v, 6, true) : "") << "," << Display(v) << ",0\n";
      }
  }
  return out.str();
}

nlohmann::json CompositeToJson(const CompositeReport& report) {
  nlohmann::json j;
  j["suite"] = report.suite.name;
  nlohmann::json blocks = nlohmann::json::array();
  for (const auto& b : report.blocks) {
    nlohmann::json bj = {{"architecture", b.architecture}, {"configurations", b.configurations}, {"metrics", b.metrics},
                         {"tasks", b.tasks}};
    nlohmann::json vals = nlohmann::json::object();
    for (size_t m = 0; m < b.metrics.size(); ++m) {
      nlohmann::json row = nlohmann::json::object();
      for (size_t c = 0; c < b.configurations.size(); ++c) {
        const auto& v = b.values[m][c];
        row[b.configurations[c]] = {{"value", v ? nlohmann::json(v->ToDouble()) : nlohmann::json(nullptr)},
                                    {"display", Display(v)},
                                    {"bold", static_cast<bool>(b.bold[m][c])}};
        if (const auto& k = b.counts[m][c]) AddCounts(row[b.configurations[c]], k->first, k->second);
      }
      vals[b.metrics[m]] = row;
    }
    bj["values"] = vals;
    nlohmann::json per = nlohmann::json::object();
    for (size_t t = 0; t < b.tasks.size(); ++t) {
      nlohmann::json row = nlohmann::json::object();
      for (size_t c = 0; c < b.configurations.size(); ++c) {
        const auto& v = b.full_by_task[t][c];
        row[b.configurations[c]] = v ? nlohmann::json(v->ToDouble()) : nlohmann::json(nullptr);
      }
      per[b.tasks[t]] = row;
    }
    bj["full_task_by_task"] = per;
    blocks.push_back(bj);
  }
  j["blocks"] = blocks;
  j["warnings"] = report.warnings;
  return j;
}

}  // namespace demian::results
