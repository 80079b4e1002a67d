// Collective::share: the learners split into contiguous shares in rank order, checked against every
// split of up to 40 learners over up to 9 ranks; Collective::any over the gathered flags.
#include "kerb/agents/collective.hpp"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace kerb::agents {
namespace {

// A run of `size` ranks seen from rank `rank`, whose all_gather returns `flags` (the arithmetic of
// share() and any() needs no other rank).
class Seen : public Collective {
 public:
  Seen(int rank, int size, std::vector<std::string> flags = {})
      : rank_(rank), size_(size), flags_(std::move(flags)) {}
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  std::vector<std::string> all_gather(const std::string&) const override { return flags_; }

 private:
  int rank_, size_;
  std::vector<std::string> flags_;
};

TEST(Collective, SharesAreContiguousInRankOrderAndAsEvenAsPossible) {
  for (int size = 1; size <= 9; ++size) {
    for (std::size_t learners = 0; learners <= 40; ++learners) {
      const Seen c(0, size);
      std::size_t next = 0, smallest = learners, largest = 0;
      for (int r = 0; r < size; ++r) {
        const auto [first, end] = c.share(learners, r);
        EXPECT_EQ(first, next) << learners << " learners, " << size << " ranks, rank " << r;
        ASSERT_GE(end, first);
        smallest = std::min(smallest, end - first);
        largest = std::max(largest, end - first);
        next = end;
      }
      EXPECT_EQ(next, learners) << learners << " learners over " << size << " ranks";
      EXPECT_LE(largest - smallest, 1u) << learners << " learners over " << size << " ranks";
    }
  }
}

TEST(Collective, AnyIsTrueWhenOneRankRaisesItsFlag) {
  EXPECT_FALSE(Seen(0, 3, {"0", "0", "0"}).any(false));
  EXPECT_TRUE(Seen(0, 3, {"0", "0", "1"}).any(false));
  EXPECT_TRUE(Seen(0, 1, {"1"}).any(true));
}

}  // namespace
}  // namespace kerb::agents
