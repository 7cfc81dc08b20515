// FracH2_HostBlas.hpp -- the system BLAS's dgemm (libblas.so.3, loaded at run time) for the few
// large products of the host code that Eigen, compiled for the portable x86-64 baseline the
// library ships with, runs at a third of the cores' speed: OpenBLAS (a Debian dependency of
// FracH2, README) picks the CPU's kernels itself and runs on its own threads.
//
//   if (!detail::systemDgemm(...)) { /* multiply with Eigen */ }
//
// Call it from one thread (not inside hostParallelFor: OpenBLAS starts its own threads).
// FRACH2_SYSTEM_BLAS=0 in the environment turns it off (comparisons, tests).
#ifndef FRACH2_HOST_BLAS_HPP
#define FRACH2_HOST_BLAS_HPP

namespace frach2 {
namespace detail {

/// Whether libblas.so.3 with dgemm_ was found (once per process) and is not turned off.
bool haveSystemBlas();
/// C = alpha op(A) op(B) + beta C, column-major, op = transpose where trans*; false (C untouched)
/// without a system BLAS.
bool systemDgemm(bool transA, bool transB, int m, int n, int k, double alpha, const double* A, int lda,
                 const double* B, int ldb, double beta, double* C, int ldc);

}  // namespace detail
}  // namespace frach2

#endif
