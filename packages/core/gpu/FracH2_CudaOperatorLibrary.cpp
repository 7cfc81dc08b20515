// FracH2_CudaOperatorLibrary.cpp -- libfrach2_cuda_operator.so: the H^2 matrix on a CUDA device
// for a process whose own Kokkos is host-only (frach2 with Debian's Trilinos, Operator/H2/
// Execution space = Cuda).  FracH2_DeviceMatrix.hpp says why it is a library loaded at run time.
//
// The library links the CUDA Kokkos and the engine statically and exports one symbol,
// frach2_create_device_matrix (cuda_operator.map): the rebuilt H2Matrix<Cuda> of the host's
// arrays.  Kokkos is initialised on first use (the process's device 0, or $FRACH2_CUDA_DEVICE)
// and finalised at exit.
#include "FracH2_DeviceMatrix.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_Memory.hpp"

#include <Kokkos_Core.hpp>

#include <cstdlib>
#include <exception>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <string>

#ifdef KOKKOS_ENABLE_CUDA
#include <cuda_runtime_api.h>
#endif

namespace frach2 {
namespace {

#ifdef KOKKOS_ENABLE_CUDA
using DeviceSpace = Kokkos::Device<Kokkos::Cuda, Kokkos::CudaSpace>;
#else
using DeviceSpace = Kokkos::Device<Kokkos::DefaultExecutionSpace, Kokkos::DefaultExecutionSpace::memory_space>;
#endif

std::string cardName() {
#ifdef KOKKOS_ENABLE_CUDA
  int dev = 0;
  cudaDeviceProp prop;
  if (cudaGetDevice(&dev) == cudaSuccess && cudaGetDeviceProperties(&prop, dev) == cudaSuccess)
    return std::string(prop.name) + " (device " + std::to_string(dev) + ")";
  (void)cudaGetLastError();
  return "an unnamed CUDA device";
#else
  return DeviceSpace::execution_space::name();
#endif
}

void initializeKokkosOnce() {
  static std::once_flag once;
  std::call_once(once, [] {
    if (Kokkos::is_initialized()) return;
#ifdef KOKKOS_ENABLE_CUDA
    int count = 0;
    const cudaError_t e = cudaGetDeviceCount(&count);
    if (e != cudaSuccess || count == 0) {
      (void)cudaGetLastError();
      throw std::runtime_error(std::string("no CUDA device is visible to this process (cudaGetDeviceCount: ") +
                               (e != cudaSuccess ? cudaGetErrorString(e) : "0 devices") + ")");
    }
#endif
    Kokkos::InitArguments args;
    if (const char* d = std::getenv("FRACH2_CUDA_DEVICE"); d && *d) {
      char* end = nullptr;
      const long id = std::strtol(d, &end, 10);
#ifdef KOKKOS_ENABLE_CUDA
      if (*end != '\0' || id < 0 || id >= count)
        throw std::runtime_error(std::string("FRACH2_CUDA_DEVICE = \"") + d + "\": expected a device number in [0, " +
                                 std::to_string(count) + ")");
#else
      if (*end != '\0' || id < 0) throw std::runtime_error(std::string("FRACH2_CUDA_DEVICE = \"") + d + "\": expected a device number");
#endif
      args.device_id = static_cast<int>(id);
    }
    Kokkos::initialize(args);
    std::atexit([] {
      if (Kokkos::is_initialized()) Kokkos::finalize();
    });
  });
}

class CudaMatrix final : public DeviceMatrix {
 public:
  using matrix_type = H2Matrix<DeviceSpace>;
  using mv = typename matrix_type::multivector_type;
  using host_mv = Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>>;
  using host_cmv = Kokkos::View<const double**, Kokkos::LayoutLeft, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>>;

  explicit CudaMatrix(const H2MatrixArrays& a) {
    const std::string who = "the CUDA operator library";
    if (!a.tree || !a.blocks) throw std::invalid_argument(who + ": null trees");
    const int levels = a.tree->numLevels();
    if (static_cast<int>(a.transfer.size()) != levels || static_cast<int>(a.coupling.size()) != levels ||
        static_cast<int>(a.coupling_offsets.size()) != levels)
      throw std::invalid_argument(who + ": per-level arrays of " + std::to_string(a.transfer.size()) +
                                  " levels, expected the tree's " + std::to_string(levels));
    double bytes = double(a.basis_size) + double(a.dense_size);
    for (int l = 0; l < levels; ++l) bytes += double(a.transfer_size[l]) + double(a.coupling_size[l]);
    bytes *= sizeof(double);
    // (the index arrays and the apply's work arrays: a few % more; the estimate says so)
    const double n = double(a.tree->numPoints());
    requireDeviceMemory(bytes * 1.05 + 64.0 * n * sizeof(double),
                        "The H2 matrix on the GPU (" + std::to_string(a.tree->numPoints()) + " points)",
                        "compress it further (Operator/H2/Compression tolerance) or use Execution space = \"Host\"",
                        true);
    A_ = matrix_type(a.tree, a.blocks, a.ranks, a.symmetric, a.cheb_points, /*zero_fill=*/false, a.dense_offsets);
    auto same = [&](const char* what, std::int64_t mine, std::int64_t theirs) {
      if (mine != theirs)
        throw std::invalid_argument(who + ": the rebuilt layout differs from the host's (" + what + ": " +
                                    std::to_string(mine) + " values, the host has " + std::to_string(theirs) +
                                    "): library and program built from other sources?");
    };
    auto copy = [&](const typename matrix_type::values_type& dst, const double* src, std::int64_t count,
                    const char* what) {
      same(what, static_cast<std::int64_t>(dst.extent(0)), count);
      if (count == 0) return;
      Kokkos::View<const double*, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>> h(src, count);
      Kokkos::deep_copy(dst, h);
    };
    copy(A_.basis(), a.basis, a.basis_size, "leaf bases");
    for (int l = 0; l < levels; ++l) {
      if (A_.couplingOffsetHost(l) != a.coupling_offsets[l])
        throw std::invalid_argument(who + ": the rebuilt coupling offsets of level " + std::to_string(l) +
                                    " differ from the host's: library and program built from other sources?");
      if (l > 0) copy(A_.transfer(l), a.transfer[l], a.transfer_size[l], "transfers");
      copy(A_.coupling(l), a.coupling[l], a.coupling_size[l], "coupling blocks");
    }
    copy(A_.dense(), a.dense, a.dense_size, "dense blocks");
    Kokkos::fence();
    checkDeviceErrors("frach2 (CUDA operator library): copying the H2 matrix to the GPU");
    bytes_ = bytes;
  }

