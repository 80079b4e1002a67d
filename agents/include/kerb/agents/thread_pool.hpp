// A small fixed-size thread pool for the synchronized learners: parallel_for(n, f) runs f(0..n-1)
// and returns when all have finished. Which thread runs which index is not fixed, so callers keep
// every index's work and randomness to itself (keyed by the index, never by the thread).
#pragma once

#include <condition_variable>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <type_traits>
#include <vector>

namespace kerb::agents {

/// Fixed worker threads; parallel_for() is synchronous and may be called repeatedly.
class ThreadPool {
 public:
  /// `threads` >= 1 threads in all (the caller's thread takes part, so threads - 1 workers).
  explicit ThreadPool(int threads);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  /// Threads taking part in parallel_for (workers + the caller).
  int threads() const { return static_cast<int>(workers_.size()) + 1; }

  /// Runs task(i) for every i in [0, n) over the threads and waits for all. The first exception a
  /// task throws is rethrown here after every task has finished. Allocates nothing.
  template <class Task>
  void parallel_for(std::size_t n, Task&& task) {
    run(
        n, [](void* context, std::size_t i) { (*static_cast<std::remove_reference_t<Task>*>(context))(i); },
        static_cast<void*>(&task));
  }

  /// The number of hardware threads (at least 1).
  static int hardware_threads();

 private:
  using TaskFn = void (*)(void* context, std::size_t index);
  void run(std::size_t n, TaskFn fn, void* context);
  void worker_loop();
  void run_tasks(std::size_t generation);  // claims and runs tasks of one parallel_for call

  std::vector<std::thread> workers_;
  std::mutex mutex_;  // guards everything below
  std::condition_variable wake_, done_;
  TaskFn fn_ = nullptr;
  void* context_ = nullptr;
  std::size_t count_ = 0, next_ = 0, finished_ = 0, generation_ = 0;
  int running_ = 0;
  bool stop_ = false;
  std::exception_ptr error_;
};

}  // namespace kerb::agents
