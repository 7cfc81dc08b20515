// FracH2_Memory.cpp
#include "FracH2_Memory.hpp"

#include <sys/resource.h>

#include <cstdio>
#include <cstring>
#include <iomanip>
#include <sstream>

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

std::int64_t peakResidentBytes() {
  struct rusage ru;
  std::memset(&ru, 0, sizeof ru);
  if (getrusage(RUSAGE_SELF, &ru) != 0) return -1;
  return static_cast<std::int64_t>(ru.ru_maxrss) * 1024;  // Linux: kilobytes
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
