// Closed-loop roads: survey points -> periodic cubic spline -> equal arc-length samples, and the
// O(1) projection of a point onto the sampled centre line (see road.hpp and assets/roads/README.md).
#include "kerb/sim/road.hpp"

#include <fmt/format.h>
#include <sys/mman.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <numbers>
#include <string_view>
#include <system_error>
#include <utility>

#include "kerb/sim/fast_math.hpp"

namespace kerb::sim {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

constexpr double kSamePointM = 1e-9;             // survey points closer than this coincide, m
constexpr double kClosureFactor = 1.5;           // closure rule, see check_closed()
constexpr double kStraightCurvature = 1e-12;     // |kappa| below this: treat a sample as straight, 1/m
constexpr double kArcLengthTolM = 1e-12;         // resampling: arc-length error of a sample, m
constexpr std::size_t kMaxSamples = 10'000'000;  // ~480 MB of samples; beyond, ask for a coarser spacing
constexpr double kLongPieceSamples = 10'000;     // pieces with more samples are resampled incrementally
constexpr int kMaxJumps = 8;                     // project(): jumps before giving up on convergence

// ---------------------------------------------------------------------------------------------
// Small geometry helpers.

struct Vec2 {
  double x = 0.0;
  double y = 0.0;
};

double distance(const SurveyPoint& a, const SurveyPoint& b) {
  return std::hypot(b.x_m - a.x_m, b.y_m - a.y_m);
}

/// Wraps an arc length onto the loop, [0, length).
double wrap_arc_length(double s, double length) {
  if (s < 0.0) {
    s += length;
  } else if (s >= length) {
    s -= length;
  }
  if (s < 0.0 || s >= length) {  // more than one lap away (or rounding at the ends)
    s = std::fmod(s, length);
    if (s < 0.0) s += length;
    if (s >= length) s = 0.0;  // s + length rounded up to length: the start of the loop
  }
  return s;
}

// ---------------------------------------------------------------------------------------------
// Periodic cubic spline (chord-length parameter), e.g. de Boor, "A Practical Guide to Splines",
// ch. IV: with knot spacing h_i and second derivatives M_i at the knots, C2 continuity at every
// knot (the seam included) gives the cyclic tridiagonal system
//   h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} = 6 (dy_i / h_i - dy_{i-1} / h_{i-1}),
// indices mod n, which is strictly diagonally dominant and solved with Sherman-Morrison.

/// Solves the tridiagonal system sub[i] x[i-1] + diag[i] x[i] + sup[i] x[i+1] = rhs[i] (Thomas
/// algorithm; sub[0] and sup[n-1] unused); rhs is overwritten with the solution.
void solve_tridiagonal(const std::vector<double>& sub, const std::vector<double>& diag,
                       const std::vector<double>& sup, std::vector<double>& rhs) {
  const std::size_t n = diag.size();
  std::vector<double> c(n);
  double beta = diag[0];
  rhs[0] /= beta;
  for (std::size_t i = 1; i < n; ++i) {
    c[i - 1] = sup[i - 1] / beta;
    beta = diag[i] - sub[i] * c[i - 1];
    rhs[i] = (rhs[i] - sub[i] * rhs[i - 1]) / beta;
  }
  for (std::size_t i = n - 1; i-- > 0;) rhs[i] -= c[i] * rhs[i + 1];
}

/// Solves the cyclic tridiagonal system (tridiagonal plus corners A[0][n-1] = sub[0] and
/// A[n-1][0] = sup[n-1]) for each right-hand side, by Sherman-Morrison (Numerical Recipes 2.7).
void solve_cyclic_tridiagonal(const std::vector<double>& sub, const std::vector<double>& diag,
                              const std::vector<double>& sup, std::vector<std::vector<double>*> rhs_list) {
  const std::size_t n = diag.size();
  const double top_right = sub[0];
  const double bottom_left = sup[n - 1];
  const double gamma = -diag[0];
  std::vector<double> mod_diag = diag;
  mod_diag[0] -= gamma;
  mod_diag[n - 1] -= bottom_left * top_right / gamma;
  std::vector<double> z(n, 0.0);
  z[0] = gamma;
  z[n - 1] = bottom_left;
  solve_tridiagonal(sub, mod_diag, sup, z);
  const double z_factor = 1.0 + z[0] + top_right * z[n - 1] / gamma;
  for (std::vector<double>* rhs : rhs_list) {
    std::vector<double>& x = *rhs;
    solve_tridiagonal(sub, mod_diag, sup, x);
    const double fact = (x[0] + top_right * x[n - 1] / gamma) / z_factor;
    for (std::size_t i = 0; i < n; ++i) x[i] -= fact * z[i];
  }
}

/// One spline piece, r(u) = a + b u + c u^2 + d u^3 per coordinate, u in [0, h] (chord length).
struct SplineSegment {
  double h = 0.0;
  std::array<double, 4> x{};  // a, b, c, d of x(u)
  std::array<double, 4> y{};  // a, b, c, d of y(u)
  double s0 = 0.0;            // arc length at u = 0, m
  double length = 0.0;        // arc length of the whole piece, m

