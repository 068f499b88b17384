#include "results/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <sstream>

namespace demian::results {
namespace {

std::vector<std::string> OrderedConditions(const std::vector<std::string>& present) {
  std::vector<std::string> order;
  auto add = [&](std::string_view c) {
    if (std::find(present.begin(), present.end(), c) != present.end()) order.emplace_back(c);
  };
  for (auto c : kTrainingConditions) add(c);
  add("instructor");
  add("learned_instructor");
  add("random");
  for (const auto& c : present)
    if (c != "oracle" && std::find(order.begin(), order.end(), c) == order.end()) order.push_back(c);
  return order;
}

std::optional<Ratio> Mean(const std::vector<std::optional<Ratio>>& values) {
  if (values.empty()) return std::nullopt;
  Ratio sum;
  for (const auto& v : values) {
    if (!v) return std::nullopt;
    sum = sum + *v;
  }
  return sum / Ratio(static_cast<int64_t>(values.size()), 1);
}

int ColumnIndex(const std::vector<SuiteColumn>& cols, const std::string& name) {
  for (size_t i = 0; i < cols.size(); ++i)
    if (cols[i].name == name) return static_cast<int>(i);
  return -1;
}

struct Counts {
  std::optional<int64_t> successes, trials;
};

// Episode counts of one condition's row (ReportCell::successes/trials).
std::vector<Counts> RowCounts(const Results& results, const std::string& arch, const std::string& condition,
                              const std::vector<SuiteColumn>& cols) {
  std::vector<Counts> counts(cols.size());
  for (size_t c = 0; c < cols.size(); ++c) {
    int64_t k = 0, n = 0;
    bool all = true;
    auto add = [&](const std::optional<int64_t>& s, const std::optional<int64_t>& t) {
      if (!s || !t) all = false; else { k += *s; n += *t; }
    };
    if (cols[c].IsSummary()) {
      for (const auto& name : cols[c].summary_of) {
        const Counts& part = counts[ColumnIndex(cols, name)];
        add(part.successes, part.trials);
      }
    } else {
      for (const auto& key : cols[c].from) {
        const Record* r = results.Find(arch, key, condition);
        if (r) add(r->successes, r->trials); else all = false;
      }
    }
    if (all && n > 0) counts[c] = {k, n};
  }
  return counts;
}

// Values of one condition's row, before markers.
std::vector<std::optional<Ratio>> RowValues(const Results& results, const std::string& arch,
                                            const std::string& condition, const std::vector<SuiteColumn>& cols) {
  std::vector<std::optional<Ratio>> values(cols.size());
  for (size_t c = 0; c < cols.size(); ++c) {
    std::vector<std::optional<Ratio>> parts;
    if (cols[c].IsSummary()) {
      for (const auto& s : cols[c].summary_of) parts.push_back(values[ColumnIndex(cols, s)]);
    } else {
      for (const auto& key : cols[c].from) {
        const Record* r = results.Find(arch, key, condition);
        parts.push_back(r ? std::optional<Ratio>(r->sr) : std::nullopt);
      }
    }
    values[c] = Mean(parts);
  }
  return values;
}

// Marks the display-best cells of `rows` that satisfy `eligible` in each column.
template <typename Eligible, typename Setter>
void MarkBest(std::vector<ReportRow>& rows, size_t columns, Eligible eligible, Setter set) {
  for (size_t c = 0; c < columns; ++c) {
    std::optional<int64_t> best;
    for (const auto& r : rows)
      if (eligible(r) && r.cells[c].value) best = std::max(best.value_or(INT64_MIN), r.cells[c].value->RoundedUnits(2));
    if (!best) continue;
    size_t contenders = 0, at_best = 0;
    for (const auto& r : rows)
      if (eligible(r) && r.cells[c].value) {
        ++contenders;
        at_best += r.cells[c].value->RoundedUnits(2) == *best;
      }
    if (contenders >= 2 && at_best == contenders) continue;  // every cell ties: nothing stands out
    for (auto& r : rows)
      if (eligible(r) && r.cells[c].value && r.cells[c].value->RoundedUnits(2) == *best) set(r.cells[c]);
  }
}

std::string Join(const std::vector<std::string>& v, const std::string& sep) {
  std::string out;
  for (const auto& s : v) out += (out.empty() ? "" : sep) + s;
  return out;
}

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string LatexEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': case '%': case '$': case '#': case '_': case '{': case '}': out += '\\'; out += c; break;
      case '~': out += "\\textasciitilde{}"; break;
      case '^': out += "\\textasciicircum{}"; break;
      case '\\': out += "\\textbackslash{}"; break;
      default: out += c;
    }
  }
  return out;
}

