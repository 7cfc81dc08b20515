// FracH2_Memory.hpp -- host memory queries used by the pre-allocation checks.
#ifndef FRACH2_MEMORY_HPP
#define FRACH2_MEMORY_HPP

#include <cstdint>
#include <string>

namespace frach2 {

/// MemAvailable from /proc/meminfo in bytes; -1 if it cannot be read.
std::int64_t availableHostMemoryBytes();

/// Peak resident set size of this process (getrusage ru_maxrss) in bytes.
std::int64_t peakResidentBytes();

/// "12.34 GiB" style formatting.
std::string formatBytes(double bytes);

}  // namespace frach2

#endif
