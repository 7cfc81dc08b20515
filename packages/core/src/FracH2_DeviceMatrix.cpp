#include "FracH2_DeviceMatrix.hpp"

#include <dlfcn.h>
#include <unistd.h>

#include <sys/stat.h>

#include <climits>
#include <cstdlib>
#include <mutex>
#include <stdexcept>

namespace frach2 {

namespace {

/// The directory of this executable (/proc/self/exe), "" where unknown.
std::string executableDirectory() {
  char buf[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) return "";
  std::string path(buf, static_cast<std::size_t>(n));
  const auto slash = path.rfind('/');
  return slash == std::string::npos ? std::string() : path.substr(0, slash);
}

struct LoadedLibrary {
  std::string path;
  CreateDeviceMatrixFn create = nullptr;
};

/// dlopen the CUDA operator library once per path (never closed: its CUDA context and Kokkos
/// live until the process ends).  Its Kokkos and engine are linked in with their symbols made
/// local (cuda_operator.map), so the library's own references are bound inside it at link time and
/// never meet Trilinos' host Kokkos in this process; RTLD_LOCAL keeps its one export to itself.
/// (No RTLD_DEEPBIND: it would bind the library to libstdc++'s own std::cout rather than the
/// program's copy-relocated one.)
LoadedLibrary openLibrary(const std::string& library, const std::string& what) {
  static std::mutex m;
  static std::vector<LoadedLibrary> loaded;
  std::lock_guard<std::mutex> lock(m);
  std::vector<std::string> tries;
  if (!library.empty()) {
    tries.push_back(library);
  } else if (const char* env = std::getenv("FRACH2_DEVICE_LIBRARY"); env && *env) {
    tries.push_back(env);
  } else {
    tries.push_back(kCudaOperatorLibrary);  // the loader's search path
    const std::string dir = executableDirectory();
    if (!dir.empty()) tries.push_back(dir + "/" + kCudaOperatorLibrary);
  }
  std::string errors;
  for (const std::string& path : tries) {
    for (const auto& l : loaded)
      if (l.path == path) return l;
    dlerror();
    void* h = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!h) {
      const char* e = dlerror();
      struct stat st;
      if (path.find('/') != std::string::npos && ::stat(path.c_str(), &st) == 0)  // there, but not loadable
        throw std::invalid_argument(what + ": " + path + " exists but cannot be loaded: " + (e ? e : "?") +
                                    " (a library it needs, e.g. libcudart.so.13, missing on this machine?)");
      errors += std::string(errors.empty() ? "" : "; ") + (e ? e : (path + ": not loadable").c_str());
      continue;
    }
    dlerror();
    void* sym = dlsym(h, kCreateDeviceMatrixSymbol);
    if (!sym) {
      const char* e = dlerror();
      throw std::invalid_argument(what + ": " + path + " is not FracH2's CUDA operator library (no symbol " +
                                  kCreateDeviceMatrixSymbol + ": " + (e ? e : "?") + ")");
    }
    // Its API and layout, asked in plain C types before any C++ object crosses.
    void* ver = dlsym(h, kDeviceMatrixVersionSymbol);
    if (!ver)
      throw std::invalid_argument(what + ": " + path + " has no " + kDeviceMatrixVersionSymbol +
                                  " (built from older FracH2 sources): rebuild it from this FracH2's sources");
    int api = -1;
    std::uint64_t layout = 0;
    reinterpret_cast<DeviceMatrixVersionFn>(ver)(&api, &layout);
    if (api != kDeviceMatrixApi || layout != deviceMatrixLayout())
      throw std::invalid_argument(what + ": " + path + " speaks device-matrix API " + std::to_string(api) +
                                  " (layout " + std::to_string(layout) + "), this program API " +
                                  std::to_string(kDeviceMatrixApi) + " (layout " +
                                  std::to_string(deviceMatrixLayout()) +
                                  "): build both from the same sources with the same compiler");
    LoadedLibrary l{path, reinterpret_cast<CreateDeviceMatrixFn>(sym)};
    loaded.push_back(l);
    return l;
  }
  throw std::invalid_argument(
      what + " needs FracH2's CUDA operator library " + kCudaOperatorLibrary +
      ", which this installation does not have (" + errors +
      "). It is built by the engine-only CUDA build (scripts/gpu/build-cuda.sh, CMake option "
      "FRACH2_BUILD_CUDA_OPERATOR=ON with FRACH2_ENABLE_CUDA=ON) and needs an NVIDIA GPU at run time "
      "(scripts/gpu/run-frach2.sh runs frach2 with it). Give its path as Operator/H2/Device library or in "
      "FRACH2_DEVICE_LIBRARY, or use Execution space = \"Host\"");
}

}  // namespace

std::uint64_t deviceMatrixLayout() {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a over the sizes
  for (std::uint64_t v : {sizeof(H2MatrixArrays), sizeof(std::string), sizeof(std::vector<double>),
                          sizeof(std::vector<std::vector<std::int64_t>>), sizeof(std::shared_ptr<const ClusterTree>),
                          sizeof(void*), sizeof(DeviceMatrix)})
    h = (h ^ v) * 1099511628211ull;
  return h;
}

std::shared_ptr<DeviceMatrix> loadDeviceMatrix(const H2MatrixArrays& arrays, const std::string& space,
                                               const std::string& library, const std::string& what) {
  if (space != "Cuda")
    throw std::invalid_argument(what + ": execution space \"" + space + "\" has no device library (expected \"Cuda\")");
  const LoadedLibrary lib = openLibrary(library, what);  // (checks the library's API and layout)
  std::string error;
  DeviceMatrix* d = lib.create(&arrays, &error);
  if (!d) throw std::runtime_error(what + ": " + lib.path + " refused the H2 matrix: " + error);
  return std::shared_ptr<DeviceMatrix>(d);
}

void requireDeviceLibrary(const std::string& space, const std::string& library, const std::string& what) {
  if (space != "Cuda")
    throw std::invalid_argument(what + ": execution space \"" + space + "\" has no device library (expected \"Cuda\")");
  (void)openLibrary(library, what);
}

}  // namespace frach2