std::string MdEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '|' || c == '*' || c == '_') out += '\\';
    out += c;
  }
  return out;
}

std::string Display(const std::optional<Ratio>& v) { return v ? FormatFixed(*v) : "—"; }
std::string DisplaySigned(const std::optional<Ratio>& v) { return v ? FormatSigned(*v) : "—"; }

std::string ArchLabel(const std::string& a) { return a.empty() ? "(all)" : a; }

// A cell of successes over episodes: " k/n [low, high] |" with the 95% Wilson interval.
std::string CountsCell(int64_t successes, int64_t trials) {
  auto [lo, hi] = WilsonInterval(successes, trials);
  char buf[96];
  std::snprintf(buf, sizeof buf, " %lld/%lld [%.2f, %.2f] |", static_cast<long long>(successes),
                static_cast<long long>(trials), lo, hi);
  return buf;
}

// The same counts in a JSON cell: successes, trials, wilson95.
void AddCounts(nlohmann::json& cell, int64_t successes, int64_t trials) {
  auto [lo, hi] = WilsonInterval(successes, trials);
  cell["successes"] = successes;
  cell["trials"] = trials;
  cell["wilson95"] = {lo, hi};
}

// ---- paired comparisons ----

// log P(X = k), X ~ Binomial(n, q), 0 < q < 1.
double LogBinomialPmf(int64_t n, int64_t k, double q) {
  return std::lgamma(static_cast<double>(n) + 1) - std::lgamma(static_cast<double>(k) + 1) -
         std::lgamma(static_cast<double>(n - k) + 1) + static_cast<double>(k) * std::log(q) +
         static_cast<double>(n - k) * std::log1p(-q);
}

// P(X in [from, to]) for X ~ Binomial(n, q), summed in log space.
double BinomialMass(int64_t n, int64_t from, int64_t to, double q) {
  if (from > to) return 0;
  if (q <= 0) return from == 0 ? 1.0 : 0.0;
  if (q >= 1) return to == n ? 1.0 : 0.0;
  double top = -INFINITY;
  std::vector<double> logs;
  for (int64_t k = from; k <= to; ++k) {
    logs.push_back(LogBinomialPmf(n, k, q));
    top = std::max(top, logs.back());
  }
  double sum = 0;
  for (double l : logs) sum += std::exp(l - top);
  return std::min(1.0, std::exp(top) * sum);
}

// The q in [0, 1] where the monotone `f` crosses `target` (bisection; f increasing if `rising`).
template <typename F>
double Solve(F f, double target, bool rising) {
  double lo = 0, hi = 1;
  for (int i = 0; i < 200 && hi - lo > 1e-12; ++i) {
    double mid = 0.5 * (lo + hi);
    if ((f(mid) < target) == rising) lo = mid; else hi = mid;
  }
  return 0.5 * (lo + hi);
}

struct PairCounts {
  int64_t pairs = 0, better = 0, worse = 0;
};

// The row's episodes of one task key paired with the baseline's by "<seed>/<episode>".
std::optional<PairCounts> PairTask(const Results& results, const std::string& arch, const std::string& key,
                                   const std::string& condition) {
  const Record* base = results.Find(arch, key, "baseline");
  const Record* row = results.Find(arch, key, condition);
  if (!base || !row || base->episodes.empty() || row->episodes.empty()) return std::nullopt;
  std::map<std::string, bool> by_id;
  for (const auto& e : base->episodes)
    if (!e.id.empty()) by_id[e.id] = e.success;
  PairCounts pc;
  for (const auto& e : row->episodes) {
    auto it = e.id.empty() ? by_id.end() : by_id.find(e.id);
    if (it == by_id.end()) continue;
    ++pc.pairs;
    if (e.success && !it->second) ++pc.better;
    if (!e.success && it->second) ++pc.worse;
  }
  if (pc.pairs == 0) return std::nullopt;
  return pc;
}

