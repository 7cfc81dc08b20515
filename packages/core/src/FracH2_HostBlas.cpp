#include "FracH2_HostBlas.hpp"

#include <dlfcn.h>

#include <cstdlib>
#include <cstring>

namespace frach2 {
namespace detail {
namespace {
using Dgemm = void (*)(const char*, const char*, const int*, const int*, const int*, const double*, const double*,
                       const int*, const double*, const int*, const double*, double*, const int*);
Dgemm loadDgemm() {
  const char* off = std::getenv("FRACH2_SYSTEM_BLAS");
  if (off && std::strcmp(off, "0") == 0) return nullptr;
  // (never closed: the process keeps its BLAS)
  void* h = dlopen("libblas.so.3", RTLD_NOW | RTLD_LOCAL);
  return h ? reinterpret_cast<Dgemm>(dlsym(h, "dgemm_")) : nullptr;
}
Dgemm dgemmOnce() {
  static const Dgemm f = loadDgemm();
  return f;
}
}  // namespace

bool haveSystemBlas() { return dgemmOnce() != nullptr; }

bool systemDgemm(bool transA, bool transB, int m, int n, int k, double alpha, const double* A, int lda,
                 const double* B, int ldb, double beta, double* C, int ldc) {
  const Dgemm f = dgemmOnce();
  if (!f) return false;
  if (m <= 0 || n <= 0) return true;
  const char ta = transA ? 'T' : 'N', tb = transB ? 'T' : 'N';
  f(&ta, &tb, &m, &n, &k, &alpha, A, &lda, B, &ldb, &beta, C, &ldc);
  return true;
}

}  // namespace detail
}  // namespace frach2
