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
