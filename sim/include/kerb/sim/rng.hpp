// A small, fast, portable random number generator. std::uniform_real_distribution and
// std::normal_distribution are implementation-defined, so results would differ between standard
// libraries; these are defined here bit for bit.
#pragma once

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <stdexcept>

namespace kerb::sim {

/// SplitMix64 step (Steele, Lea, Flood 2014): mixes a 64-bit state into a well-distributed output.
inline std::uint64_t splitmix64(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// xoshiro256** (Blackman and Vigna 2018). Streams are keyed by (seed, stream index), never by thread.
class Rng {
 public:
  /// Seeds stream `stream` of `seed` (e.g. stream = learner index).
  explicit Rng(std::uint64_t seed = 0, std::uint64_t stream = 0) {
    std::uint64_t sm = seed ^ (0xD1B54A32D192ED03ULL * (stream + 1));
    for (auto& word : s_) word = splitmix64(sm);
  }

  /// Next 64 random bits.
  std::uint64_t next_u64() {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

  /// Uniform double in [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(next_u64() >> 11) * 0x1.0p-53; }

  /// Uniform double in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }

  /// Standard normal sample (Box-Muller; one of the pair is kept for the next call).
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - uniform();  // in (0, 1]
    const double u2 = uniform();
    const double radius = std::sqrt(-2.0 * std::log(u1));
    const double angle = 2.0 * std::numbers::pi * u2;
    spare_ = radius * std::sin(angle);
    has_spare_ = true;
    return radius * std::cos(angle);
  }

  /// The generator's whole state, for resuming a run exactly: the four xoshiro256** words, whether a
  /// spare normal is kept (0 or 1) and that spare's IEEE-754 bits.
  using Words = std::array<std::uint64_t, 6>;
  /// The state as words (see Words).
  Words words() const {
    return {s_[0], s_[1], s_[2], s_[3], has_spare_ ? 1u : 0u, std::bit_cast<std::uint64_t>(spare_)};
  }
  /// Continues from words() of another generator. Throws std::invalid_argument on an all-zero xoshiro
  /// state (which never leaves zero), a spare flag other than 0 or 1, or a non-finite spare.
  void set_words(const Words& w) {
    if ((w[0] | w[1] | w[2] | w[3]) == 0) throw std::invalid_argument("random stream: all-zero state");
    if (w[4] > 1) throw std::invalid_argument("random stream: spare flag must be 0 or 1");
    const double spare = std::bit_cast<double>(w[5]);
    if (!std::isfinite(spare)) throw std::invalid_argument("random stream: non-finite spare normal");
    for (int k = 0; k < 4; ++k) s_[k] = w[static_cast<std::size_t>(k)];
    has_spare_ = w[4] == 1;
    spare_ = spare;
  }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t s_[4] = {};
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace kerb::sim