  Vec2 d1(double u) const {
    return {x[1] + u * (2.0 * x[2] + u * 3.0 * x[3]), y[1] + u * (2.0 * y[2] + u * 3.0 * y[3])};
  }
  Vec2 d2(double u) const { return {2.0 * x[2] + 6.0 * x[3] * u, 2.0 * y[2] + 6.0 * y[3] * u}; }
  Vec2 point(double u) const {
    return {x[0] + u * (x[1] + u * (x[2] + u * x[3])), y[0] + u * (y[1] + u * (y[2] + u * y[3]))};
  }
  double speed(double u) const {
    const Vec2 v = d1(u);
    return std::sqrt(v.x * v.x + v.y * v.y);
  }
};

/// Builds the periodic cubic spline through the points (segment i runs from point i to point i+1,
/// the last one back to point 0).
std::vector<SplineSegment> periodic_spline(const std::vector<SurveyPoint>& p) {
  const std::size_t n = p.size();
  std::vector<double> h(n);
  for (std::size_t i = 0; i < n; ++i) h[i] = distance(p[i], p[(i + 1) % n]);
  std::vector<double> sub(n), diag(n), sup(n), mx(n), my(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t prev = (i + n - 1) % n;
    const std::size_t next = (i + 1) % n;
    sub[i] = h[prev];
    diag[i] = 2.0 * (h[prev] + h[i]);
    sup[i] = h[i];
    mx[i] = 6.0 * ((p[next].x_m - p[i].x_m) / h[i] - (p[i].x_m - p[prev].x_m) / h[prev]);
    my[i] = 6.0 * ((p[next].y_m - p[i].y_m) / h[i] - (p[i].y_m - p[prev].y_m) / h[prev]);
  }
  solve_cyclic_tridiagonal(sub, diag, sup, {&mx, &my});  // now the second derivatives M_i

  // r(u) on [0, h] from the end values and end second derivatives (M_i / 2 = c, (M_{i+1} - M_i) / 6h = d).
  auto coefficients = [](double v0, double v1, double m0, double m1, double hi) {
    return std::array<double, 4>{v0, (v1 - v0) / hi - hi * (2.0 * m0 + m1) / 6.0, 0.5 * m0,
                                 (m1 - m0) / (6.0 * hi)};
  };
  std::vector<SplineSegment> segments(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t next = (i + 1) % n;
    segments[i].h = h[i];
    segments[i].x = coefficients(p[i].x_m, p[next].x_m, mx[i], mx[next], h[i]);
    segments[i].y = coefficients(p[i].y_m, p[next].y_m, my[i], my[next], h[i]);
  }
  return segments;
}

// 8-point Gauss-Legendre rule on [-1, 1] (Abramowitz & Stegun 25.4.30): exact for degree 15.
constexpr std::array<double, 4> kGaussNodes = {0.1834346424956498, 0.5255324099163290, 0.7966664774136267,
                                               0.9602898564975363};
constexpr std::array<double, 4> kGaussWeights = {0.3626837833783620, 0.3137066458778873, 0.2223810344533745,
                                                 0.1012285362903763};

/// Arc length of the piece between u = a and u = b by one 8-point Gauss-Legendre rule.
double gauss_arc_length(const SplineSegment& seg, double a, double b) {
  const double mid = 0.5 * (a + b);
  const double half = 0.5 * (b - a);
  double sum = 0.0;
  for (std::size_t k = 0; k < kGaussNodes.size(); ++k) {
    sum +=
        kGaussWeights[k] * (seg.speed(mid - half * kGaussNodes[k]) + seg.speed(mid + half * kGaussNodes[k]));
  }
  return half * sum;
}

/// Arc length between u = a and u = b, adaptive: halves the interval until two halves agree with
/// the whole to ~1e-14 m (one level for the smooth pieces of a real road).
double arc_length(const SplineSegment& seg, double a, double b, double whole, int depth) {
  const double mid = 0.5 * (a + b);
  const double left = gauss_arc_length(seg, a, mid);
  const double right = gauss_arc_length(seg, mid, b);
  if (depth >= 16 || std::abs(left + right - whole) <= 1e-14 * std::max(1.0, b - a)) return left + right;
  return arc_length(seg, a, mid, left, depth + 1) + arc_length(seg, mid, b, right, depth + 1);
}

double arc_length(const SplineSegment& seg, double a, double b) {
  return arc_length(seg, a, b, gauss_arc_length(seg, a, b), 0);
}

/// A parameter of a piece and the piece's arc length from u = 0 to it.
struct ArcPoint {
  double u;  ///< the parameter
  double s;  ///< arc length from the piece's start, m
};

/// The parameter u >= u0 at which the piece's arc length from u = 0 equals `target`, given the arc
/// length s0 at u0: Newton's method on s0 + A(u0, u) - target (A' = speed) from `guess`, safeguarded
/// by bisection, to `tolerance`. Returns u with s0 + A(u0, u), the arc length it reached.
ArcPoint solve_arc_length(const SplineSegment& seg, double u0, double s0, double target, double guess,
                          double tolerance) {
  double lo = u0;
  double hi = seg.h;
  double u = guess;
  for (int iter = 0; iter < 100; ++iter) {
    const double reached = s0 + arc_length(seg, u0, u);
    const double f = reached - target;
    if (std::abs(f) <= tolerance) return {u, reached};
    (f > 0.0 ? hi : lo) = u;
    const double speed = seg.speed(u);
    double next = speed > 0.0 ? u - f / speed : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (next == u) return {u, reached};  // the bracket is down to rounding
    u = next;
  }
  return {u, s0 + arc_length(seg, u0, u)};
}

/// The parameter u at which the piece's arc length from u = 0 equals `target`, to kArcLengthTolM.
double parameter_at_arc_length(const SplineSegment& seg, double target) {
  const double guess = seg.length > 0.0 ? seg.h * target / seg.length : 0.0;
  return solve_arc_length(seg, 0.0, 0.0, target, guess, kArcLengthTolM).u;
}

/// The same from the previous sample's parameter u0 <= u and arc length s0, to kArcLengthTolM or
/// the rounding of `target`, whichever is larger, with the arc length reached. Each step integrates
/// only from u0: on a piece kilometres long (a survey with points far apart) A(0, u) would cost the
/// adaptive quadrature's deepest subdivision at every sample.
ArcPoint parameter_at_arc_length_from(const SplineSegment& seg, double u0, double s0, double target) {
  const double speed0 = seg.speed(u0);
  const double guess = speed0 > 0.0 ? std::min(u0 + (target - s0) / speed0, seg.h) : 0.5 * (u0 + seg.h);
  const double tolerance = std::max(kArcLengthTolM, 8.0 * std::numeric_limits<double>::epsilon() * target);
  return solve_arc_length(seg, u0, s0, target, guess, tolerance);
}

/// Centre-line sample at parameter u of a piece: heading = atan2(y', x'), signed curvature
/// kappa = (x' y'' - y' x'') / |r'|^3.
CentreSample sample_of(const SplineSegment& seg, double u) {
  const Vec2 p = seg.point(u);
  const Vec2 v = seg.d1(u);
  const Vec2 a = seg.d2(u);
  const double speed = std::sqrt(v.x * v.x + v.y * v.y);
  CentreSample out;
  out.x_m = p.x;
  out.y_m = p.y;
  out.heading_rad = wrap_angle(std::atan2(v.y, v.x));
  out.cos_heading = std::cos(out.heading_rad);
  out.sin_heading = std::sin(out.heading_rad);
  out.curvature_1pm = (v.x * a.y - v.y * a.x) / (speed * speed * speed);
  return out;
}

// ---------------------------------------------------------------------------------------------
// Checks of the survey and of the built centre line. `what` starts every message ("road 'x'").

/// Options must be finite and positive.
void check_options(const RoadOptions& options, const std::string& what) {
  auto check = [&](double value, const char* name) {
    if (!std::isfinite(value) || value <= 0.0) {
      throw RoadError(fmt::format("{}: option {} must be a finite number > 0, got {}", what, name, value));
    }
  };
  check(options.lane_width_m, "lane_width_m");
  check(options.sample_spacing_m, "sample_spacing_m");
}

/// Finite coordinates, the closing duplicate dropped, no repeated consecutive points, >= 3 points.
void check_and_clean_points(std::vector<SurveyPoint>& points, const std::string& what) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!std::isfinite(points[i].x_m) || !std::isfinite(points[i].y_m)) {
      throw RoadError(fmt::format("{}: point {} (counting from 0) is not finite: ({}, {})", what, i,
                                  points[i].x_m, points[i].y_m));
    }
  }
  const bool closing_duplicate = points.size() >= 2 && distance(points.front(), points.back()) < kSamePointM;
  if (closing_duplicate) points.pop_back();
  if (points.size() < 3) {
    throw RoadError(
        fmt::format("{}: needs at least 3 points, got {}{}", what, points.size(),
                    closing_duplicate ? " (after dropping the last point, which repeats the first)" : ""));
  }
  for (std::size_t i = 1; i <= points.size(); ++i) {
    const std::size_t cur = i % points.size();  // i == size: the seam, last point -> first point
    if (distance(points[i - 1], points[cur]) >= kSamePointM) continue;
    if (cur == 0) {
      throw RoadError(fmt::format("{}: the last two points repeat the first: ({}, {})", what, points[0].x_m,
                                  points[0].y_m));
    }
    throw RoadError(fmt::format("{}: point {} (counting from 0) repeats point {}: ({}, {})", what, cur, i - 1,
                                points[cur].x_m, points[cur].y_m));
  }
}

