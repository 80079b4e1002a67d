#include "kerb/agents/thread_pool.hpp"

#include <stdexcept>

namespace kerb::agents {

ThreadPool::ThreadPool(int threads) {
  if (threads < 1) throw std::invalid_argument("ThreadPool: needs at least 1 thread");
  for (int i = 1; i < threads; ++i) workers_.emplace_back([this] { worker_loop(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  for (auto& w : workers_) w.join();
}

int ThreadPool::hardware_threads() {
  const unsigned n = std::thread::hardware_concurrency();
  return n == 0 ? 1 : static_cast<int>(n);
}

void ThreadPool::run_tasks(std::size_t generation) {
  // Claims indices of `generation` under the lock (a handful of tasks per call: the lock is cheap)
  // until none is left, so a late worker can never run an old task with a new generation's index.
  for (;;) {
    TaskFn fn = nullptr;
    void* context = nullptr;
    std::size_t i = 0;
    {
      std::lock_guard lock(mutex_);
      if (generation != generation_ || next_ >= count_) return;
      i = next_++;
      fn = fn_;
      context = context_;
      ++running_;
    }
    std::exception_ptr error;
    try {
      fn(context, i);
    } catch (...) {
      error = std::current_exception();
    }
    {
      std::lock_guard lock(mutex_);
      if (error && !error_) error_ = error;
      --running_;
      ++finished_;
    }
    done_.notify_all();
  }
}

void ThreadPool::worker_loop() {
  std::size_t seen = 0;
  for (;;) {
    std::size_t generation = 0;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation = generation_;
    }
    run_tasks(generation);
  }
}

void ThreadPool::run(std::size_t n, TaskFn fn, void* context) {
  if (n == 0) return;
  std::size_t generation = 0;
  {
    std::lock_guard lock(mutex_);
    fn_ = fn;
    context_ = context;
    count_ = n;
    next_ = 0;
    finished_ = 0;
    error_ = nullptr;
    generation = ++generation_;
  }
  wake_.notify_all();
  run_tasks(generation);
  std::exception_ptr error;
  {
    std::unique_lock lock(mutex_);
    done_.wait(lock, [&] { return finished_ == count_ && running_ == 0; });
    fn_ = nullptr;
    context_ = nullptr;
    error = error_;
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace kerb::agents
