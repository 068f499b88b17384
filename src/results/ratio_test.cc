#include "results/ratio.h"

#include <gtest/gtest.h>

namespace demian::results {
namespace {
namespace ratio_test {

Ratio D(const char* s) {
  auto r = ParseDecimal(s, "test");
  EXPECT_TRUE(r.ok()) << s << ": " << r.status().ToString();
  return r.ok() ? *r : Ratio();
}

TEST(Ratio, ParsesDecimalsExactly) {
  EXPECT_EQ(D("0.475"), Ratio(19, 40));
  EXPECT_EQ(D(".48"), Ratio(12, 25));
  EXPECT_EQ(D("1"), Ratio(1, 1));
  EXPECT_EQ(D("-0.5"), Ratio(-1, 2));
  EXPECT_EQ(D("4.75e-1"), Ratio(19, 40));
  EXPECT_EQ(D("5e17"), Ratio(500000000000000000, 1));
  EXPECT_EQ(D(" 0.25 "), Ratio(1, 4));
}

TEST(Ratio, RejectsNonNumbers) {
  for (const char* bad : {"", "abc", "1.2.3", "0.5x", "1e", "--1", ".", "1e99999"}) {
    auto r = ParseDecimal(bad, "row 7: sr");
    EXPECT_FALSE(r.ok()) << bad;
    if (!r.ok()) EXPECT_NE(r.status().message().find("row 7: sr"), std::string::npos);
  }
}

TEST(Ratio, RoundsHalfUpOnTheExactValue) {
  // The binary double nearest 0.475 is below it; the exact value must round up as the paper does.
  EXPECT_EQ(FormatFixed(D("0.475")), ".48");
  EXPECT_EQ(FormatFixed(D("0.635")), ".64");
  EXPECT_EQ(FormatFixed(D("0.4425")), ".44");
  EXPECT_EQ(FormatFixed(D("0.165")), ".17");
  EXPECT_EQ(FormatFixed((D("0.61") + D("0.34")) / Ratio(2, 1)), ".48");
  EXPECT_EQ(FormatFixed(D("0.004999")), ".00");
  EXPECT_EQ(FormatFixed(D("1")), "1.00");
  EXPECT_EQ(FormatFixed(D("0.5"), 2, true), "0.50");
  EXPECT_EQ(FormatFixed(D("-0.055")), "-.06");
}

TEST(Ratio, SignedFormat) {
  EXPECT_EQ(FormatSigned(D("0.03")), "+.03");
  EXPECT_EQ(FormatSigned(D("-0.1")), "-.10");
  EXPECT_EQ(FormatSigned(Ratio()), "+.00");
}

TEST(Ratio, ArithmeticAndComparison) {
  Ratio a = D("0.1"), b = D("0.2");
  EXPECT_EQ(a + b, D("0.3"));  // unlike doubles
  EXPECT_LT(a, b);
  EXPECT_EQ(b - a, a);
  EXPECT_EQ(a * b, D("0.02"));
  EXPECT_EQ(b / a, Ratio(2, 1));
}

TEST(Ratio, HugeDenominatorsDegradeGracefully) {
  // Sum of 1/p for many primes overflows 64-bit denominators; the value must stay close.
  Ratio sum;
  double expect = 0;
  for (int64_t p : {1000003, 1000033, 1000037, 1000039, 1000081, 1000099, 1000117, 1000121}) {
    sum = sum + Ratio(1, p);
    expect += 1.0 / static_cast<double>(p);
  }
  EXPECT_NEAR(sum.ToDouble(), expect, 1e-11);
}

}  // namespace ratio_test
}  // namespace
}  // namespace demian::results