/// Closure rule: the survey is a closed loop when the gap from its last point back to its first is
/// no longer than kClosureFactor (1.5) times its longest spacing between consecutive points (plus
/// 1e-9 m). An evenly surveyed loop ends about one spacing before its start; an open polyline's ends
/// are usually far apart compared with its spacing.
void check_closed(const std::vector<SurveyPoint>& points, const std::string& what) {
  double longest = 0.0;
  for (std::size_t i = 1; i < points.size(); ++i)
    longest = std::max(longest, distance(points[i - 1], points[i]));
  const SurveyPoint& first = points.front();
  const SurveyPoint& last = points.back();
  const double gap = distance(last, first);
  if (gap > kClosureFactor * longest + kSamePointM) {
    throw RoadError(
        fmt::format("{}: not closed: the last point ({:.4f}, {:.4f}) is {:.4f} m from the first "
                    "({:.4f}, {:.4f}); a closed loop ends within 1.5 x its longest point spacing "
                    "({:.4f} m) of where it starts",
                    what, last.x_m, last.y_m, gap, first.x_m, first.y_m, longest));
  }
}

/// The lane edge folds over where the centre line's radius is below half the lane width. Besides
/// each sample's curvature, the heading change between neighbouring samples is checked, which
/// catches a cusp (the spline stopping and turning back, e.g. through collinear points).
void check_curvature(std::span<const CentreSample> samples, double spacing, double lane_width,
                     const std::string& what) {
  const double limit = 2.0 / lane_width;
  const std::size_t n = samples.size();
  for (std::size_t i = 0; i < n; ++i) {
    const double kappa = std::abs(samples[i].curvature_1pm);
    // Mean curvature to the next sample; twice the limit leaves room for the spline's curvature
    // peaking between samples.
    const double turn = std::abs(wrap_angle(samples[(i + 1) % n].heading_rad - samples[i].heading_rad));
    double radius = 0.0;
    if (!(kappa <= limit)) {
      radius = std::isfinite(kappa) ? 1.0 / kappa : 0.0;
    } else if (turn > 2.0 * limit * spacing) {
      radius = spacing / turn;
    } else {
      continue;
    }
    throw RoadError(
        fmt::format("{}: curve too tight at s = {:.3f} m: radius {:.4g} m is below half the lane "
                    "width ({:.4g} m), so the lane edge would fold over",
                    what, static_cast<double>(i) * spacing, radius, 0.5 * lane_width));
  }
}

