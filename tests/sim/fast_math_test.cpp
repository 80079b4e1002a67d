#include "kerb/sim/fast_math.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "kerb/sim/rng.hpp"

namespace kerb::sim {
namespace {

TEST(FastMath, SincosMatchesLibmWithinAFewUlpOverTheWholeRange) {
  Rng rng(1);
  double worst = 0.0;
  for (int i = 0; i < 200000; ++i) {
    // small heading changes, wrapped headings, and a few turns beyond
    const double scale = i % 3 == 0 ? 0.07 : (i % 3 == 1 ? 3.2 : 25.5);
    const double x = rng.uniform(-scale, scale);
    double s, c;
    fast_sincos(x, s, c);
    worst = std::max({worst, std::abs(s - std::sin(x)), std::abs(c - std::cos(x))});
  }
  EXPECT_LT(worst, 1e-15);
}

TEST(FastMath, SincosIsExactAtZeroAndKeepsTheUnitCircle) {
  double s, c;
  fast_sincos(0.0, s, c);
  EXPECT_EQ(s, 0.0);
  EXPECT_EQ(c, 1.0);
  for (const double x : {0.0625, 0.0626, 0.785, 0.786, 3.14159, -3.14159, 24.9, 26.0, -1e6}) {
    fast_sincos(x, s, c);
    EXPECT_NEAR(s * s + c * c, 1.0, 1e-15) << x;
    EXPECT_NEAR(s, std::sin(x), 1e-15) << x;
  }
}

TEST(FastMath, RngStreamsAreKeyedBySeedAndStream) {
  Rng a(5, 0), b(5, 0), c(5, 1), d(6, 0);
  const auto first = a.next_u64();
  EXPECT_EQ(first, b.next_u64());
  EXPECT_NE(first, c.next_u64());
  EXPECT_NE(first, d.next_u64());
  Rng u(3);
  double sum = 0.0, sum_sq = 0.0;
  for (int i = 0; i < 100000; ++i) {
    const double z = u.normal();
    sum += z;
    sum_sq += z * z;
  }
  EXPECT_NEAR(sum / 100000, 0.0, 0.02);
  EXPECT_NEAR(sum_sq / 100000, 1.0, 0.02);
}

}  // namespace
}  // namespace kerb::sim
