// intervals.h — the statistics behind the report's intervals: the Wilson score interval of a
// success rate and the exact McNemar comparison of two conditions on the same episodes. Used by
// report.h (Table 1's cells and paired columns) and composite.h (its episode counts).
//
// Thread-safety: values and pure functions.
#pragma once

#include <cstdint>
#include <utility>

#include "results/ratio.h"

namespace demian::results {

// An exact McNemar comparison of a row with the baseline on paired episodes.
struct PairedComparison {
  int64_t pairs = 0;         // episodes run under both conditions
  int64_t better = 0;        // the row succeeded, the baseline failed
  int64_t worse = 0;         // the baseline succeeded, the row failed
  Ratio difference;          // (better - worse) / pairs: the paired success-rate difference
  double low = 0, high = 0;  // its 95% interval
  double p_value = 1;        // two-sided exact binomial test on the better + worse discordant pairs
  // The interval excludes 0 (equivalently p_value < 0.05).
  bool Detectable() const { return low > 0 || high < 0; }
};

// The exact McNemar test and interval of a paired difference: conditional on m = better + worse
// discordant pairs, better ~ Binomial(m, q) with q = 1/2 under no difference; the Clopper-Pearson
// interval [q_lo, q_hi] of q maps to the difference interval (m / pairs) (2 q - 1). With m = 0
// the interval is [0, 0] and p = 1. `confidence` in (0, 1). Requires better + worse <= pairs.
PairedComparison PairedMcNemar(int64_t pairs, int64_t better, int64_t worse, double confidence = 0.95);

// The Wilson score interval of k successes in n trials (n > 0) at normal quantile z (95%: 1.96),
// as {low, high} fractions in [0, 1].
std::pair<double, double> WilsonInterval(int64_t successes, int64_t trials, double z = 1.959964);

}  // namespace demian::results
