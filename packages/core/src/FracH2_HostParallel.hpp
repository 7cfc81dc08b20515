// FracH2_HostParallel.hpp -- host threads for host-only loops (Debian's Kokkos is Serial-only).
#ifndef FRACH2_HOST_PARALLEL_HPP
#define FRACH2_HOST_PARALLEL_HPP

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <mutex>
#include <system_error>
#include <thread>
#include <vector>

namespace frach2 {
namespace detail {

/// Host threads for the host-only loops below: FRACH2_HOST_THREADS if set (>= 1), else the
/// hardware threads (at most 16).
inline int hostThreads() {
  static const int n = [] {
    if (const char* e = std::getenv("FRACH2_HOST_THREADS")) {
      const int v = std::atoi(e);
      if (v >= 1) return v;
    }
    const unsigned h = std::thread::hardware_concurrency();
    return static_cast<int>(std::min(16u, std::max(1u, h)));
  }();
  return n;
}

/// f(i) for i in [b, e) on hostThreads() threads, dynamically scheduled (per-node work
/// varies with the ranks).  Only for host-only loops whose iterations write disjoint
/// outputs (the compression's Eigen work per node / block, the kernel evaluations of the
/// construction on a Serial host): Debian's Kokkos has only the Serial backend, so these
/// loops would otherwise use one of the machine's cores.
/// An exception in any iteration is rethrown here after all threads have joined.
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
  std::vector<std::thread> pool;
  const int extra = static_cast<int>(std::min<std::int64_t>(nt - 1, e - b - 1));
  pool.reserve(extra);
  // A thread that cannot be created (std::system_error: a process limit, say) only means
  // fewer workers: the calling thread and the others take its share of the iterations.
  for (int k = 0; k < extra; ++k) {
    try {
      pool.emplace_back(work);
    } catch (const std::system_error&) {
      break;
    }
  }
  work();
  for (auto& th : pool) th.join();
  if (err) std::rethrow_exception(err);
}

}  // namespace detail
}  // namespace frach2

#endif