// Pair counts per column for a row whose task column c takes condition_of[c] ("" = none); task
// columns pool their task keys, summary columns their constituents; a missing part leaves the
// column without pairs.
std::vector<std::optional<PairCounts>> RowPairs(const Results& results, const std::string& arch,
                                                const std::vector<std::string>& condition_of,
                                                const std::vector<SuiteColumn>& cols) {
  std::vector<std::optional<PairCounts>> out(cols.size());
  for (size_t c = 0; c < cols.size(); ++c) {
    PairCounts sum;
    bool all = true;
    auto add = [&](const std::optional<PairCounts>& part) {
      if (!part) { all = false; return; }
      sum.pairs += part->pairs;
      sum.better += part->better;
      sum.worse += part->worse;
    };
    if (cols[c].IsSummary()) {
      for (const auto& name : cols[c].summary_of) add(out[ColumnIndex(cols, name)]);
    } else if (condition_of[c].empty()) {
      all = false;
    } else {
      for (const auto& key : cols[c].from) add(PairTask(results, arch, key, condition_of[c]));
    }
    if (all && sum.pairs > 0) out[c] = sum;
  }
  return out;
}

}  // namespace

PairedComparison PairedMcNemar(int64_t pairs, int64_t better, int64_t worse, double confidence) {
  PairedComparison pc;
  pc.pairs = pairs;
  pc.better = better;
  pc.worse = worse;
  if (pairs <= 0) return pc;
  pc.difference = Ratio(better - worse, pairs);
  const int64_t m = better + worse;
  if (m == 0) return pc;  // no discordant pair: difference 0, interval [0, 0], p = 1
  const double alpha = 1 - confidence;
  // Clopper-Pearson for q = P(better | discordant).
  const double q_lo = better == 0 ? 0.0
                                  : Solve([&](double q) { return BinomialMass(m, better, m, q); }, alpha / 2, true);
  const double q_hi = better == m ? 1.0
                                  : Solve([&](double q) { return BinomialMass(m, 0, better, q); }, alpha / 2, false);
  const double scale = static_cast<double>(m) / static_cast<double>(pairs);
  pc.low = scale * (2 * q_lo - 1);
  pc.high = scale * (2 * q_hi - 1);
  const double tail = std::min(BinomialMass(m, 0, better, 0.5), BinomialMass(m, better, m, 0.5));
  pc.p_value = std::min(1.0, 2 * tail);
  return pc;
}

