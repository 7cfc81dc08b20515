// FracH2_DeviceMatrix.hpp -- an H^2 matrix held and applied by a device library (the CUDA
// operator library, libfrach2_cuda_operator.so), for a process whose own Kokkos is host-only.
//
// Why a library loaded at run time: frach2 and the Tpetra adapters link Debian's Trilinos, whose
// Teuchos and Tpetra link Trilinos' own host-only Kokkos, and a CUDA Kokkos cannot share a
// process with it (same symbols).  The CUDA operator library is built in the engine-only CUDA
// build (scripts/gpu/build-cuda.sh, packages/core/gpu) with the CUDA Kokkos linked in statically
// and every symbol hidden except its one entry point; frach2 dlopens it when
// Operator/H2/Execution space = Cuda, hands it the whole host H2Matrix (H2MatrixArrays: the trees
// and the stored values), and each apply copies x to the card and K x back (cluster order).
//
// This header is Kokkos-free on purpose: both sides include it, each with its own Kokkos.
// Both sides must be built from the same sources with the same C++ compiler (the structs below
// cross the boundary as C++ objects); kDeviceMatrixApi is checked at load time.
#ifndef FRACH2_DEVICEMATRIX_HPP
#define FRACH2_DEVICEMATRIX_HPP

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace frach2 {

class ClusterTree;
class BlockTree;

/// Bumped whenever H2MatrixArrays or DeviceMatrix change (the loader refuses a library of another).
constexpr int kDeviceMatrixApi = 3;
/// The library's file name (found as the loader says: loadDeviceMatrix).
constexpr const char* kCudaOperatorLibrary = "libfrach2_cuda_operator.so";
/// Its entry point: DeviceMatrix* frach2_create_device_matrix(const H2MatrixArrays*, std::string* error).
constexpr const char* kCreateDeviceMatrixSymbol = "frach2_create_device_matrix";
/// Its version: void frach2_device_matrix_version(int* api, std::uint64_t* layout) (plain C types,
/// so that it can be asked before any C++ object crosses): the loader refuses a library whose API
/// or layout is not the program's.
constexpr const char* kDeviceMatrixVersionSymbol = "frach2_device_matrix_version";

/// Everything a device library needs to rebuild a whole H2Matrix (H2Matrix's constructor inputs:
/// trees, ranks, symmetry, Chebyshev points, dense layout) and its stored values (host memory,
/// the layouts of H2Matrix.hpp).  The sizes and the coupling offsets let the library check that
/// its rebuilt layout is the host's before it copies a value.
struct H2MatrixArrays {
  int api = kDeviceMatrixApi;
  std::shared_ptr<const ClusterTree> tree;
  std::shared_ptr<const BlockTree> blocks;
  std::vector<int> ranks;
  bool symmetric = true;
  int cheb_points = 0;
  std::vector<std::int64_t> dense_offsets;
  std::vector<std::vector<std::int64_t>> coupling_offsets;  // per level (H2Matrix::couplingOffsetHost)
  const double* basis = nullptr;
  std::int64_t basis_size = 0;
  std::vector<const double*> transfer, coupling;  // per level
  std::vector<std::int64_t> transfer_size, coupling_size;
  const double* dense = nullptr;
  std::int64_t dense_size = 0;
};

/// A fingerprint of the C++ layout both sides must share (sizes of the structs and of the standard
/// types that cross the boundary, as this compiler and standard library lay them out).
std::uint64_t deviceMatrixLayout();
using DeviceMatrixVersionFn = void (*)(int* api, std::uint64_t* layout);

/// A whole H2 matrix in a device's memory.
class DeviceMatrix {
 public:
  virtual ~DeviceMatrix() = default;
  /// Z = K X in cluster order; X and Z host arrays of n rows and nv columns, column-major with
  /// leading dimension n (X is copied to the device, K X back).  Throws std::runtime_error on a
  /// device error (a failed kernel, naming it) or a size other than the matrix's.
  virtual void multiplyClusterOrder(const double* X, double* Z, std::int64_t n, int nv) = 0;
  /// One line: the execution space, the card, the bytes the matrix holds there.
  virtual std::string description() const = 0;
  /// Bytes of device memory the stored matrix occupies.
  virtual double deviceBytes() const = 0;
  /// The caller is about to free or replace the host buffers it passed to multiplyClusterOrder
  /// (the library page-locks them while they are the ones it sees): unlock them now.
  virtual void releaseHostBuffers() = 0;
};

/// The device library's entry point (extern "C" in the library): a new DeviceMatrix, or null with
/// *error set (the device refused: too little memory, with both numbers; no device; a layout or
/// API mismatch).
using CreateDeviceMatrixFn = DeviceMatrix* (*)(const H2MatrixArrays*, std::string* error);

/// The DeviceMatrix of `arrays` in execution space `space` ("Cuda"; the only device space).
/// The library: `library` if not empty (a path), else $FRACH2_DEVICE_LIBRARY, else
/// kCudaOperatorLibrary by the dynamic loader's search (LD_LIBRARY_PATH, ...), else beside the
/// executable.  Throws std::invalid_argument naming `what` (e.g. "Operator/H2/Execution space =
/// \"Cuda\"") if the library is missing (naming the build that makes it: the engine-only CUDA build,
/// scripts/gpu/build-cuda.sh, CMake option FRACH2_BUILD_CUDA_OPERATOR) or of another API, and
/// std::runtime_error with the library's message if it refuses the matrix.  The library stays
/// loaded until the process ends.
std::shared_ptr<DeviceMatrix> loadDeviceMatrix(const H2MatrixArrays& arrays, const std::string& space,
                                               const std::string& library, const std::string& what);

/// The same checks as loadDeviceMatrix before any matrix exists (the space, the library found and
/// of this API), so that a run is refused before its build, not after.
void requireDeviceLibrary(const std::string& space, const std::string& library, const std::string& what);

}  // namespace frach2

#endif  // FRACH2_DEVICEMATRIX_HPP
