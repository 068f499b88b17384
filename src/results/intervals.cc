// intervals.cc — see intervals.h.
#include "results/intervals.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace demian::results {
namespace {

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

}  // namespace demian::results