std::pair<double, double> WilsonInterval(int64_t successes, int64_t trials, double z) {
  if (trials <= 0) return {0.0, 1.0};
  const double n = static_cast<double>(trials);
  const double p = static_cast<double>(successes) / n;
  const double z2 = z * z;
  const double centre = (p + z2 / (2 * n)) / (1 + z2 / n);
  const double half = z / (1 + z2 / n) * std::sqrt(p * (1 - p) / n + z2 / (4 * n * n));
  return {std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

Result<Report> BuildReport(const Results& results, const Suite& suite, const ReportOptions& options) {
  Report report;
  report.suite = suite;
  // Columns are resolved against the union of task keys (all_tasks keeps first appearance).
  std::vector<std::string> all_keys;
  for (const auto& arch : results.Architectures())
    for (const auto& k : results.TaskKeys(arch))
      if (std::find(all_keys.begin(), all_keys.end(), k) == all_keys.end()) all_keys.push_back(k);
  DEMIAN_ASSIGN_OR_RETURN(report.columns, ResolveColumns(suite, all_keys));
  const auto& cols = report.columns;

  for (const auto& arch : results.Architectures()) {
    ReportBlock block;
    block.architecture = arch;
    std::vector<std::string> present = results.Conditions(arch);
    std::vector<std::string> conditions = OrderedConditions(present);
    std::string where = arch.empty() ? std::string() : arch + ": ";

    // Consistency: every task key of the block has every condition of the block.
    for (const auto& key : results.TaskKeys(arch))
      for (const auto& c : conditions)
        if (!results.Find(arch, key, c)) report.warnings.push_back(where + "task " + key + " has no '" + c + "' row");
    for (const auto& col : cols)
      for (const auto& key : col.from) {
        bool any = false;
        for (const auto& c : conditions) any |= results.Find(arch, key, c) != nullptr;
        if (!any) report.warnings.push_back(where + "column " + col.name + " needs task " + key + ", which the results lack");
      }
    if (options.units == Units::kPercent) {
      bool all_tiny = true;
      for (const auto& r : results.records())
        if (r.architecture == arch && r.sr > Ratio(1, 100)) all_tiny = false;
      if (all_tiny)
        report.warnings.push_back(where + "every value is at most 1% under --units percent: the file probably holds fractions");
    }

    for (const auto& c : conditions) {
      ReportRow row;
      row.condition = c;
      row.label = DisplayCondition(c);
      auto counts = RowCounts(results, arch, c, cols);
      for (auto& v : RowValues(results, arch, c, cols)) {
        ReportCell cell;
        cell.value = v;
        cell.successes = counts[row.cells.size()].successes;
        cell.trials = counts[row.cells.size()].trials;
        row.cells.push_back(cell);
      }
      block.rows.push_back(std::move(row));
    }
    bool any_value = false;
    for (const auto& r : block.rows)
      for (const auto& cell : r.cells) any_value |= cell.value.has_value();
    if (!any_value) {
      report.warnings.push_back(where + "no row has a value for the suite's columns");
      continue;
    }

    auto training = [](const ReportRow& r) { return IsTrainingCondition(r.condition); };
    auto contender = [](const ReportRow& r) { return IsTrainingCondition(r.condition) || r.condition == "instructor"; };
    MarkBest(block.rows, cols.size(), training, [](ReportCell& c) { c.underline = true; });
    MarkBest(block.rows, cols.size(), contender, [](ReportCell& c) { c.bold = true; });

    // Oracle: task columns take the max over training rows, summaries the mean of oracles.
    block.oracle.condition = "oracle";
    block.oracle.label = DisplayCondition("oracle");
    block.oracle.cells.resize(cols.size());
    block.oracle_sources.assign(cols.size(), "");
    for (size_t c = 0; c < cols.size(); ++c) {
      std::optional<Ratio> v;
      if (cols[c].IsSummary()) {
        std::vector<std::optional<Ratio>> parts;
        for (const auto& s : cols[c].summary_of) parts.push_back(block.oracle.cells[ColumnIndex(cols, s)].value);
        v = Mean(parts);
      } else {
        for (const auto& r : block.rows)
          if (training(r) && r.cells[c].value && (!v || *r.cells[c].value > *v)) {
            v = r.cells[c].value;
            block.oracle_sources[c] = r.condition;  // the first of tied rows, in row order
          }
      }
      block.oracle.cells[c].value = v;
    }

    // Deltas vs baseline.
    const ReportRow* baseline = nullptr;
    const ReportRow* instructor = nullptr;
    const ReportRow* random = nullptr;
    for (const auto& r : block.rows) {
      if (r.condition == "baseline") baseline = &r;
      if (r.condition == "instructor") instructor = &r;
      if (r.condition == "random") random = &r;
    }
    auto diff = [&](const ReportRow* a, const ReportRow& b, size_t c) -> std::optional<Ratio> {
      if (!a || !a->cells[c].value || !b.cells[c].value) return std::nullopt;
      return *b.cells[c].value - *a->cells[c].value;
    };
    if (baseline) {
      for (auto& r : block.rows)
        if (r.condition != "baseline")
          for (size_t c = 0; c < cols.size(); ++c) r.cells[c].delta = diff(baseline, r, c);
      for (size_t c = 0; c < cols.size(); ++c) block.oracle.cells[c].delta = diff(baseline, block.oracle, c);
      // Paired on the same episodes: the rows, then the oracle through the rows it took.
      auto set_paired = [&](ReportRow& row, const std::vector<std::string>& condition_of) {
        auto pairs = RowPairs(results, arch, condition_of, cols);
        for (size_t c = 0; c < cols.size(); ++c)
          if (pairs[c]) row.cells[c].paired = PairedMcNemar(pairs[c]->pairs, pairs[c]->better, pairs[c]->worse);
      };
      for (auto& r : block.rows)
        if (r.condition != "baseline") set_paired(r, std::vector<std::string>(cols.size(), r.condition));
      set_paired(block.oracle, block.oracle_sources);
    }
    if (instructor && random) {
      ReportComparison cmp{"instructor - random", {}};
      for (size_t c = 0; c < cols.size(); ++c) cmp.values.push_back(diff(random, *instructor, c));
      block.comparisons.push_back(cmp);
    }
    if (instructor) {
      ReportComparison cmp{"oracle - instructor", {}};
      for (size_t c = 0; c < cols.size(); ++c) cmp.values.push_back(diff(instructor, block.oracle, c));
      block.comparisons.push_back(cmp);
    }

    // Headline: the last summary column.
    for (size_t c = cols.size(); c-- > 0;)
      if (cols[c].IsSummary()) {
        block.headline = static_cast<int>(c);
        break;
      }
    if (block.headline >= 0) {
      size_t h = static_cast<size_t>(block.headline);
      std::optional<int64_t> best;
      for (const auto& r : block.rows)
        if (IsAspect(r.condition) && r.cells[h].value) best = std::max(best.value_or(INT64_MIN), r.cells[h].value->RoundedUnits(2));
      for (const auto& r : block.rows)
        if (IsAspect(r.condition) && r.cells[h].value && r.cells[h].value->RoundedUnits(2) == best) {
          block.best_fixed.push_back(r.condition);
          if (!block.best_fixed_value || *r.cells[h].value > *block.best_fixed_value) block.best_fixed_value = r.cells[h].value;
        }
      if (block.best_fixed_value && block.oracle.cells[h].value)
        block.oracle_gap = *block.oracle.cells[h].value - *block.best_fixed_value;
    }

    // A reported oracle row in the input is checked against the rule, not used.
    if (std::find(present.begin(), present.end(), "oracle") != present.end()) {
      for (const auto& key : results.TaskKeys(arch)) {
        const Record* reported = results.Find(arch, key, "oracle");
        if (!reported) continue;
        std::optional<Ratio> computed;
        for (auto c : kTrainingConditions)
          if (const Record* r = results.Find(arch, key, c)) {
            if (!computed || r->sr > *computed) computed = r->sr;
            if (r->sr.RoundedUnits(2) > reported->sr.RoundedUnits(2))
              report.warnings.push_back(where + "task " + key + ": " + std::string(c) + " " + FormatFixed(r->sr) +
                                        " exceeds the reported oracle " + FormatFixed(reported->sr) +
                                        " (an oracle is the max over the training-time rows)");
          }
        if (computed && computed->RoundedUnits(2) < reported->sr.RoundedUnits(2))
          report.warnings.push_back(where + "task " + key + ": the reported oracle " + FormatFixed(reported->sr) +
                                    " exceeds every training-time row (best " + FormatFixed(*computed) +
                                    "): it includes a row that is not training-time (" + reported->source + ")");
      }
    }
    report.blocks.push_back(std::move(block));
  }
  if (report.blocks.empty()) return Status::InvalidArgument("no block of the results has a value for the suite's columns");
  return report;
}

// ---- renderers -------------------------------------------------------------------------------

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

// The short names the tables use and the texts they stand for, one line; "" when none is used.
std::string LegendLine(const std::vector<std::pair<std::string, std::string>>& named) {
  std::string out;
  for (const auto& [name, text] : named) out += std::string(out.empty() ? "" : "; ") + "`" + name + "` = " + MdEscape(text);
  return out.empty() ? out : "\nTasks: " + out + ".\n";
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

// ---- composite -------------------------------------------------------------------------------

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
