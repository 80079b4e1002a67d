// Elapsed time and estimates of the time left, for the progress lines of kerb train (one per epoch)
// and kerb compare (one per finished run). Pure functions, so that their arithmetic is tested.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace kerb::cli {

/// A measured duration: "42 s", "1 min 40 s", "2 h 5 min" (rounded down to the unit shown).
std::string format_elapsed(double seconds);

/// An estimate, no finer than it can mean: "about 40 s" (to 5 s), "about 6 min", "about 2 h 10 min" (to 10 min).
std::string format_estimate(double seconds);

/// kerb train: the seconds that `remaining` more epochs take at the mean time of the `done` epochs
/// that took `elapsed` seconds; nothing without a finished epoch.
std::optional<double> epochs_time_left(double elapsed, std::int64_t done, std::int64_t remaining);

/// kerb compare: the seconds until the last run ends, if every run takes the mean of the `finished`
/// runs' durations: each running run (already `running_elapsed` seconds in) takes the rest of the
/// mean, and each of the `queued` runs starts on the first of the `jobs` slots to free up. Nothing
/// without a finished run.
std::optional<double> runs_time_left(const std::vector<double>& finished, const std::vector<double>& running_elapsed,
                                     std::size_t queued, int jobs);

/// kerb train's addition to an epoch line: "12 s elapsed, about 3 min left" (no estimate: elapsed only).
std::string train_progress(double elapsed, std::optional<double> left);

/// kerb compare's addition to a run's line: "3 of 15 done, 1 min 40 s elapsed, about 6 min left".
std::string compare_progress(std::size_t done, std::size_t total, double elapsed, std::optional<double> left);

}  // namespace kerb::cli
