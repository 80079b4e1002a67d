// The progress lines' elapsed times and estimates of the time left (kerb train, kerb compare).
#include "progress_time.hpp"

#include <gtest/gtest.h>

namespace kerb::cli {
namespace {

TEST(ProgressTime, ElapsedIsRoundedDownToTheUnitShown) {
  EXPECT_EQ(format_elapsed(0.4), "0 s");
  EXPECT_EQ(format_elapsed(59.9), "59 s");
  EXPECT_EQ(format_elapsed(100.0), "1 min 40 s");
  EXPECT_EQ(format_elapsed(3599.0), "59 min 59 s");
  EXPECT_EQ(format_elapsed(2 * 3600 + 5 * 60 + 59), "2 h 5 min");
  EXPECT_EQ(format_elapsed(-1.0), "0 s");
}

TEST(ProgressTime, EstimatesAreNoFinerThanTheyMean) {
  EXPECT_EQ(format_estimate(0.0), "about 5 s");
  EXPECT_EQ(format_estimate(41.0), "about 40 s");
  EXPECT_EQ(format_estimate(58.0), "about 1 min");
  EXPECT_EQ(format_estimate(389.0), "about 6 min");
  EXPECT_EQ(format_estimate(3580.0), "about 1 h");
  EXPECT_EQ(format_estimate(2 * 3600 + 12 * 60), "about 2 h 10 min");
}

TEST(ProgressTime, EpochsLeftAtTheMeanEpochTime) {
  EXPECT_FALSE(epochs_time_left(3.0, 0, 10).has_value());  // no epoch finished: no basis
  EXPECT_DOUBLE_EQ(*epochs_time_left(12.0, 4, 96), 288.0);  // 3 s an epoch
  EXPECT_DOUBLE_EQ(*epochs_time_left(12.0, 4, 0), 0.0);
  EXPECT_EQ(train_progress(12.0, epochs_time_left(12.0, 4, 96)), "12 s elapsed, about 5 min left");
  EXPECT_EQ(train_progress(12.0, epochs_time_left(12.0, 4, 0)), "12 s elapsed");  // the last epoch
  EXPECT_EQ(train_progress(0.5, std::nullopt), "0 s elapsed");
}

TEST(ProgressTime, RunsLeftFillTheJobSlots) {
  EXPECT_FALSE(runs_time_left({}, {5.0}, 3, 2).has_value());  // no run finished: no basis
  // 3 runs of 40 s done; 2 running for 10 s (30 s to go each), 10 queued on 2 slots: 5 more each.
  EXPECT_DOUBLE_EQ(*runs_time_left({30.0, 40.0, 50.0}, {10.0, 10.0}, 10, 2), 30.0 + 5 * 40.0);
  // One slot busy for 30 s more, one idle: 3 queued runs go idle slot, busy slot, idle slot.
  EXPECT_DOUBLE_EQ(*runs_time_left({40.0}, {10.0}, 3, 2), 80.0);
  // A running run past the mean counts as about to end; nothing queued: the longest rest.
  EXPECT_DOUBLE_EQ(*runs_time_left({40.0}, {50.0, 25.0}, 0, 2), 15.0);
  // One run at a time: the runs queue one after the other.
  EXPECT_DOUBLE_EQ(*runs_time_left({10.0, 20.0}, {5.0}, 4, 1), 10.0 + 4 * 15.0);
  EXPECT_DOUBLE_EQ(*runs_time_left({10.0}, {}, 0, 4), 0.0);  // all done
}

TEST(ProgressTime, CompareLineSaysWhatIsDoneAndLeft) {
  EXPECT_EQ(compare_progress(3, 15, 100.0, 360.0), "3 of 15 done, 1 min 40 s elapsed, about 6 min left");
  EXPECT_EQ(compare_progress(1, 15, 100.0, std::nullopt), "1 of 15 done, 1 min 40 s elapsed");
  EXPECT_EQ(compare_progress(15, 15, 500.0, 0.0), "15 of 15 done, 8 min 20 s elapsed");
}

}  // namespace
}  // namespace kerb::cli
