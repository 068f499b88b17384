#include "results/ratio.h"

#include <cmath>
#include <cstdlib>
#include <limits>
#include <string>

namespace demian::results {
namespace {

using i128 = __int128;

i128 Abs(i128 v) { return v < 0 ? -v : v; }

i128 Gcd(i128 a, i128 b) {
  a = Abs(a);
  b = Abs(b);
  while (b != 0) {
    i128 t = a % b;
    a = b;
    b = t;
  }
  return a == 0 ? 1 : a;
}

bool FitsInt64(i128 v) {
  return v >= std::numeric_limits<int64_t>::min() && v <= std::numeric_limits<int64_t>::max();
}

// Divides rounding half away from zero; d > 0.
i128 DivRound(i128 n, i128 d) {
  i128 q = (Abs(n) * 2 + d) / (2 * d);
  return n < 0 ? -q : q;
}

constexpr int64_t kFallbackDen = 1000000000000;  // 1e12

}  // namespace

// Builds a reduced Ratio from a 128-bit intermediate; see the header for the fallback.
static Ratio Make(i128 num, i128 den) {
  if (den < 0) {
    num = -num;
    den = -den;
  }
  i128 g = Gcd(num, den);
  num /= g;
  den /= g;
  if (!FitsInt64(num) || !FitsInt64(den)) {
    i128 scaled = DivRound(num * kFallbackDen, den);
    if (!FitsInt64(scaled)) scaled = num > 0 ? std::numeric_limits<int64_t>::max() : std::numeric_limits<int64_t>::min();
    return Ratio(static_cast<int64_t>(scaled), kFallbackDen);
  }
  return Ratio(static_cast<int64_t>(num), static_cast<int64_t>(den));
}

Ratio::Ratio(int64_t num, int64_t den) {
  if (den == 0) den = 1;  // programmer error; keep the value finite rather than crash
  i128 n = num, d = den;
  if (d < 0) {
    n = -n;
    d = -d;
  }
  i128 g = Gcd(n, d);
  n /= g;
  d /= g;
  // Only the INT64_MIN negation can leave the range here.
  num_ = FitsInt64(n) ? static_cast<int64_t>(n) : std::numeric_limits<int64_t>::max();
  den_ = static_cast<int64_t>(d);
}

Ratio Ratio::FromDouble(double v) {
  if (!std::isfinite(v)) return Ratio();
  double scaled = std::round(v * static_cast<double>(kFallbackDen));
  if (std::fabs(scaled) > 9.0e18) scaled = scaled > 0 ? 9.0e18 : -9.0e18;
  return Ratio(static_cast<int64_t>(scaled), kFallbackDen);
}

Ratio Ratio::operator+(const Ratio& o) const {
  return Make(static_cast<i128>(num_) * o.den_ + static_cast<i128>(o.num_) * den_, static_cast<i128>(den_) * o.den_);
}
Ratio Ratio::operator-(const Ratio& o) const {
  return Make(static_cast<i128>(num_) * o.den_ - static_cast<i128>(o.num_) * den_, static_cast<i128>(den_) * o.den_);
}
Ratio Ratio::operator*(const Ratio& o) const {
  return Make(static_cast<i128>(num_) * o.num_, static_cast<i128>(den_) * o.den_);
}
Ratio Ratio::operator/(const Ratio& o) const {
  if (o.num_ == 0) return Ratio();
  return Make(static_cast<i128>(num_) * o.den_, static_cast<i128>(den_) * o.num_);
}
bool Ratio::operator<(const Ratio& o) const {
  return static_cast<i128>(num_) * o.den_ < static_cast<i128>(o.num_) * den_;
}

int64_t Ratio::RoundedUnits(int decimals) const {
  i128 scale = 1;
  for (int i = 0; i < decimals; ++i) scale *= 10;
  i128 v = DivRound(static_cast<i128>(num_) * scale, den_);
  return FitsInt64(v) ? static_cast<int64_t>(v) : std::numeric_limits<int64_t>::max();
}

Result<Ratio> ParseDecimal(std::string_view text, std::string_view what) {
  auto bad = [&](const char* why) {
    return Status::InvalidArgument(std::string(what) + ": '" + std::string(text) + "' is not a number (" + why + ")");
  };
  std::string_view s = text;
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  if (s.empty()) return bad("empty");
  bool negative = false;
  if (s.front() == '+' || s.front() == '-') {
    negative = s.front() == '-';
    s.remove_prefix(1);
  }
  i128 digits = 0;
  int fractional = 0, significant = 0;
  bool seen_digit = false, seen_point = false;
  size_t i = 0;
  for (; i < s.size(); ++i) {
    char c = s[i];
    if (c == '.') {
      if (seen_point) return bad("two decimal points");
      seen_point = true;
      continue;
    }
    if (c == 'e' || c == 'E') break;
    if (c < '0' || c > '9') return bad("unexpected character");
    seen_digit = true;
    if (digits != 0 || c != '0') ++significant;
    if (significant > 18) return bad("too many digits");
    digits = digits * 10 + (c - '0');
    if (seen_point) ++fractional;
  }
  if (!seen_digit) return bad("no digits");
  int exponent = 0;
  if (i < s.size()) {
    std::string_view e = s.substr(i + 1);
    if (e.empty() || e.size() > 4) return bad("bad exponent");
    bool eneg = false;
    if (e.front() == '+' || e.front() == '-') {
      eneg = e.front() == '-';
      e.remove_prefix(1);
    }
    if (e.empty()) return bad("bad exponent");
    for (char c : e) {
      if (c < '0' || c > '9') return bad("bad exponent");
      exponent = exponent * 10 + (c - '0');
    }
    if (eneg) exponent = -exponent;
  }
  int scale = fractional - exponent;  // value = digits * 10^-scale
  if (scale > 18 || scale < -18) return bad("out of range");
  i128 num = negative ? -digits : digits, den = 1;
  if (scale >= 0) {
    for (int k = 0; k < scale; ++k) den *= 10;
  } else {
    for (int k = 0; k < -scale; ++k) num *= 10;
  }
  if (!FitsInt64(num)) return bad("out of range");
  return Make(num, den);
}

std::string FormatFixed(const Ratio& r, int decimals, bool leading_zero) {
  int64_t units = r.RoundedUnits(decimals);
  bool negative = units < 0;
  uint64_t a = negative ? static_cast<uint64_t>(-(units + 1)) + 1 : static_cast<uint64_t>(units);
  uint64_t scale = 1;
  for (int i = 0; i < decimals; ++i) scale *= 10;
  uint64_t whole = a / scale, frac = a % scale;
  std::string out = negative ? "-" : "";
  if (whole != 0 || leading_zero || decimals == 0) out += std::to_string(whole);
  if (decimals > 0) {
    std::string f = std::to_string(frac);
    out += "." + std::string(decimals - f.size(), '0') + f;
  }
  return out;
}

std::string FormatSigned(const Ratio& r, int decimals) {
  std::string s = FormatFixed(r, decimals);
  return s.front() == '-' ? s : "+" + s;
}

}  // namespace demian::results
