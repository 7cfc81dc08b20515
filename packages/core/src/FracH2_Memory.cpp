// FracH2_Memory.cpp
#include "FracH2_Memory.hpp"

#include <Kokkos_Macros.hpp>
#ifdef KOKKOS_ENABLE_CUDA
#include <cuda_runtime_api.h>
#endif
#include <sys/mman.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <sys/resource.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <iomanip>
#include <sstream>
#include <stdexcept>

namespace frach2 {

std::int64_t availableHostMemoryBytes() {
  std::FILE* f = std::fopen("/proc/meminfo", "r");
  if (!f) return -1;
  char line[256];
  std::int64_t result = -1;
  while (std::fgets(line, sizeof line, f)) {
    long long kb = 0;
    if (std::sscanf(line, "MemAvailable: %lld kB", &kb) == 1) {
      result = static_cast<std::int64_t>(kb) * 1024;
      break;
    }
  }
  std::fclose(f);
  return result;
}

void requireHostMemory(double bytes, const std::string& what, const std::string& remedy, double fraction,
                       bool estimated) {
  const std::int64_t avail = availableHostMemoryBytes();
  if (avail < 0 || !(bytes > fraction * double(avail))) return;
  std::ostringstream os;
  os << what << " needs " << (estimated ? "an estimated " : "") << formatBytes(bytes) << ", but only " << formatBytes(double(avail))
     << " is available (MemAvailable in /proc/meminfo";
  if (fraction != 1.0) os << "; at most " << 100 * fraction << " % of it is used";
  os << "); " << remedy;
  throw std::invalid_argument(os.str());
}

DeviceMemory deviceMemory() {
  DeviceMemory m;
#ifdef KOKKOS_ENABLE_CUDA
  std::size_t free_b = 0, total_b = 0;
  if (cudaMemGetInfo(&free_b, &total_b) == cudaSuccess) {
    m.free = static_cast<std::int64_t>(free_b);
    m.total = static_cast<std::int64_t>(total_b);
  } else {
    (void)cudaGetLastError();  // (the failed query's error is not a kernel's: clear it)
  }
#endif
  return m;
}

void requireDeviceMemoryFits(double bytes, const DeviceMemory& device, const std::string& what,
                             const std::string& remedy, bool estimated) {
  if (device.free < 0 || !(bytes > double(device.free))) return;
  std::ostringstream os;
  os << what << " needs " << (estimated ? "an estimated " : "") << formatBytes(bytes)
     << " of GPU memory, but only " << formatBytes(double(device.free)) << " of the card's "
     << formatBytes(double(device.total)) << " is free (cudaMemGetInfo); " << remedy;
  throw std::invalid_argument(os.str());
}

void requireDeviceMemory(double bytes, const std::string& what, const std::string& remedy, bool estimated) {
  requireDeviceMemoryFits(bytes, deviceMemory(), what, remedy, estimated);
}

void checkDeviceErrors(const std::string& what) {
#ifdef KOKKOS_ENABLE_CUDA
  const cudaError_t e = cudaGetLastError();
  if (e != cudaSuccess) {
    std::ostringstream os;
    os << what << ": a GPU kernel failed: " << cudaGetErrorName(e) << ": " << cudaGetErrorString(e);
    throw std::runtime_error(os.str());
  }
#else
  (void)what;
#endif
}

std::int64_t peakResidentBytes() {
  struct rusage ru;
  std::memset(&ru, 0, sizeof ru);
  if (getrusage(RUSAGE_SELF, &ru) != 0) return -1;
  return static_cast<std::int64_t>(ru.ru_maxrss) * 1024;  // Linux: kilobytes
}

std::int64_t currentResidentBytes() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (f == nullptr) return -1;
  long long size = 0, resident = 0;
  const int got = std::fscanf(f, "%lld %lld", &size, &resident);
  std::fclose(f);
  if (got != 2) return -1;
  return static_cast<std::int64_t>(resident) * static_cast<std::int64_t>(sysconf(_SC_PAGESIZE));
}

void releaseFreedHeap() {
#ifdef __GLIBC__
  (void)malloc_trim(0);
#endif
}

void adviseHugePages(void* p, std::size_t bytes) {
#ifdef MADV_HUGEPAGE
  constexpr std::uintptr_t huge = std::uintptr_t(2) << 20;
  if (p == nullptr || bytes < 2 * huge) return;
  const std::uintptr_t b = (reinterpret_cast<std::uintptr_t>(p) + huge - 1) & ~(huge - 1);
  const std::uintptr_t e = (reinterpret_cast<std::uintptr_t>(p) + bytes) & ~(huge - 1);
  if (e > b) (void)madvise(reinterpret_cast<void*>(b), e - b, MADV_HUGEPAGE);
#else
  (void)p;
  (void)bytes;
#endif
}

std::string formatBytes(double bytes) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"};
  int u = 0;
  while (bytes >= 1024.0 && u < 6) { bytes /= 1024.0; ++u; }
  std::ostringstream os;
  os << std::fixed << std::setprecision(2) << bytes << " " << units[u];
  return os.str();
}

}  // namespace frach2
