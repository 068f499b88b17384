// report_render.cc — a Report (report.h) as Markdown, LaTeX, CSV and JSON.
#include "results/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "results/report_text.h"

namespace demian::results {

using text::AddCounts;
using text::ArchLabel;
using text::CountsCell;
using text::CsvField;
using text::Display;
using text::DisplaySigned;
using text::Join;
using text::LatexEscape;
using text::LegendLine;
using text::MdEscape;

namespace {

std::string Marked(const ReportCell& cell, const char* u_open, const char* u_close, const char* b_open,
                   const char* b_close) {
  std::string s = Display(cell.value);
  if (!cell.value) return s;
  if (cell.underline) s = u_open + s + u_close;
  if (cell.bold) s = b_open + s + b_close;
  return s;
}

// A double as the report prints signed values: "+.47", "-.05", "+1.00".
std::string SignedShort(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%+.2f", std::abs(v) < 0.005 ? 0.0 : v);
  std::string s = buf;
  if (s.size() > 2 && s[1] == '0' && s[2] == '.') s.erase(1, 1);
  return s;
}

// "+.80 [+.47, +.80]": the paired difference (rounded half up, as every value) and its 95%
// interval rounded outwards, so the printed interval holds the printed difference.
std::string PairedText(const PairedComparison& p) {
  const double low = std::floor(p.low * 100 + 1e-9) / 100, high = std::ceil(p.high * 100 - 1e-9) / 100;
  return FormatSigned(p.difference) + " [" + SignedShort(low) + ", " + SignedShort(high) + "]";
}

// What may be said of a paired difference: only an interval that excludes 0 is a difference.
std::string PairedVerdict(const PairedComparison& p) {
  if (!p.Detectable()) return "no detectable difference";
  return p.low > 0 ? "higher than Baseline" : "lower than Baseline";
}

std::string PValue(double p) {
  char buf[32];
  if (p < 0.001) std::snprintf(buf, sizeof buf, "p < 0.001");
  else std::snprintf(buf, sizeof buf, "p = %.3f", p);
  return buf;
}

bool AnyPaired(const Report& report) {
  for (const auto& b : report.blocks) {
    for (const auto& r : b.rows)
      for (const auto& cell : r.cells) if (cell.paired) return true;
    for (const auto& cell : b.oracle.cells) if (cell.paired) return true;
  }
  return false;
}

// The headline column whose paired difference Table 1 shows beside each row, or -1.
int PairedHeadline(const Report& report) {
  for (const auto& b : report.blocks) {
    if (b.headline < 0) continue;
    for (const auto& r : b.rows)
      if (r.cells[b.headline].paired) return b.headline;
  }
  return -1;
}

std::string Legend(const Report& report) {
  std::vector<std::pair<std::string, std::string>> named;
  for (const auto& c : report.columns)
    if (c.from.size() == 1 && c.header != c.name) named.push_back({c.header, c.name});
  return LegendLine(named);
}

bool HasGroups(const std::vector<SuiteColumn>& cols) {
  for (const auto& c : cols)
    if (!c.group.empty()) return true;
  return false;
}

std::string ColumnLabel(const SuiteColumn& c) {
  if (c.group.empty()) return c.header;
  return c.header.empty() ? c.group : c.group + " " + c.header;
}

}  // namespace

std::string ReportToMarkdown(const Report& report) {
  const auto& cols = report.columns;
  std::ostringstream out;
  if (!report.suite.title.empty()) out << "### " << report.suite.title << "\n\n";
  const int beside = PairedHeadline(report);  // a column of paired differences beside the rows
  out << "| Condition |";
  for (const auto& c : cols) out << " " << MdEscape(ColumnLabel(c)) << " |";
  if (beside >= 0) out << " " << MdEscape(ColumnLabel(cols[beside])) << " vs Baseline, paired [95%] |";
  out << "\n|---|";
  for (size_t i = 0; i < cols.size(); ++i) out << "---:|";
  if (beside >= 0) out << "---|";
  out << "\n";
  auto row_line = [&](const ReportRow& r, bool marks) {
    out << "| " << MdEscape(r.label) << " |";
    for (const auto& cell : r.cells) out << " " << (marks ? Marked(cell, "_", "_", "**", "**") : Display(cell.value)) << " |";
    if (beside >= 0) {
      const auto& p = r.cells[beside].paired;
      out << " " << (p ? PairedText(*p) + ", " + PairedVerdict(*p) : std::string("—")) << " |";
    }
    out << "\n";
  };
  for (const auto& b : report.blocks) {
    if (report.blocks.size() > 1 || !b.architecture.empty()) {
      out << "| **" << MdEscape(ArchLabel(b.architecture)) << "** |";
      for (size_t i = 0; i < cols.size() + (beside >= 0 ? 1 : 0); ++i) out << " |";
      out << "\n";
    }
    for (const auto& r : b.rows) row_line(r, true);
    row_line(b.oracle, false);
  }
  out << "\n_underline_ = per-column best among the five training-time rows; **bold** = best including "
         "w/ instructor (a column where every contender prints the same value is not marked); the oracle row is "
         "the column-wise max over the five training-time rows.";
  if (beside >= 0)
    out << " The last column is each row's paired difference from Baseline on the same episodes (same task, "
           "layout seed and episode) with its 95% interval, by an "
        << kPairedMethod << "; \"no detectable difference\" = the interval covers 0.";
  out << "\n";
  out << Legend(report);

  // Deltas and comparisons.
  out << "\n#### Differences\n\n| Block | Comparison |";
  for (const auto& c : cols) out << " " << MdEscape(ColumnLabel(c)) << " |";
  out << "\n|---|---|";
  for (size_t i = 0; i < cols.size(); ++i) out << "---:|";
  out << "\n";
  for (const auto& b : report.blocks) {
    auto line = [&](const std::string& name, const std::vector<std::optional<Ratio>>& v) {
      out << "| " << MdEscape(ArchLabel(b.architecture)) << " | " << MdEscape(name) << " |";
      for (const auto& x : v) out << " " << DisplaySigned(x) << " |";
      out << "\n";
    };
    for (const auto& r : b.rows) {
      if (r.condition == "baseline") continue;
      std::vector<std::optional<Ratio>> d;
      for (const auto& cell : r.cells) d.push_back(cell.delta);
      line(r.label + " - Baseline", d);
    }
    std::vector<std::optional<Ratio>> d;
    for (const auto& cell : b.oracle.cells) d.push_back(cell.delta);
    line("oracle - Baseline", d);
    for (const auto& cmp : b.comparisons) line(cmp.name, cmp.values);
  }
  out << "\n";
  for (const auto& b : report.blocks) {
    if (b.headline < 0) continue;
    std::vector<std::string> names;
    for (const auto& a : b.best_fixed) names.push_back(DisplayCondition(a));
    out << "- " << ArchLabel(b.architecture) << " (" << cols[b.headline].header << "): best fixed aspect "
        << (names.empty() ? "—" : Join(names, " = ")) << " " << Display(b.best_fixed_value) << "; oracle "
        << Display(b.oracle.cells[b.headline].value) << "; oracle - best fixed " << DisplaySigned(b.oracle_gap) << "\n";
  }
  if (AnyPaired(report)) {
    out << "\n#### Paired differences from Baseline (95%)\n\nEach cell: the row's success rate minus "
           "Baseline's on the episodes both ran (same task, layout seed and episode), and its 95% interval, by an "
        << kPairedMethod
        << ". n.d. = no detectable difference: the interval covers 0, so the data do not tell the two apart. "
           "Summary columns pool their tasks' episode pairs; the oracle's cells use the episodes of the row it "
           "took, chosen on these same episodes (optimistic by construction).\n\n| Block | Row |";
    for (const auto& c : cols) out << " " << MdEscape(ColumnLabel(c)) << " |";
    out << "\n|---|---|";
    for (size_t i = 0; i < cols.size(); ++i) out << "---:|";
    out << "\n";
    for (const auto& b : report.blocks) {
      auto line = [&](const ReportRow& r) {
        out << "| " << MdEscape(ArchLabel(b.architecture)) << " | " << MdEscape(r.label) << " |";
        for (const auto& cell : r.cells) {
          if (!cell.paired) { out << " — |"; continue; }
          out << " " << PairedText(*cell.paired) << (cell.paired->Detectable() ? "" : " n.d.") << " |";
        }
        out << "\n";
      };
      for (const auto& r : b.rows)
        if (r.condition != "baseline") line(r);
      line(b.oracle);
    }
    out << "\n";
    for (const auto& b : report.blocks) {
      int h = b.headline >= 0 ? b.headline : static_cast<int>(cols.size()) - 1;
      auto verdict = [&](const ReportRow& r) {
        const auto& p = r.cells[h].paired;
        if (!p) return;
        out << "- " << ArchLabel(b.architecture) << ", " << r.label << " vs Baseline (" << ColumnLabel(cols[h])
            << "): " << PairedText(*p) << " over " << p->pairs << " paired episodes (" << p->better
            << " better, " << p->worse << " worse; " << PValue(p->p_value) << "): " << PairedVerdict(*p) << "\n";
      };
      for (const auto& r : b.rows)
        if (r.condition != "baseline") verdict(r);
      verdict(b.oracle);
    }
  }
  bool any_counts = false;
  for (const auto& b : report.blocks)
    for (const auto& r : b.rows)
      for (const auto& cell : r.cells) any_counts |= cell.trials.has_value();
  if (any_counts) {
    out << "\n#### Episodes and 95% Wilson intervals\n\nsuccesses/episodes [low, high] per cell; summary columns pool "
           "their tasks' episodes.\n\n| Block | Condition |";
    for (const auto& c : cols) out << " " << MdEscape(ColumnLabel(c)) << " |";
    out << "\n|---|---|";
    for (size_t i = 0; i < cols.size(); ++i) out << "---:|";
    out << "\n";
    for (const auto& b : report.blocks)
      for (const auto& r : b.rows) {
        out << "| " << MdEscape(ArchLabel(b.architecture)) << " | " << MdEscape(r.label) << " |";
        for (const auto& cell : r.cells) {
          if (!cell.trials) {
            out << " — |";
            continue;
          }
          out << CountsCell(*cell.successes, *cell.trials);
        }
        out << "\n";
      }
  }
  if (!report.warnings.empty()) {
    out << "\n#### Warnings\n\n";
    for (const auto& w : report.warnings) out << "- " << MdEscape(w) << "\n";
  }
  return out.str();
}

std::string ReportToLatex(const Report& report) {
  const auto& cols = report.columns;
  std::ostringstream out;
  size_t n = cols.size() + 1;
  out << "% generated by demian report (suite " << report.suite.name << "); needs \\usepackage{booktabs}\n";
  out << "\\begin{tabular}{@{}l *{" << cols.size() << "}{c}@{}}\n\\toprule\n";
  if (HasGroups(cols)) {
    // One \multicolumn per run of columns sharing a group.
    size_t i = 0;
    std::string rules;
    while (i < cols.size()) {
      size_t j = i;
      while (j + 1 < cols.size() && cols[j + 1].group == cols[i].group) ++j;
      out << " & \\multicolumn{" << (j - i + 1) << "}{c}{" << LatexEscape(cols[i].group) << "}";
      if (!cols[i].group.empty())
        rules += " \\cmidrule(lr){" + std::to_string(i + 2) + "-" + std::to_string(j + 2) + "}";
      i = j + 1;
    }
    out << " \\\\\n" << rules << "\n";
  }
  out << "Annotation aspect";
  for (const auto& c : cols) out << " & " << LatexEscape(c.header);
  out << " \\\\\n\\midrule\n";
  for (const auto& b : report.blocks) {
    if (report.blocks.size() > 1 || !b.architecture.empty())
      out << "\\multicolumn{" << n << "}{@{}l}{\\textbf{" << LatexEscape(ArchLabel(b.architecture)) << "}} \\\\\n";
    bool separated = false;
    for (const auto& r : b.rows) {
      if (!IsTrainingCondition(r.condition) && !separated) {
        out << "\\midrule\n";
        separated = true;
      }
      out << LatexEscape(r.label);
      for (const auto& cell : r.cells) out << " & " << Marked(cell, "\\underline{", "}", "\\textbf{", "}");
      out << " \\\\\n";
    }
    out << LatexEscape(b.oracle.label);
    for (const auto& cell : b.oracle.cells) out << " & " << Display(cell.value);
    out << " \\\\\n";
    if (&b != &report.blocks.back()) out << "\\midrule\n";
  }
  out << "\\bottomrule\n\\end{tabular}\n";
  return out.str();
}

std::string ReportToCsv(const Report& report) {
  std::ostringstream out;
  out << "architecture,row,column,value,display,underline,bold,delta_vs_baseline\n";
  for (const auto& b : report.blocks) {
    auto emit = [&](const std::string& row, const std::vector<ReportCell>& cells) {
      for (size_t c = 0; c < cells.size(); ++c) {
        const auto& cell = cells[c];
        out << CsvField(b.architecture) << "," << CsvField(row) << "," << CsvField(report.columns[c].name) << ","
            << (cell.value ? FormatFixed(*cell.value, 6, true) : "") << "," << (cell.value ? FormatFixed(*cell.value) : "")
            << "," << (cell.underline ? 1 : 0) << "," << (cell.bold ? 1 : 0) << ","
            << (cell.delta ? FormatFixed(*cell.delta, 6, true) : "") << "\n";
      }
    };
    for (const auto& r : b.rows) emit(r.condition, r.cells);
    emit("oracle", b.oracle.cells);
    for (const auto& cmp : b.comparisons) {
      std::vector<ReportCell> cells;
      for (const auto& v : cmp.values) { ReportCell cell; cell.value = v; cells.push_back(cell); }
      emit(cmp.name, cells);
    }
  }
  return out.str();
}

nlohmann::json ReportToJson(const Report& report) {
  nlohmann::json j;
  j["suite"] = report.suite.name;
  nlohmann::json cols = nlohmann::json::array();
  for (const auto& c : report.columns) {
    nlohmann::json cj = {{"name", c.name}, {"header", c.header}, {"group", c.group}};
    if (c.IsSummary()) cj["summary_of"] = c.summary_of; else cj["from"] = c.from;
    cols.push_back(cj);
  }
  j["columns"] = cols;
  if (!report.suite.legend.empty()) {
    nlohmann::json legend = nlohmann::json::array();
    for (const auto& t : report.suite.legend) legend.push_back({{"name", t.name}, {"text", t.text}});
    j["legend"] = legend;
  }
  j["paired_method"] = kPairedMethod;
  auto cell_json = [](const ReportCell& cell) {
    nlohmann::json cj;
    cj["value"] = cell.value ? nlohmann::json(cell.value->ToDouble()) : nlohmann::json(nullptr);
    cj["display"] = Display(cell.value);
    cj["underline"] = cell.underline;
    cj["bold"] = cell.bold;
    cj["delta_vs_baseline"] = cell.delta ? nlohmann::json(cell.delta->ToDouble()) : nlohmann::json(nullptr);
    if (cell.trials) AddCounts(cj, *cell.successes, *cell.trials);
    if (const auto& p = cell.paired) {
      cj["paired"] = {{"difference", p->difference.ToDouble()},
                      {"display", PairedText(*p)},
                      {"ci95", {p->low, p->high}},
                      {"p_value", p->p_value},
                      {"pairs", p->pairs},
                      {"better", p->better},
                      {"worse", p->worse},
                      {"detectable", p->Detectable()},
                      {"verdict", PairedVerdict(*p)}};
    }
    return cj;
  };
  nlohmann::json blocks = nlohmann::json::array();
  for (const auto& b : report.blocks) {
    nlohmann::json bj;
    bj["architecture"] = b.architecture;
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& r : b.rows) {
      nlohmann::json rj = {{"condition", r.condition}, {"label", r.label}};
      for (const auto& cell : r.cells) rj["cells"].push_back(cell_json(cell));
      rows.push_back(rj);
    }
    bj["rows"] = rows;
    nlohmann::json oj = {{"condition", "oracle"}, {"label", b.oracle.label}};
    for (const auto& cell : b.oracle.cells) oj["cells"].push_back(cell_json(cell));
    bj["oracle"] = oj;
    bj["oracle_sources"] = b.oracle_sources;
    nlohmann::json cmps = nlohmann::json::object();
    for (const auto& cmp : b.comparisons) {
      nlohmann::json v = nlohmann::json::array();
      for (const auto& x : cmp.values) v.push_back(x ? nlohmann::json(x->ToDouble()) : nlohmann::json(nullptr));
      cmps[cmp.name] = v;
    }
    bj["comparisons"] = cmps;
    if (b.headline >= 0) {
      bj["headline"] = {{"column", report.columns[b.headline].name},
                        {"best_fixed", b.best_fixed},
                        {"best_fixed_value", b.best_fixed_value ? nlohmann::json(b.best_fixed_value->ToDouble()) : nlohmann::json(nullptr)},
                        {"oracle_gap", b.oracle_gap ? nlohmann::json(b.oracle_gap->ToDouble()) : nlohmann::json(nullptr)}};
    }
    blocks.push_back(bj);
  }
  j["blocks"] = blocks;
  j["warnings"] = report.warnings;
  return j;
}

}  // namespace demian::results
