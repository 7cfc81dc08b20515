// FracH2_HostParallel.hpp -- host threads for host-only loops (Debian's Kokkos is Serial-only).
// The interface only: the persistent thread pool behind it is compiled into libfrach2_core
// (FracH2_HostParallel.cpp), so that an application sees a parallel for, not the pool.
#ifndef FRACH2_HOST_PARALLEL_HPP
#define FRACH2_HOST_PARALLEL_HPP

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <exception>
#include <functional>
#include <mutex>

namespace frach2 {
namespace detail {

/// Host threads for the host-only loops below: FRACH2_HOST_THREADS if set (>= 1), else the
/// CPUs this process may run on (its affinity mask: mpirun binding each rank to a core gives
/// one thread per rank, not a rank's threads sharing its one core), else the hardware
/// threads; at most 16.
int hostThreads();

/// A job for the pool, not owning what it calls: run(context).  (Not a std::function: that
/// allocates for a callable larger than its small buffer, and the pool would copy it once per
/// worker; the apply runs many short parallel loops.)
struct HostJob {
  void (*run)(void* context) = nullptr;
  void* context = nullptr;
};

/// job.run(job.context) once on each of up to n threads (the pool's workers and the calling
/// thread), returning when all have returned; false (nothing run) when the pool is busy (a call
/// from inside a job, or while a second user thread's job runs) or has no workers: the caller
/// then runs its loop itself (no deadlock, no oversubscription).  The job catches its own
/// exceptions.
bool runOnHostThreads(HostJob job, int n);
/// The same for any callable f() (called, not copied: it must outlive the call, as it does).
template <class F>
bool runOnHostThreads(F& f, int n) {
  return runOnHostThreads(HostJob{[](void* c) { (*static_cast<F*>(c))(); }, &f}, n);
}
inline bool runOnHostThreads(const std::function<void()>& job, int n) {
  return runOnHostThreads(HostJob{[](void* c) { (*static_cast<const std::function<void()>*>(c))(); },
                                  const_cast<std::function<void()>*>(&job)},
                          n);
}

/// The pool's workers (hostThreads() - 1 unless the process may not create threads), starting
/// it if need be; and the threads it has ever started (for tests: that stays at the workers
/// however many loops run).
int hostThreadPoolWorkers();
int hostThreadsStarted();

/// f(i) for i in [b, e) on hostThreads() threads (the persistent pool of FracH2_HostParallel.cpp plus the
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
  if (!runOnHostThreads(work, n)) work();
  if (err) std::rethrow_exception(err);
}

}  // namespace detail
}  // namespace frach2

#endif