  void multiplyClusterOrder(const double* X, double* Z, std::int64_t n, int nv) override {
    if (n != A_.numRows() || nv < 0)
      throw std::invalid_argument("frach2 (CUDA operator library): apply to " + std::to_string(n) + " x " +
                                  std::to_string(nv) + " vectors, expected " + std::to_string(A_.numRows()) + " rows");
    if (nv == 0) return;
    if (static_cast<int>(x_.extent(1)) != nv) {
      x_ = mv(Kokkos::view_alloc("frach2::cuda_operator::x", Kokkos::WithoutInitializing), n, nv);
      z_ = mv(Kokkos::view_alloc("frach2::cuda_operator::z", Kokkos::WithoutInitializing), n, nv);
    }
    const std::size_t bytes = sizeof(double) * static_cast<std::size_t>(n) * static_cast<std::size_t>(nv);
    pin(pinned_x_, X, bytes);
    pin(pinned_z_, Z, bytes);
    Kokkos::deep_copy(x_, host_cmv(X, n, nv));
    A_.multiplyClusterOrder(x_, z_);
    Kokkos::deep_copy(host_mv(Z, n, nv), z_);
    checkDeviceErrors("frach2 (CUDA operator library): the H2 apply");
  }

  ~CudaMatrix() override { releaseHostBuffers(); }

  void releaseHostBuffers() override {
    unpin(pinned_x_);
    unpin(pinned_z_);
  }

  std::string description() const override {
    std::ostringstream os;
    os << DeviceSpace::execution_space::name() << " on " << cardName() << ": " << bytes_ / 1e6
       << " MB of H2 matrix in device memory, team vector length " << A_.teamVectorLength();
    return os.str();
  }
  double deviceBytes() const override { return bytes_; }

 private:
  /// The caller's x and z buffers page-locked (cudaHostRegister) while they are the ones it
  /// passes: its buffers are reused apply after apply (DistributedH2Operator keeps them), and a
  /// copy from pageable memory goes through the driver's staging buffer at a fraction of the link's
  /// speed.  A buffer the driver will not register is copied pageable, as before.  The caller
  /// calls releaseHostBuffers before it frees or replaces them (the contract of DeviceMatrix).
  struct Pinned {
    const void* ptr = nullptr;
    std::size_t bytes = 0;
    bool registered = false;
  };
  static void unpin(Pinned& p) {
#ifdef KOKKOS_ENABLE_CUDA
    if (p.registered) {
      (void)cudaHostUnregister(const_cast<void*>(p.ptr));
      (void)cudaGetLastError();  // (an unregister of a buffer the caller freed meanwhile: not a kernel's error)
    }
#endif
    p = Pinned();
  }
  static void pin(Pinned& p, const void* ptr, std::size_t bytes) {
    if (p.ptr == ptr && p.bytes == bytes) return;
    unpin(p);
    p.ptr = ptr;
    p.bytes = bytes;
#ifdef KOKKOS_ENABLE_CUDA
    p.registered = cudaHostRegister(const_cast<void*>(ptr), bytes, cudaHostRegisterDefault) == cudaSuccess;
    if (!p.registered) (void)cudaGetLastError();
#endif
  }
  Pinned pinned_x_, pinned_z_;

  matrix_type A_;
  mv x_, z_;
  double bytes_ = 0;
};

}  // namespace
}  // namespace frach2

// (FRACH2_DEVICE_LIBRARY_API_SHIFT: a test build reports another API, for the loader's refusal)
#ifndef FRACH2_DEVICE_LIBRARY_API_SHIFT
#define FRACH2_DEVICE_LIBRARY_API_SHIFT 0
#endif
extern "C" __attribute__((visibility("default"))) void frach2_device_matrix_version(int* api, std::uint64_t* layout) {
  if (api) *api = frach2::kDeviceMatrixApi + FRACH2_DEVICE_LIBRARY_API_SHIFT;
  if (layout) *layout = frach2::deviceMatrixLayout();
}

extern "C" __attribute__((visibility("default"))) frach2::DeviceMatrix* frach2_create_device_matrix(
    const frach2::H2MatrixArrays* arrays, std::string* error) {
  try {
    if (!arrays) throw std::invalid_argument("null arrays");
    if (arrays->api != frach2::kDeviceMatrixApi)
      throw std::invalid_argument("the program speaks device-matrix API " + std::to_string(arrays->api) +
                                  ", this library " + std::to_string(frach2::kDeviceMatrixApi) +
                                  ": rebuild both from the same sources");
    frach2::initializeKokkosOnce();
    return new frach2::CudaMatrix(*arrays);
  } catch (const std::exception& e) {
    if (error) *error = e.what();
  } catch (...) {
    if (error) *error = "an unknown exception";
  }
  return nullptr;
}
