// FracH2_CompressWorkspace.hpp -- the host workspace every stage of the compression works in:
// Eigen views of flat host buffers (row-major, as the H2Matrix stores its factors), their
// allocation (huge-page advised, not initialised: the factors are written before they are
// read), the per-thread scratch of the per-node products, the request for one coupling block
// into a buffer, and the memory trace that shows which workspace sets the peak.
#ifndef FRACH2_COMPRESS_WORKSPACE_HPP
#define FRACH2_COMPRESS_WORKSPACE_HPP

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_Memory.hpp"

namespace frach2 {
namespace detail {
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MapM = Eigen::Map<RowMat>;
using CMapM = Eigen::Map<const RowMat>;
using HostVals = Kokkos::View<double*, Kokkos::HostSpace>;
using i64 = std::int64_t;

/// FRACH2_TRACE_MEMORY=1: the resident and peak memory after each phase of a compression
/// (stderr), to see which workspace sets the peak (benchmarks/paper/README.md), and the time
/// since the first trace (which phases the stage times leave out).
inline void traceMemory(const char* phase) {
  static const bool on = [] {
    const char* v = std::getenv("FRACH2_TRACE_MEMORY");
    return v != nullptr && v[0] == '1';
  }();
  static const auto t0 = std::chrono::steady_clock::now();
  if (on)
    std::fprintf(stderr, "frach2 memory: %-28s resident %8.1f MB, peak %8.1f MB, at %.3f s\n", phase,
                 currentResidentBytes() / 1e6, peakResidentBytes() / 1e6,
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
}

inline double compressClock() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

inline HostVals hostAlloc(const char* label, i64 n) {
  HostVals v(Kokkos::view_alloc(std::string(label), Kokkos::WithoutInitializing),
             static_cast<std::size_t>(std::max<i64>(n, 0)));
  adviseHugePages(v.data(), v.extent(0) * sizeof(double));
  return v;
}
using ColMat = Eigen::MatrixXd;
using MapCol = Eigen::Map<ColMat>;

/// Grow a host buffer (huge-page advised, not initialised) to at least n entries.
inline void growHost(HostVals& v, i64 n, const char* label) {
  if (static_cast<i64>(v.extent(0)) >= n) return;
  const i64 cap = std::max<i64>(n, static_cast<i64>(1.25 * double(v.extent(0))));
  v = HostVals();
  v = hostAlloc(label, cap);
}

/// Per-thread scratch for the per-node stacks (up to a few MB each): allocating them per
/// node made glibc map/unmap fresh pages every time (page faults were ~30 % of the run).
inline double* scratch(int slot, std::size_t n) {
  thread_local std::vector<double> buf[3];
  if (buf[slot].size() < n) buf[slot].resize(std::max(n, buf[slot].size() * 3 / 2));
  return buf[slot].data();
}

/// One block to fetch: (row, col) of level l, its index in the level CSR, and its offset in
/// the caller's buffer (raw block r0_row x r0_col, row-major).
struct BlockReq {
  i64 row, col, bidx, off;
};

}  // namespace detail
}  // namespace frach2

#endif
