// ratio.h — exact rational numbers for success rates, and the paper's two-decimal rounding.
//
// Success rates are printed to two decimals with round-half-up on the exact decimal value:
// (.61 + .34) / 2 = .475 prints ".48", as the seed paper does. A binary double holds .475 as
// 0.47499999999999997..., so rounding doubles sends such ties the wrong way. Every rate in the
// evaluation code is therefore a Ratio: inputs are parsed from their decimal text (or from
// integer success/trial counts) into numerator/denominator, means are exact, and only display
// rounds. Denominators stay small in practice (a mean of 17 tasks of hundredths is /1700);
// if an intermediate no longer fits 64 bits it is rounded to the nearest multiple of 1e-12
// (documented loss, far below display precision).
//
// Thread-safety: a value type.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "common/status.h"

namespace demian::results {

class Ratio {
 public:
  Ratio() = default;
  // num/den, reduced; den must be > 0.
  Ratio(int64_t num, int64_t den);
  static Ratio FromInt(int64_t v) { return Ratio(v, 1); }
  // The nearest Ratio with denominator 1e12 (for quantities that arrive as doubles).
  static Ratio FromDouble(double v);

  int64_t num() const { return num_; }
  int64_t den() const { return den_; }
  double ToDouble() const { return static_cast<double>(num_) / static_cast<double>(den_); }

  Ratio operator+(const Ratio& o) const;
  Ratio operator-(const Ratio& o) const;
  Ratio operator*(const Ratio& o) const;
  Ratio operator/(const Ratio& o) const;  // o must be non-zero
  bool operator==(const Ratio& o) const { return num_ == o.num_ && den_ == o.den_; }
  bool operator!=(const Ratio& o) const { return !(*this == o); }
  bool operator<(const Ratio& o) const;
  bool operator<=(const Ratio& o) const { return !(o < *this); }
  bool operator>(const Ratio& o) const { return o < *this; }
  bool operator>=(const Ratio& o) const { return !(*this < o); }

  // The value rounded to `decimals` places, half away from zero (half up for the non-negative
  // rates this code handles), as an integer count of 10^-decimals: .475 -> 48 for decimals=2.
  int64_t RoundedUnits(int decimals = 2) const;

 private:
  int64_t num_ = 0;
  int64_t den_ = 1;
};

// Parses a plain decimal ("0.475", ".48", "1", "-0.5", "48%"-free; also "4.75e-1") into an
// exact Ratio. At most 15 significant fractional digits. InvalidArgument names `what` on error.
Result<Ratio> ParseDecimal(std::string_view text, std::string_view what);

// Paper style: ".48", "1.00", "-.03"; with leading zero ("0.48") if `leading_zero`.
std::string FormatFixed(const Ratio& r, int decimals = 2, bool leading_zero = false);
// Signed difference style: "+.03", "-.10", "+.00".
std::string FormatSigned(const Ratio& r, int decimals = 2);

}  // namespace demian::results