/// Looks for a self-crossing of the centre line: the samples are decimated to a closed polyline of
/// chords of at most ~0.5 m (shorter on tight curves, at least ~300 of them), the chords are
/// bucketed in a uniform grid of chord-sized cells, and only chords sharing a cell are tested
/// (non-adjacent pairs, proper crossings), so the cost is linear in the loop's length.
void check_no_self_crossing(std::span<const CentreSample> samples, double spacing, double length,
                            double max_curvature, const std::string& what) {
  const std::size_t n = samples.size();
  double chord = std::min(0.5, length / 300.0);
  if (max_curvature > 0.0) chord = std::min(chord, 0.5 / max_curvature);  // <= 0.5 rad of turn per chord
  const std::size_t step = std::max<std::size_t>(1, static_cast<std::size_t>(chord / spacing));
  const std::size_t m = (n + step - 1) / step;  // vertices (and chords) of the decimated loop
  if (m < 4) return;                            // no two chords are non-adjacent
  auto vertex = [&](std::size_t v) -> const CentreSample& { return samples[(v % m) * step]; };
  auto vertex_s = [&](std::size_t v) { return v >= m ? length : static_cast<double>(v * step) * spacing; };

  double min_x = vertex(0).x_m, max_x = min_x, min_y = vertex(0).y_m, max_y = min_y, cell = 0.0;
  for (std::size_t v = 0; v < m; ++v) {
    const CentreSample& a = vertex(v);
    const CentreSample& b = vertex(v + 1);
    min_x = std::min(min_x, a.x_m);
    max_x = std::max(max_x, a.x_m);
    min_y = std::min(min_y, a.y_m);
    max_y = std::max(max_y, a.y_m);
    cell = std::max(cell, std::hypot(b.x_m - a.x_m, b.y_m - a.y_m));
  }
  if (!(cell > 0.0)) return;  // every vertex in one place: no chords to cross
  cell *= 1.0001;
  const auto cells_x = static_cast<std::uint64_t>((max_x - min_x) / cell) + 1;
  auto cell_index = [&](double v, double lo) { return static_cast<std::uint64_t>((v - lo) / cell); };

  // (cell key, chord) for every cell a chord's bounding box touches (at most 2 x 2: cells >= chords).
  std::vector<std::pair<std::uint64_t, std::size_t>> entries;
  entries.reserve(4 * m);
  for (std::size_t v = 0; v < m; ++v) {
    const CentreSample& a = vertex(v);
    const CentreSample& b = vertex(v + 1);
    const std::uint64_t x0 = cell_index(std::min(a.x_m, b.x_m), min_x),
                        x1 = cell_index(std::max(a.x_m, b.x_m), min_x);
    const std::uint64_t y0 = cell_index(std::min(a.y_m, b.y_m), min_y),
                        y1 = cell_index(std::max(a.y_m, b.y_m), min_y);
    for (std::uint64_t cy = y0; cy <= y1; ++cy) {
      for (std::uint64_t cx = x0; cx <= x1; ++cx) entries.emplace_back(cy * cells_x + cx, v);
    }
  }
  std::sort(entries.begin(), entries.end());

  auto cross = [](const CentreSample& o, const CentreSample& a, const CentreSample& b) {
    return (a.x_m - o.x_m) * (b.y_m - o.y_m) - (a.y_m - o.y_m) * (b.x_m - o.x_m);
  };
  // The crossing with the smallest (first chord, second chord), so the report is deterministic.
  std::size_t best_i = m, best_j = m;
  double best_t = 0.0, best_u = 0.0;
  for (std::size_t lo = 0; lo < entries.size();) {
    std::size_t hi = lo;
    while (hi < entries.size() && entries[hi].first == entries[lo].first) ++hi;
    for (std::size_t p = lo; p < hi; ++p) {
      for (std::size_t q = p + 1; q < hi; ++q) {
        const std::size_t i = std::min(entries[p].second, entries[q].second);
        const std::size_t j = std::max(entries[p].second, entries[q].second);
        if (j - i <= 1 || j - i == m - 1) continue;  // the same or neighbouring chords
        const CentreSample &a0 = vertex(i), &a1 = vertex(i + 1), &b0 = vertex(j), &b1 = vertex(j + 1);
        const double d1 = cross(a0, a1, b0), d2 = cross(a0, a1, b1);
        const double d3 = cross(b0, b1, a0), d4 = cross(b0, b1, a1);
        const bool proper = ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) &&
                            ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0));
        if (proper && (i < best_i || (i == best_i && j < best_j))) {
          best_i = i;
          best_j = j;
          best_t = d3 / (d3 - d4);
          best_u = d1 / (d1 - d2);
        }
      }
    }
    lo = hi;
  }
  if (best_i == m) return;
  const CentreSample &a0 = vertex(best_i), &a1 = vertex(best_i + 1);
  auto tidy = [](double v) { return std::abs(v) < 0.005 ? 0.0 : v; };  // no "-0.00" in the message
  const double x = tidy(a0.x_m + best_t * (a1.x_m - a0.x_m));
  const double y = tidy(a0.y_m + best_t * (a1.y_m - a0.y_m));
  const double s_a = vertex_s(best_i) + best_t * (vertex_s(best_i + 1) - vertex_s(best_i));
  const double s_b = vertex_s(best_j) + best_u * (vertex_s(best_j + 1) - vertex_s(best_j));
  throw RoadError(
      fmt::format("{}: centre line crosses itself near ({:.2f}, {:.2f}) (s = {:.2f} m and s = {:.2f} m)",
                  what, x, y, s_a, s_b));
}

