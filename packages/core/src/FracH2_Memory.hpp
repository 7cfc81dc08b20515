// FracH2_Memory.hpp -- host memory queries used by the pre-allocation checks.
#ifndef FRACH2_MEMORY_HPP
#define FRACH2_MEMORY_HPP

#include <cstddef>
#include <cstdint>
#include <string>

namespace frach2 {

/// MemAvailable from /proc/meminfo in bytes; -1 if it cannot be read.
std::int64_t availableHostMemoryBytes();

/// The one pre-allocation check: throws std::invalid_argument "<what> needs <bytes>, but only
/// <MemAvailable> is available (MemAvailable in /proc/meminfo); <remedy>" if bytes exceeds
/// fraction x the available host memory.  No check when it cannot be read (-1: a container
/// without /proc, say): the allocation itself then reports a failure.
/// (estimated: "needs an estimated <bytes>".)
void requireHostMemory(double bytes, const std::string& what, const std::string& remedy, double fraction = 1.0,
                       bool estimated = false);

/// Free and total memory of the current GPU in bytes (cudaMemGetInfo) in a CUDA build of
/// Kokkos; {-1, -1} in a host-only build or when the query fails.
struct DeviceMemory {
  std::int64_t free = -1, total = -1;
};
DeviceMemory deviceMemory();

/// The device's pre-allocation check: throws std::invalid_argument "<what> needs <bytes> of GPU
/// memory, but only <free> of the card's <total> is free (cudaMemGetInfo); <remedy>" if bytes
/// exceeds the free device memory.  No check in a host-only build (deviceMemory() = -1).
void requireDeviceMemory(double bytes, const std::string& what, const std::string& remedy, bool estimated = false);

/// What requireDeviceMemory checks, on given numbers (free < 0: no check), so that the refusal
/// and its message can be tested without a GPU.
void requireDeviceMemoryFits(double bytes, const DeviceMemory& device, const std::string& what,
                             const std::string& remedy, bool estimated = false);

/// Throws std::runtime_error "<what>: a GPU kernel failed: <CUDA error name>: <description>" if
/// the device holds an error from a kernel launch (cudaGetLastError: a launch with too many
/// resources, an invalid configuration) or from a kernel's execution (after a fence).  Kokkos
/// 3.4 checks launches only with KOKKOS_ENABLE_DEBUG_BOUNDS_CHECK, so without this a failed
/// launch leaves its output unwritten and nothing is said.  A no-op in a host-only build.
void checkDeviceErrors(const std::string& what);

/// Peak resident set size of this process (getrusage ru_maxrss) in bytes.
std::int64_t peakResidentBytes();

/// Resident set size of this process now (/proc/self/statm) in bytes; -1 where unknown.
std::int64_t currentResidentBytes();

/// Hands freed heap memory back to the operating system (glibc malloc_trim; a no-op
/// elsewhere): many per-node std::vectors freed at once otherwise stay resident and the next
/// large allocation comes on top of them.
void releaseFreedHeap();

/// Ask the kernel to back [p, p+bytes) with transparent huge pages (madvise
/// MADV_HUGEPAGE on the 2 MiB-aligned interior).  Host memory only; a no-op elsewhere or
/// when unsupported.  Cuts page-fault time of the first touch (a large part of the build
/// on a VM) and TLB misses of the apply.
void adviseHugePages(void* p, std::size_t bytes);

/// "12.34 GiB" style formatting.
std::string formatBytes(double bytes);

}  // namespace frach2

#endif
