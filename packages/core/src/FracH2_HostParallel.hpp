// FracH2_HostParallel.hpp -- host threads for host-only loops (Debian's Kokkos is Serial-only).
#ifndef FRACH2_HOST_PARALLEL_HPP
#define FRACH2_HOST_PARALLEL_HPP

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <functional>
#include <mutex>
#include <system_error>
#include <thread>
#include <vector>

#if defined(__linux__)
#include <sched.h>
#endif

namespace frach2 {
namespace detail {

/// Host threads for the host-only loops below: FRACH2_HOST_THREADS if set (>= 1), else the
/// CPUs this process may run on (its affinity mask: mpirun binding each rank to a core gives
/// one thread per rank, not a rank's threads sharing its one core), else the hardware
/// threads; at most 16.
inline int hostThreads() {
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
class HostThreadPool {
 public:
  static HostThreadPool& instance() {
    static HostThreadPool pool(hostThreads() - 1);
    return pool;
  }

  /// Workers started (may be fewer than asked if the process may not create threads).
  int workers() const { return static_cast<int>(threads_.size()); }

  /// Threads ever started by the pool (for tests: it stays at workers() however many loops run).
  static std::atomic<int>& threadsStarted() {
    static std::atomic<int> n(0);
    return n;
  }

  template <class Job>
  bool run(const Job& job, int n) {
    // inside_job() first: try_lock on a mutex this thread already holds is undefined.
    if (inside_job() || threads_.empty()) return false;
    std::unique_lock<std::mutex> busy(busy_, std::try_to_lock);
    if (!busy.owns_lock()) return false;
    const int helpers = std::min(n - 1, workers());
    {
      std::lock_guard<std::mutex> lock(m_);
      job_ = [&job] { job(); };
      wanted_ = helpers;
      taken_ = 0;
      running_ = helpers;
      ++generation_;
    }
    cv_start_.notify_all();
    inside_job() = true;
    job();
    inside_job() = false;
    std::unique_lock<std::mutex> lock(m_);
    cv_done_.wait(lock, [&] { return running_ == 0; });
    job_ = nullptr;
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
        ++threadsStarted();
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
      std::function<void()> job;
      {
        std::unique_lock<std::mutex> lock(m_);
        cv_start_.wait(lock, [&] { return stop_ || (generation_ != seen && taken_ < wanted_); });
        if (stop_) return;
        seen = generation_;
        ++taken_;
        job = job_;
      }
      job();  // the job catches its own exceptions (hostParallelFor's work does)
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
  std::function<void()> job_;
  std::uint64_t generation_ = 0;
  int wanted_ = 0, taken_ = 0, running_ = 0;
  bool stop_ = false;
};

/// f(i) for i in [b, e) on hostThreads() threads (the persistent HostThreadPool plus the
/// caller), dynamically scheduled (per-node work varies with the ranks).  Only for
/// host-only loops whose iterations write disjoint outputs (the compression's Eigen work
/// per node / block, the kernel evaluations of the construction on a Serial host):
/// Debian's Kokkos has only the Serial backend, so these loops would otherwise use one of
/// the machine's cores.  A loop reached inside another (or while another user thread's
/// loop holds the pool) runs on its calling thread alone.
/// An exception in any iteration is rethrown here after all threads have finished.
template <class F>
void hostParallelFor(std::int64_t b, std::int64_t e, const F& f) {
  const int nt = hostThreads();
  if (nt <= 1 || e - b < 2) {
    for (std::int64_t i = b; i < e; ++i) f(i);
    return;
  }
  const std::int64_t grain = std::max<std::int64_t>(1, (e - b) / (16 * nt));
  std::atomic<std::int64_t> next(b);
  std::mutex err_mutex;
  std::exception_ptr err;
  auto work = [&]() {
    try {
      for (;;) {
        const std::int64_t i0 = next.fetch_add(grain);
        if (i0 >= e) break;
        const std::int64_t i1 = std::min(e, i0 + grain);
        for (std::int64_t i = i0; i < i1; ++i) f(i);
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(err_mutex);
      if (!err) err = std::current_exception();
      next.store(e);
    }
  };
  const int n = static_cast<int>(std::min<std::int64_t>(nt, e - b));
  if (!HostThreadPool::instance().run(work, n)) work();
  if (err) std::rethrow_exception(err);
}

}  // namespace detail
}  // namespace frach2

#endif