// ---------------------------------------------------------------------------------------------
// CSV reading.

std::string quoted_field(std::string_view text) {
  constexpr std::size_t kMax = 40;
  return text.size() <= kMax ? std::string(text) : fmt::format("{}...", text.substr(0, kMax));
}

std::string_view trim(std::string_view s) {
  const auto is_space = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; };
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

enum class NumberParse { kOk, kNotANumber, kOutOfRange };

/// Parses the whole (trimmed) field as a decimal number; an optional leading '+' is allowed.
NumberParse parse_number(std::string_view text, double& out) {
  if (!text.empty() && text.front() == '+') {
    text.remove_prefix(1);
    if (!text.empty() && (text.front() == '+' || text.front() == '-')) return NumberParse::kNotANumber;
  }
  if (text.empty()) return NumberParse::kNotANumber;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, out);
  if (ec == std::errc::result_out_of_range && ptr == end) return NumberParse::kOutOfRange;
  if (ec != std::errc() || ptr != end) return NumberParse::kNotANumber;
  return NumberParse::kOk;
}

/// Splits a line at commas into trimmed fields.
std::vector<std::string_view> split_fields(std::string_view line) {
  std::vector<std::string_view> fields;
  for (;;) {
    const std::size_t comma = line.find(',');
    fields.push_back(trim(line.substr(0, comma)));
    if (comma == std::string_view::npos) break;
    line.remove_prefix(comma + 1);
  }
  return fields;
}

/// Reads the whole file; "cannot open" / "cannot read" errors carry the system's reason.
std::string read_file(const std::string& path) {
  const std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!file) {
    throw RoadError(
        fmt::format("road file '{}': cannot open: {}", path, std::generic_category().message(errno)));
  }
  std::string text;
  std::array<char, 1 << 16> buffer;
  std::size_t got = 0;
  while ((got = std::fread(buffer.data(), 1, buffer.size(), file.get())) > 0) text.append(buffer.data(), got);
  if (std::ferror(file.get())) {
    throw RoadError(
        fmt::format("road file '{}': cannot read: {}", path, std::generic_category().message(errno)));
  }
  return text;
}

