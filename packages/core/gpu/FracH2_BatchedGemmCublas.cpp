// FracH2_BatchedGemmCublas.cpp -- the vendor call of the batched H^2 apply (FracH2_H2BatchedApply.hpp):
// one call of the plan through cublasDgemmGroupedBatched.  The only file that includes cuBLAS;
// linked into the CUDA programs (packages/core/gpu/CMakeLists.txt), never into the host library.
#include <Kokkos_Core.hpp>

#include <cublas_v2.h>
#include <cuda_runtime.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "FracH2_H2BatchedApply.hpp"

namespace frach2 {
namespace detail {
namespace {
std::string statusText(cublasStatus_t s) {
  return std::string(cublasGetStatusName(s)) + " (" + cublasGetStatusString(s) + ")";
}

// One handle for the process, made on first use (cuBLAS handles are per device and thread-safe
// to use from one thread; the apply runs on one).  Destroyed when Kokkos finalizes.
cublasHandle_t handle() {
  static cublasHandle_t h = nullptr;
  if (h == nullptr) {
    const cublasStatus_t s = cublasCreate(&h);
    if (s != CUBLAS_STATUS_SUCCESS) {
      h = nullptr;
      throw std::runtime_error("frach2::H2BatchedApply: cublasCreate failed: " + statusText(s));
    }
    Kokkos::push_finalize_hook([] {
      if (h != nullptr) cublasDestroy(h);
      h = nullptr;
    });
  }
  return h;
}
}  // namespace

void cublasGemmCall(const std::vector<GemmGroup>& groups, const std::vector<std::int64_t>& ldb,
                    const std::vector<std::int64_t>& ldc, int nv, const double* const* a, const double* const* b,
                    double* const* c, void* stream, const std::string& phase) {
  const int ng = static_cast<int>(groups.size());
  if (ng == 0) return;
  std::vector<cublasOperation_t> ta(ng), tb(ng, CUBLAS_OP_N);
  std::vector<int> m(ng), n(ng, nv), k(ng), lda(ng), lb(ng), lc(ng), size(ng);
  std::vector<double> one(ng, 1.0);
  for (int g = 0; g < ng; ++g) {
    ta[g] = groups[g].trans_a ? CUBLAS_OP_T : CUBLAS_OP_N;
    m[g] = groups[g].m;
    k[g] = groups[g].k;
    lda[g] = groups[g].lda;
    lb[g] = static_cast<int>(ldb[g]);
    lc[g] = static_cast<int>(ldc[g]);
    size[g] = static_cast<int>(groups[g].count);
  }
  cublasHandle_t h = handle();
  cublasStatus_t s = cublasSetStream(h, static_cast<cudaStream_t>(stream));
  if (s == CUBLAS_STATUS_SUCCESS)
    s = cublasDgemmGroupedBatched(h, ta.data(), tb.data(), m.data(), n.data(), k.data(), one.data(), a, lda.data(), b,
                                  lb.data(), one.data(), c, lc.data(), ng, size.data());
  if (s != CUBLAS_STATUS_SUCCESS)
    throw std::runtime_error("frach2::H2BatchedApply (" + phase + ", " + std::to_string(ng) +
                             " groups): cublasDgemmGroupedBatched failed: " + statusText(s));
}

}  // namespace detail
}  // namespace frach2
