// A training run's state as checkpoints keep it for resuming: named vectors of 64-bit words (reals as
// their IEEE-754 bits, so a round trip is exact), with a writer and a reader that names the entry it
// fails on.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "kerb/agents/adam.hpp"
#include "kerb/sim/rng.hpp"

namespace kerb::agents {

/// Named vectors of 64-bit words, in order: what a run's continuation depends on beyond the policy,
/// critics, normalizer and algorithm state (random streams, optimizer moments, counters, ...).
using NamedWords = std::vector<std::pair<std::string, std::vector<std::uint64_t>>>;

/// Appends entries to a NamedWords.
class StateWriter {
 public:
  /// Appends to `out` (which must outlive the writer).
  explicit StateWriter(NamedWords& out) : out_(out) {}
  /// An entry of raw words.
  void words(std::string name, std::vector<std::uint64_t> words);
  /// An entry of reals, each stored as its bits.
  void reals(std::string name, const Eigen::Ref<const Eigen::VectorXd>& values);
  /// An entry of signed integers (two's complement).
  void integers(std::string name, const std::vector<std::int64_t>& values);
  /// An entry of six words: a random stream's state (sim::Rng::words()).
  void stream(std::string name, const sim::Rng& rng);
  /// Three entries of an optimizer: NAME.step_count, NAME.first_moment, NAME.second_moment.
  void adam(const std::string& name, const Adam& adam);

 private:
  NamedWords& out_;
};

/// Reads the entries of a NamedWords by name. Every failure throws std::invalid_argument naming the
/// entry and what is wrong with it (missing, another size, a non-finite real).
class StateReader {
 public:
  /// Reads `in` (which must outlive the reader). Throws on an entry name given twice.
  explicit StateReader(const NamedWords& in);
  /// The words of entry `name`; with count >= 0, it must hold exactly that many.
  const std::vector<std::uint64_t>& words(const std::string& name, std::int64_t count = -1);
  /// Entry `name` as `count` finite reals (count < 0: any number).
  Eigen::VectorXd reals(const std::string& name, std::int64_t count = -1);
  /// Entry `name` as `count` signed integers.
  std::vector<std::int64_t> integers(const std::string& name, std::int64_t count);
  /// Restores `rng` from entry `name`, a random stream's six words.
  void stream(const std::string& name, sim::Rng& rng);
  /// Restores `adam` from the entries StateWriter::adam() wrote under `name` (moments of adam.size()).
  void adam(const std::string& name, Adam& adam);
  /// The entries whose names start with `prefix`, the prefix taken off (marked read).
  NamedWords take_prefix(const std::string& prefix);
  /// Throws naming the first entry that none of the calls above read (a state of something else).
  void expect_all_read() const;

 private:
  const NamedWords& in_;
  std::set<std::string> read_;
};

}  // namespace kerb::agents