/// Parses the survey CSV (format in road.hpp); errors name the file, the 1-based line and the reason.
std::vector<SurveyPoint> parse_survey_csv(const std::string& text, const std::string& path) {
  std::vector<SurveyPoint> points;
  std::size_t previous_line = 0;  // line of points.back()
  bool seen_content = false;
  std::string_view rest = text;
  for (std::size_t line_no = 1; !rest.empty(); ++line_no) {
    const std::size_t newline = rest.find('\n');
    const std::string_view line = trim(rest.substr(0, newline));
    rest.remove_prefix(newline == std::string_view::npos ? rest.size() : newline + 1);
    if (line.empty() || line.front() == '#') continue;

    const std::vector<std::string_view> fields = split_fields(line);
    const bool first_content = !seen_content;
    seen_content = true;
    std::array<double, 2> values{};
    std::array<NumberParse, 2> parsed{NumberParse::kNotANumber, NumberParse::kNotANumber};
    bool any_number = false;
    for (std::size_t f = 0; f < fields.size(); ++f) {
      double value = 0.0;
      const NumberParse result = parse_number(fields[f], value);
      any_number = any_number || result != NumberParse::kNotANumber;
      if (f < 2) {
        values[f] = value;
        parsed[f] = result;
      }
    }
    if (first_content && !any_number) continue;  // the header: column names

    const std::string where = fmt::format("road file '{}', line {}", path, line_no);
    if (fields.size() != 2) {
      throw RoadError(fmt::format("{}: expected 2 fields (x,y), found {}", where, fields.size()));
    }
    for (std::size_t f = 0; f < 2; ++f) {
      const std::string shown = quoted_field(fields[f]);
      if (parsed[f] == NumberParse::kNotANumber) {
        throw RoadError(fmt::format("{}: field {} ('{}') is not a number", where, f + 1, shown));
      }
      if (parsed[f] == NumberParse::kOutOfRange) {
        throw RoadError(fmt::format("{}: field {} ('{}') is out of range", where, f + 1, shown));
      }
      if (!std::isfinite(values[f])) {
        throw RoadError(fmt::format("{}: field {} ('{}') is not finite", where, f + 1, shown));
      }
    }
    const SurveyPoint point{values[0], values[1]};
    if (!points.empty() && distance(points.back(), point) < kSamePointM) {
      throw RoadError(fmt::format("{}: point ({}, {}) repeats the previous point (line {})", where, point.x_m,
                                  point.y_m, previous_line));
    }
    points.push_back(point);
    previous_line = line_no;
  }
  return points;
}

// ---------------------------------------------------------------------------------------------
// Projection helpers.

/// Foot point of (x, y) relative to a sample, on the sample's osculating circle (the circle through
/// the sample with its heading and curvature; a straight line when kappa ~ 0): ds is the arc length
/// from the sample to the foot point, d the signed distance from it (left positive).
struct Foot {
  double ds = 0.0;
  double d = 0.0;
};

/// Offset of (x, y) from sample c along c's tangent, m.
inline double along_tangent(const CentreSample& c, double x, double y) {
  return (x - c.x_m) * c.cos_heading + (y - c.y_m) * c.sin_heading;
}

Foot foot_on_osculating_circle(const CentreSample& c, double x, double y) {
  const double ex = x - c.x_m;
  const double ey = y - c.y_m;
  const double et = ex * c.cos_heading + ey * c.sin_heading;   // along the tangent
  const double en = -ex * c.sin_heading + ey * c.cos_heading;  // along the left normal
  const double k = c.curvature_1pm;
  if (std::abs(k) < kStraightCurvature) return {et, en};
  // In the sample's frame the circle's centre is (0, 1/k) and its point at arc length t is
  // (sin(k t), 1 - cos(k t)) / k. The foot point lies on the ray from the centre through the point,
  // so k (p - centre) = (k et, k en - 1) is parallel to (sin(k t), -cos(k t)) with a positive factor
  // q = |k| |p - centre| (for either sign of k): k t = atan2(k et, 1 - k en).
  const double a = k * et;
  const double b = 1.0 - k * en;
  // d = 1/k - sign(k) |p - centre| = (1 - q) / k, written without the cancellation of 1 - q:
  // 1 - q^2 = k (en (2 - k en) - k et^2).
  const double numerator = en * (2.0 - k * en) - k * et * et;
  if (b > 0.0 && std::abs(a) < 1e-3 * b) {
    // The usual case (the point within half a sample spacing of the sample, |a / b| ~ kappa 0.0075 m):
    // with t = a / b, atan(t) / k = (et / b)(1 - t^2/3 + t^4/5 - t^6/7) and q = b sqrt(1 + t^2) =
    // b (1 + t^2/2 - t^4/8 + t^6/16); truncation below 1e-24 relative. No sqrt, no atan2.
    const double inv_b = 1.0 / b;
    const double t = a * inv_b, t2 = t * t;
    const double q = b * (1.0 + t2 * (0.5 - t2 * (0.125 - t2 * 0.0625)));
    return {et * inv_b * (1.0 - t2 * (1.0 / 3.0 - t2 * (0.2 - t2 * (1.0 / 7.0)))), numerator / (1.0 + q)};
  }
  const double q = std::sqrt(a * a + b * b);
  return {std::atan2(a, b) / k, numerator / (1.0 + q)};
}

}  // namespace

