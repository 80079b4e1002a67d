// Running per-entry mean and variance of observations, and the clipped standardization built on
// them. Statistics are kept as (count, mean, M2) and combined with the parallel-merge formulas of
// Chan, Golub and LeVeque (1979), so per-learner statistics can be merged in a fixed order and the
// result does not depend on how samples were split over threads.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace kerb::agents {

/// Settings of a RunningNormalizer.
struct NormalizerConfig {
  double clip = 10.0;     ///< normalized values are clipped to +-clip, in standard deviations
  double epsilon = 1e-8;  ///< added to the variance before the square root, (observation units)^2
};

/// Per-entry running statistics of vectors (batches column-major: dim x B), and
/// normalize(x) = clip((x - mean) / sqrt(var + eps), -clip, clip).
class RunningNormalizer {
 public:
  /// Statistics of `dim`-entry vectors, empty (mean 0, variance 1). Throws std::invalid_argument on bad
  /// settings.
  explicit RunningNormalizer(Eigen::Index dim = 0, NormalizerConfig config = {});

  /// Adds the columns of batch (dim x B) to the statistics; ignored while frozen.
  void update(const Eigen::Ref<const Eigen::MatrixXd>& batch);
  /// Adds another normalizer's statistics (same dim) as if its samples had been update()d here;
  /// ignored while frozen. Merging a, b, c in that order gives the same bits on every run.
  void merge(const RunningNormalizer& other);

  /// Writes normalize(x) into out (both dim x B; out may be x).
  void normalize(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::Ref<Eigen::MatrixXd> out) const;
  /// normalize(x), allocating the result.
  Eigen::MatrixXd normalize(const Eigen::Ref<const Eigen::MatrixXd>& x) const;

  /// Stops (true) or resumes (false) updates, e.g. for evaluation or a loaded policy.
  void set_frozen(bool frozen) { frozen_ = frozen; }
  /// Whether updates are ignored.
  bool frozen() const { return frozen_; }

  /// Entries per vector.
  Eigen::Index dim() const { return mean_.size(); }
  /// Settings.
  const NormalizerConfig& config() const { return config_; }
  /// Number of vectors seen.
  std::uint64_t count() const { return count_; }
  /// Running mean per entry (0 before any sample).
  const Eigen::VectorXd& mean() const { return mean_; }
  /// Sum of squared deviations from the mean per entry (Welford's M2).
  const Eigen::VectorXd& m2() const { return m2_; }
  /// Population variance M2 / count per entry; 1 before two samples (no spread known yet).
  Eigen::VectorXd variance() const;

  /// Replaces the statistics (for loading): count, mean (dim) and M2 (dim, >= 0). Throws
  /// std::invalid_argument on sizes or values out of range.
  void set_statistics(std::uint64_t count, const Eigen::VectorXd& mean, const Eigen::VectorXd& m2);

 private:
  // Merges (count, mean, M2) of a sample set into the statistics.
  template <typename Mean, typename M2>
  void merge_statistics(std::uint64_t count, const Mean& mean, const M2& m2);

  NormalizerConfig config_;
  std::uint64_t count_ = 0;
  Eigen::VectorXd mean_, m2_;
  bool frozen_ = false;
};

}  // namespace kerb::agents
