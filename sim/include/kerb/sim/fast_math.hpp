// Small-angle and wrapped-angle sine and cosine for the step loops: polynomial, branch-light,
// accurate to a few units in the last place (tested against libm in tests/sim/fast_math_test.cpp).
#pragma once

#include <cmath>

namespace kerb::sim {

/// sin and cos of |x| <= pi/4 by their Taylor series to x^17 / x^18 (truncation below 6e-17).
inline void sincos_quarter(double x, double& s, double& c) {
  constexpr double s3 = -1.0 / 6, s5 = 1.0 / 120, s7 = -1.0 / 5040, s9 = 1.0 / 362880, s11 = -1.0 / 39916800,
                   s13 = 1.0 / 6227020800, s15 = -1.0 / 1307674368000, s17 = 1.0 / 355687428096000;
  constexpr double c2 = -1.0 / 2, c4 = 1.0 / 24, c6 = -1.0 / 720, c8 = 1.0 / 40320, c10 = -1.0 / 3628800,
                   c12 = 1.0 / 479001600, c14 = -1.0 / 87178291200, c16 = 1.0 / 20922789888000,
                   c18 = -1.0 / 6402373705728000;
  const double x2 = x * x;
  s = x + x * x2 * (s3 + x2 * (s5 + x2 * (s7 + x2 * (s9 + x2 * (s11 + x2 * (s13 + x2 * (s15 + x2 * s17)))))));
  c = 1.0 +
      x2 * (c2 +
            x2 * (c4 + x2 * (c6 + x2 * (c8 + x2 * (c10 + x2 * (c12 + x2 * (c14 + x2 * (c16 + x2 * c18))))))));
}

/// sin and cos of any x, fast for |x| <= 4 (a wrapped heading or a step's heading change): reduction
/// by the nearest multiple of pi/2 (Cody-Waite, pi/2 in two parts; exact enough for quadrants up to
/// 3), then sincos_quarter. libm beyond.
inline void fast_sincos(double x, double& s, double& c) {
  if (std::abs(x) <= 0.0625) {  // a typical step's heading change: to x^9 / x^10, truncation below 2e-17
    const double x2 = x * x;
    s = x + x * x2 * (-1.0 / 6 + x2 * (1.0 / 120 + x2 * (-1.0 / 5040 + x2 * (1.0 / 362880))));
    c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24 + x2 * (-1.0 / 720 + x2 * (1.0 / 40320 + x2 * (-1.0 / 3628800)))));
    return;
  }
  if (std::abs(x) <= 0.78539816339744830962) {  // the common case of a step's heading change
    sincos_quarter(x, s, c);
    return;
  }
  if (!(std::abs(x) <= 4.0)) {
    s = std::sin(x);
    c = std::cos(x);
    return;
  }
  constexpr double kTwoOverPi = 0.63661977236758134308;
  constexpr double kPiOver2Hi = 1.5707963267948965580;   // pi/2 rounded to double
  constexpr double kPiOver2Lo = 6.1232339957367658e-17;  // pi/2 - kPiOver2Hi
  const double scaled = x * kTwoOverPi;
  const auto quadrant = static_cast<long>(scaled + (scaled >= 0.0 ? 0.5 : -0.5));  // nearest integer
  const auto k = static_cast<double>(quadrant);
  const double r = (x - k * kPiOver2Hi) - k * kPiOver2Lo;
  double sr, cr;
  sincos_quarter(r, sr, cr);
  switch (quadrant & 3) {
    case 0:
      s = sr;
      c = cr;
      break;
    case 1:
      s = cr;
      c = -sr;
      break;
    case 2:
      s = -sr;
      c = -cr;
      break;
    default:
      s = -cr;
      c = sr;
      break;
  }
}

}  // namespace kerb::sim
