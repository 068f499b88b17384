// report.cc — Table 1: a Report built from RESULTS and a suite (report.h); its renderers are in
// report_render.cc.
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

}  // namespace demian::results
