// Progress lines' times (see progress_time.hpp).
#include "progress_time.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <numeric>
#include <queue>

namespace kerb::cli {

std::string format_elapsed(double seconds) {
  const auto s = static_cast<std::int64_t>(std::max(0.0, std::floor(seconds)));
  if (s < 60) return fmt::format("{} s", s);
  if (s < 3600) return fmt::format("{} min {} s", s / 60, s % 60);
  return fmt::format("{} h {} min", s / 3600, s % 3600 / 60);
}

std::string format_estimate(double seconds) {
  seconds = std::max(0.0, seconds);
  if (seconds < 57.5) return fmt::format("about {} s", std::max<std::int64_t>(5, std::llround(seconds / 5) * 5));
  const std::int64_t minutes = std::llround(seconds / 60);
  if (minutes < 60) return fmt::format("about {} min", minutes);
  const std::int64_t tens = std::llround(seconds / 600);  // of minutes
  if (tens % 6 == 0) return fmt::format("about {} h", tens / 6);
  return fmt::format("about {} h {} min", tens / 6, tens % 6 * 10);
}

std::optional<double> epochs_time_left(double elapsed, std::int64_t done, std::int64_t remaining) {
  if (done <= 0) return std::nullopt;
  return elapsed / static_cast<double>(done) * static_cast<double>(std::max<std::int64_t>(0, remaining));
}

std::optional<double> runs_time_left(const std::vector<double>& finished, const std::vector<double>& running_elapsed,
                                     std::size_t queued, int jobs) {
  if (finished.empty()) return std::nullopt;
  const double mean = std::accumulate(finished.begin(), finished.end(), 0.0) / static_cast<double>(finished.size());
  // When each slot frees up: the running runs' rest of the mean, 0 for an idle slot.
  std::priority_queue<double, std::vector<double>, std::greater<>> slots;
  for (const double e : running_elapsed) slots.push(std::max(0.0, mean - e));
  for (int k = static_cast<int>(running_elapsed.size()); k < jobs; ++k) slots.push(0.0);
  if (slots.empty()) slots.push(0.0);
  double end = 0.0;
  for (std::size_t k = 0; k < queued; ++k) {  // the next run takes the first slot to free up
    const double start = slots.top();
    slots.pop();
    slots.push(start + mean);
  }
  for (; !slots.empty(); slots.pop()) end = std::max(end, slots.top());
  return end;
}

std::string train_progress(double elapsed, std::optional<double> left) {
  std::string out = format_elapsed(elapsed) + " elapsed";
  if (left && *left > 0.0) out += ", " + format_estimate(*left) + " left";
  return out;
}

std::string compare_progress(std::size_t done, std::size_t total, double elapsed, std::optional<double> left) {
  std::string out = fmt::format("{} of {} done, {} elapsed", done, total, format_elapsed(elapsed));
  if (left && done < total) out += ", " + format_estimate(*left) + " left";
  return out;
}

}  // namespace kerb::cli
