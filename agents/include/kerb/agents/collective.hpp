// The processes of one training run spread over several (kerb train under mpirun): each owns a
// contiguous share of the learners, and what they must agree on (the learners' samples, their states
// in a checkpoint, a stop request) passes through this interface. The CLI implements it with MPI;
// agents, algorithms and training never call MPI themselves.
#pragma once

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

namespace kerb::agents {

/// The ranks of one run. Every rank makes the same calls in the same order (collective calls).
class Collective {
 public:
  virtual ~Collective() = default;
  /// This process's rank, 0 to size() - 1 (rank 0 writes the run's files).
  virtual int rank() const = 0;
  /// Ranks of the run.
  virtual int size() const = 0;
  /// Every rank's `mine`, in rank order, on every rank.
  virtual std::vector<std::string> all_gather(const std::string& mine) const = 0;

  /// The learners [first, second) of `learners` that `rank` owns: contiguous shares in rank order, the
  /// first learners % size() ranks one learner more (a rank may own none).
  std::pair<std::size_t, std::size_t> share(std::size_t learners, int rank) const {
    const auto n = static_cast<std::size_t>(size()), r = static_cast<std::size_t>(rank);
    const std::size_t base = learners / n, extra = learners % n;
    const std::size_t first = r * base + (r < extra ? r : extra);
    return {first, first + base + (r < extra ? 1 : 0)};
  }
  /// Whether `flag` is true on any rank.
  bool any(bool flag) const {
    for (const std::string& f : all_gather(flag ? "1" : "0"))
      if (f == "1") return true;
    return false;
  }
};

}  // namespace kerb::agents