// ---------------------------------------------------------------------------------------------

void* allocate_samples(std::size_t bytes) {
  constexpr std::size_t kHugePage = std::size_t{2} << 20;
  if (bytes < kHugePage / 2) {
    if (void* p = std::malloc(bytes == 0 ? 1 : bytes)) return p;
    throw std::bad_alloc();
  }
  const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
  void* p = std::aligned_alloc(kHugePage, rounded);
  if (!p) throw std::bad_alloc();
  madvise(p, rounded, MADV_HUGEPAGE);  // a hint: without transparent huge pages it changes nothing
  return p;
}

Road Road::from_points(std::vector<SurveyPoint> points, const RoadOptions& options,
                       const std::string& source) {
  const std::string what = fmt::format("road '{}'", source);
  check_options(options, what);
  check_and_clean_points(points, what);
  check_closed(points, what);

  // Centre line: periodic cubic spline, arc length of each piece by Gauss-Legendre quadrature.
  std::vector<SplineSegment> segments = periodic_spline(points);
  double length = 0.0;
  for (SplineSegment& seg : segments) {
    seg.s0 = length;
    seg.length = arc_length(seg, 0.0, seg.h);
    length += seg.length;
  }
  const double wanted = std::round(length / options.sample_spacing_m);
  if (!(wanted <= static_cast<double>(kMaxSamples))) {
    throw RoadError(
        fmt::format("{}: a {:.1f} m loop at sample_spacing_m = {} needs {:.3g} samples, more than "
                    "{}; use a larger spacing",
                    what, length, options.sample_spacing_m, wanted, kMaxSamples));
  }
  const std::size_t n = std::max<std::size_t>(3, static_cast<std::size_t>(wanted));
  const double spacing = length / static_cast<double>(n);

  // Resample: sample i at arc length i * spacing.
  std::vector<CentreSample, SampleAllocator<CentreSample>> samples(n);
  double max_curvature = 0.0;
  std::size_t seg = 0;
  // On a long piece, each sample's parameter is found from the previous one's (u_prev at s_prev).
  double u_prev = 0.0, s_prev = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double s = static_cast<double>(i) * spacing;
    const std::size_t before = seg;
    while (seg + 1 < segments.size() && s >= segments[seg + 1].s0) ++seg;
    if (seg != before || i == 0) u_prev = s_prev = 0.0;
    const SplineSegment& piece = segments[seg];
    const double target = std::clamp(s - piece.s0, 0.0, piece.length);
    double u = 0.0;
    if (piece.length > kLongPieceSamples * spacing) {
      const ArcPoint reached = parameter_at_arc_length_from(piece, u_prev, s_prev, target);
      u = u_prev = reached.u;
      s_prev = reached.s;
    } else {
      u = parameter_at_arc_length(piece, target);
    }
    samples[i] = sample_of(piece, u);
    max_curvature = std::max(max_curvature, std::abs(samples[i].curvature_1pm));
  }

  check_curvature(samples, spacing, options.lane_width_m, what);
  check_no_self_crossing(samples, spacing, length, max_curvature, what);

  Road road;
  road.survey_ = std::move(points);
  road.samples_ = std::move(samples);
  road.length_m_ = length;
  road.spacing_m_ = spacing;
  road.inv_spacing_m_ = 1.0 / spacing;
  road.lane_width_m_ = options.lane_width_m;
  road.max_abs_curvature_1pm_ = max_curvature;
  return road;
}

Road Road::load_csv(const std::string& path, const RoadOptions& options) {
  std::vector<SurveyPoint> points = parse_survey_csv(read_file(path), path);
  try {
    return from_points(std::move(points), options, path);
  } catch (const RoadError& e) {
    // from_points names its source "road '<path>'"; errors of a file say "road file '<path>'".
    const std::string_view message = e.what();
    const std::string plain = fmt::format("road '{}'", path);
    if (message.substr(0, plain.size()) != plain) throw;
    throw RoadError(fmt::format("road file '{}'{}", path, message.substr(plain.size())));
  }
}

