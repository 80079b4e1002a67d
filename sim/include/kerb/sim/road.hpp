// Closed-loop roads: surveyed centre-line points turned into a curvature-continuous centre line,
// resampled at a fixed arc-length spacing, with O(1) projection of a pose onto it.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace kerb::sim {

/// Bad road data: the message names the source (file), the line or field, and the reason.
class RoadError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// One surveyed point of a road's centre line, world frame, metres.
struct SurveyPoint {
  double x_m = 0.0;  ///< east, m
  double y_m = 0.0;  ///< north, m
};

/// How survey points become a centre line.
struct RoadOptions {
  double lane_width_m = 3.0;  ///< lane (road) width, m; the paper's test road is 3 m wide
  double sample_spacing_m =
      0.015;  ///< target spacing of the resampled centre line, m (the paper's GPS spacing)
};

/// One sample of the resampled centre line (samples are equally spaced in arc length).
struct CentreSample {
  double x_m = 0.0;            ///< position east, m
  double y_m = 0.0;            ///< position north, m
  double heading_rad = 0.0;    ///< tangent direction, wrapped to (-pi, pi]
  double cos_heading = 1.0;    ///< cos(heading_rad)
  double sin_heading = 0.0;    ///< sin(heading_rad)
  double curvature_1pm = 0.0;  ///< signed curvature, 1/m, positive turning left
};

/// Memory for `bytes` of samples (huge-page backed where the system allows); throws std::bad_alloc.
void* allocate_samples(std::size_t bytes);

/// Allocator for the centre-line samples: large blocks are 2 MiB aligned and marked for transparent
/// huge pages, so that the few megabytes a loop takes cost a handful of TLB entries instead of a
/// page walk on every step (a car crosses a 4 KiB page of samples per 0.1 s step).
template <class T>
struct SampleAllocator {
  using value_type = T;
  SampleAllocator() = default;
  template <class U>
  SampleAllocator(const SampleAllocator<U>&) {}  // NOLINT(google-explicit-constructor)
  T* allocate(std::size_t n) { return static_cast<T*>(allocate_samples(n * sizeof(T))); }
  void deallocate(T* p, std::size_t) { std::free(p); }
  template <class U>
  bool operator==(const SampleAllocator<U>&) const {
    return true;
  }
};

/// A point expressed in road coordinates.
struct RoadProjection {
  double s_m = 0.0;               ///< arc length of the foot point, m, in [0, length)
  double lateral_m = 0.0;         ///< signed lateral offset d, m, positive left of the driving direction
  double road_heading_rad = 0.0;  ///< tangent direction at the foot point, wrapped to (-pi, pi]
  double curvature_1pm = 0.0;     ///< curvature at the foot point, 1/m
  std::size_t index = 0;          ///< nearest sample; pass it as the hint of the next projection
};

/// A closed-loop road. Immutable after construction; projection is const and allocation-free.
///
/// The survey points (any spacing, in driving order) are interpolated by a periodic cubic spline in
/// chord-length parameter, which is C2 (so heading and curvature are continuous, also across the
/// seam where the loop closes), then resampled every ~sample_spacing_m of arc length; the spacing
/// is adjusted so that a whole number of samples fills the loop exactly.
class Road {
 public:
  /// Builds a road from survey points; `source` names them in error messages (e.g. the file path).
  /// Throws RoadError: fewer than 3 distinct points, non-finite values, repeated consecutive points,
  /// an open loop (see closes()), a centre line that crosses itself, or a curve tighter than the
  /// half lane width.
  static Road from_points(std::vector<SurveyPoint> points, const RoadOptions& options,
                          const std::string& source);

  /// Loads a CSV of survey points: one "x,y" pair in metres per line; an optional header line
  /// "x,y" (any column names), blank lines and lines starting with '#' are skipped. Throws RoadError
  /// naming the file, the line and the reason.
  static Road load_csv(const std::string& path, const RoadOptions& options = {});

  /// Total arc length of the loop, m.
  double length_m() const { return length_m_; }
  /// Lane width, m.
  double lane_width_m() const { return lane_width_m_; }
  /// Actual spacing of the samples, m (length / sample count).
  double sample_spacing_m() const { return spacing_m_; }
  /// Number of centre-line samples.
  std::size_t sample_count() const { return samples_.size(); }
  /// Sample i (0 <= i < sample_count()); sample i lies at arc length i * sample_spacing_m().
  const CentreSample& sample(std::size_t i) const { return samples_[i]; }
  /// All samples, in driving order.
  std::span<const CentreSample> samples() const { return samples_; }
  /// The survey points the road was built from (a repeated closing point removed).
  std::span<const SurveyPoint> survey_points() const { return survey_; }
  /// Largest |curvature| of the centre line, 1/m.
  double max_abs_curvature_1pm() const { return max_abs_curvature_1pm_; }

  /// Centre-line point at arc length s (any real s; wrapped onto the loop).
  CentreSample at(double s_m) const;

  /// Projects (x, y) onto the centre line searching near sample `hint` (O(1) when the point moved
  /// a bounded distance since the hint was computed: it jumps ahead by the along-track distance,
  /// then refines). Exact on circular arcs (osculating-circle interpolation between samples).
  RoadProjection project(double x_m, double y_m, std::size_t hint) const;

  /// Asks the processor to fetch the samples [index - before, index + after] that a coming projection
  /// near `index` will read: the road is megabytes and a car jumps ~90 samples (4 KiB) per step, past
  /// what hardware prefetchers predict. Touches nothing; any index is fine.
  void prefetch(std::size_t index, std::size_t before, std::size_t after) const {
    const std::size_t n = samples_.size();
    if (index >= before && index + after < n) {
      const char* first = reinterpret_cast<const char*>(&samples_[index - before]);
      const char* last = reinterpret_cast<const char*>(&samples_[index + after]) + sizeof(CentreSample);
      for (const char* p = first; p < last; p += 64) __builtin_prefetch(p);
    }
  }

  /// Projects (x, y) with a search over the whole loop (O(samples)); use it once, e.g. at reset.
  RoadProjection project_global(double x_m, double y_m) const;

 private:
  Road() = default;
  std::vector<SurveyPoint> survey_;
  std::vector<CentreSample, SampleAllocator<CentreSample>> samples_;
  double length_m_ = 0.0;
  double spacing_m_ = 0.0;
  double inv_spacing_m_ = 0.0;  // 1 / spacing_m_, 1/m
  double lane_width_m_ = 0.0;
  double max_abs_curvature_1pm_ = 0.0;
};

/// Wraps an angle to (-pi, pi], exactly for any finite input (inline: it runs several times per step).
inline double wrap_angle(double angle_rad) {
  constexpr double kPi = 3.14159265358979323846, kTwoPi = 2.0 * kPi;
  if (angle_rad > -kPi && angle_rad <= kPi) return angle_rad;
  // One turn off: a -/+ 2 pi is exact for |a| in [pi, 3 pi] (Sterbenz lemma).
  if (angle_rad > kPi && angle_rad <= 3.0 * kPi) return angle_rad - kTwoPi;
  if (angle_rad <= -kPi && angle_rad > -3.0 * kPi) return angle_rad + kTwoPi;
  // std::remainder is exact and lands in [-pi, pi]; -pi maps to pi.
  const double r = std::remainder(angle_rad, kTwoPi);
  return r <= -kPi ? r + kTwoPi : r;
}

}  // namespace kerb::sim
