// FracH2_HostParallel.cpp -- the persistent host thread pool behind hostParallelFor
// (FracH2_HostParallel.hpp).
#include "FracH2_HostParallel.hpp"

#include <condition_variable>
#include <cstdlib>
#include <system_error>
#include <thread>
#include <vector>

#if defined(__linux__)
#include <sched.h>
#endif

namespace frach2 {
namespace detail {

namespace {
std::atomic<int>& threadsStartedCounter() {
  static std::atomic<int> n(0);
  return n;
}
}  // namespace

// (FRACH2_HOST_THREADS, else the affinity mask, else the hardware threads; at most 16.)
int hostThreads() {
  static const int n = [] {
    if (const char* e = std::getenv("FRACH2_HOST_THREADS")) {
      const int v = std::atoi(e);
      if (v >= 1) return v;
    }
    unsigned h = std::thread::hardware_concurrency();
#if defined(__linux__)
    cpu_set_t set;
    CPU_ZERO(&set);
    if (sched_getaffinity(0, sizeof(set), &set) == 0 && CPU_COUNT(&set) > 0)
      h = static_cast<unsigned>(CPU_COUNT(&set));
#endif
    return static_cast<int>(std::min(16u, std::max(1u, h)));
  }();
  return n;
}

/// The host worker threads, started once on first use and kept for the process's life:
/// starting threads per loop cost their start-up on every call and threw away each
/// worker's thread_local scratch (the compression's per-node stacks, FracH2_CompressWorkspace.hpp)
/// every time.  One job at a time: run(job, n) makes up to n - 1 workers and the calling
/// thread call job() once each and returns when all have returned.  A call made while the
/// pool is busy (from inside a job, or from a second user thread) is told so (returns
/// false) and the caller runs its loop itself: no deadlock, no oversubscription.
namespace {
class HostThreadPool {
 public:
  static HostThreadPool& instance() {
    static HostThreadPool pool(hostThreads() - 1);
    return pool;
  }

  /// Workers started (may be fewer than asked if the process may not create threads).
  int workers() const { return static_cast<int>(threads_.size()); }

  bool run(HostJob job, int n) {
    // inside_job() first: try_lock on a mutex this thread already holds is undefined.
    if (inside_job() || threads_.empty()) return false;
    std::unique_lock<std::mutex> busy(busy_, std::try_to_lock);
    if (!busy.owns_lock()) return false;
    const int helpers = std::min(n - 1, workers());
    {
      std::lock_guard<std::mutex> lock(m_);
      job_ = job;
      wanted_ = helpers;
      taken_ = 0;
      running_ = helpers;
      ++generation_;
    }
    cv_start_.notify_all();
    inside_job() = true;
    job.run(job.context);
    inside_job() = false;
    std::unique_lock<std::mutex> lock(m_);
    cv_done_.wait(lock, [&] { return running_ == 0; });
    job_ = HostJob();
    return true;
  }

  HostThreadPool(const HostThreadPool&) = delete;
  HostThreadPool& operator=(const HostThreadPool&) = delete;

  ~HostThreadPool() {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_ = true;
    }
    cv_start_.notify_all();
    for (auto& t : threads_) t.join();
  }

 private:
  explicit HostThreadPool(int n) {
    threads_.reserve(std::max(0, n));
    for (int k = 0; k < n; ++k) {
      try {
        threads_.emplace_back([this] { loop(); });
        ++threadsStartedCounter();
      } catch (const std::system_error&) {
        break;  // fewer workers; the caller takes their share
      }
    }
  }

  static bool& inside_job() {
    thread_local bool inside = false;
    return inside;
  }

  void loop() {
    inside_job() = true;  // a loop inside a job runs on the thread that reached it
    std::uint64_t seen = 0;
    for (;;) {
      HostJob job;
      {
        std::unique_lock<std::mutex> lock(m_);
        cv_start_.wait(lock, [&] { return stop_ || (generation_ != seen && taken_ < wanted_); });
        if (stop_) return;
        seen = generation_;
        ++taken_;
        job = job_;
      }
      job.run(job.context);  // the job catches its own exceptions (hostParallelFor's work does)
      {
        std::lock_guard<std::mutex> lock(m_);
        --running_;
      }
      cv_done_.notify_one();
    }
  }

  std::vector<std::thread> threads_;
  std::mutex busy_;  // held by the one caller whose job runs
  std::mutex m_;
  std::condition_variable cv_start_, cv_done_;
  HostJob job_;
  std::uint64_t generation_ = 0;
  int wanted_ = 0, taken_ = 0, running_ = 0;
  bool stop_ = false;
};

}  // namespace

bool runOnHostThreads(HostJob job, int n) { return HostThreadPool::instance().run(job, n); }
int hostThreadPoolWorkers() { return HostThreadPool::instance().workers(); }
int hostThreadsStarted() { return threadsStartedCounter().load(); }

}  // namespace detail
}  // namespace frach2