CentreSample Road::at(double s_m) const {
  const std::size_t n = samples_.size();
  if (n == 0 || !std::isfinite(s_m)) return {kNaN, kNaN, kNaN, kNaN, kNaN, kNaN};
  const double s = wrap_arc_length(s_m, length_m_);
  const std::size_t i = std::min(n - 1, static_cast<std::size_t>(s / spacing_m_));
  const double r = s - static_cast<double>(i) * spacing_m_;
  const CentreSample& a = samples_[i];
  const CentreSample& b = samples_[(i + 1) % n];
  // Along the osculating circle of sample i: the chord to arc length r has length 2 sin(k r / 2) / k
  // and direction heading + k r / 2; directions by rotating the sample's (cos, sin) by small angles.
  const double k = a.curvature_1pm;
  const double half_turn = 0.5 * k * r;
  double sin_half, cos_half, sin_turn, cos_turn;
  fast_sincos(half_turn, sin_half, cos_half);
  fast_sincos(2.0 * half_turn, sin_turn, cos_turn);
  const double chord = std::abs(k) < kStraightCurvature ? r : 2.0 * sin_half / k;
  CentreSample out;
  out.x_m = a.x_m + chord * (a.cos_heading * cos_half - a.sin_heading * sin_half);
  out.y_m = a.y_m + chord * (a.sin_heading * cos_half + a.cos_heading * sin_half);
  out.heading_rad = wrap_angle(a.heading_rad + k * r);
  out.cos_heading = a.cos_heading * cos_turn - a.sin_heading * sin_turn;
  out.sin_heading = a.sin_heading * cos_turn + a.cos_heading * sin_turn;
  out.curvature_1pm = k + (b.curvature_1pm - k) * (r / spacing_m_);
  return out;
}

RoadProjection Road::project(double x_m, double y_m, std::size_t hint) const {
  const std::size_t n = samples_.size();
  if (n == 0) return {};
  std::size_t j = hint < n ? hint : hint % n;
  if (!std::isfinite(x_m) || !std::isfinite(y_m)) return {kNaN, kNaN, kNaN, kNaN, j};

  const auto n_signed = static_cast<long long>(n);
  auto offset = [&](std::size_t from, long long by) {  // (from + by) mod n, |by| <= n
    long long to = static_cast<long long>(from) + by;
    if (to < 0) to += n_signed;
    if (to >= n_signed) to -= n_signed;
    return static_cast<std::size_t>(to);
  };
  // Jump by the point's offset along the sample's tangent until it lies within half a spacing of
  // the sample: one jump from the previous step's sample on arcs and straights (the jump is off by
  // the factor 1 - kappa d, a few percent), a few on clothoids or from a stale hint. No trigonometry.
  const double half_spacing = 0.5 * spacing_m_;
  const double inv_spacing = inv_spacing_m_;
  double along = along_tangent(samples_[j], x_m, y_m);
  for (int iter = 0; iter < kMaxJumps && std::abs(along) > half_spacing; ++iter) {
    const double steps =
        std::clamp(along * inv_spacing, -static_cast<double>(n - 1), static_cast<double>(n - 1));
    const auto jump =
        static_cast<long long>(steps + (steps >= 0.0 ? 0.5 : -0.5));  // round half away from zero
    if (jump == 0) break;
    j = offset(j, jump);
    along = along_tangent(samples_[j], x_m, y_m);
  }
  // The nearer neighbour, if any: on a curve the tangent offsets of neighbours are not exactly one
  // spacing apart (they differ from it by the factor 1 - kappa d, a few percent at most here), so a
  // point near half-way, or one left without convergence within kMaxJumps, is checked against both.
  if (std::abs(along) > 0.4 * spacing_m_) {
    const std::size_t centre = j;
    for (const std::size_t candidate : {offset(centre, -1), offset(centre, 1)}) {
      const double other = along_tangent(samples_[candidate], x_m, y_m);
      if (std::abs(other) < std::abs(along)) {
        along = other;
        j = candidate;
      }
    }
  }
  const Foot foot = foot_on_osculating_circle(samples_[j], x_m, y_m);

  const CentreSample& c = samples_[j];
  // Curvature: linear between sample j and the neighbour on the foot point's side.
  const CentreSample& side = samples_[offset(j, foot.ds >= 0.0 ? 1 : -1)];
  RoadProjection out;
  out.s_m = wrap_arc_length(static_cast<double>(j) * spacing_m_ + foot.ds, length_m_);
  out.lateral_m = foot.d;
  out.road_heading_rad = wrap_angle(c.heading_rad + c.curvature_1pm * foot.ds);
  out.curvature_1pm =
      c.curvature_1pm + (side.curvature_1pm - c.curvature_1pm) * (std::abs(foot.ds) * inv_spacing_m_);
  out.index = j;
  return out;
}

RoadProjection Road::project_global(double x_m, double y_m) const {
  std::size_t best = 0;
  double best_d2 = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < samples_.size(); ++i) {
    const double dx = x_m - samples_[i].x_m;
    const double dy = y_m - samples_[i].y_m;
    const double d2 = dx * dx + dy * dy;
    if (d2 < best_d2) {
      best_d2 = d2;
      best = i;
    }
  }
  return project(x_m, y_m, best);
}

}  // namespace kerb::sim
