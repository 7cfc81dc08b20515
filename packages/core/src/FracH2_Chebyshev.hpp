// FracH2_Chebyshev.hpp -- tensor Chebyshev interpolation helpers (device-callable).
//
// Reference nodes: Chebyshev points of the first kind on [-1, 1],
//   xi_k = cos((2k+1) pi / (2m)),  k = 0..m-1,
// Lagrange basis L_j(xi) = w_j prod_{k != j} (xi - xi_k), w_j = 1 / prod_{k != j}(xi_j - xi_k).
// Tensor index of a d-dimensional node: i = i_0 + m i_1 + m^2 i_2 (dimension 0 fastest).
// A box [lo, hi] maps x to xi = (2x - lo - hi) / (hi - lo) per dimension.
#ifndef FRACH2_CHEBYSHEV_HPP
#define FRACH2_CHEBYSHEV_HPP

#include <cmath>

#include <Kokkos_Core.hpp>

namespace frach2 {
namespace cheb {

/// k-th reference node of an m-point rule.
KOKKOS_INLINE_FUNCTION double node(int k, int m) {
  return cos((2.0 * k + 1.0) * 3.14159265358979323846 / (2.0 * m));
}

/// Barycentric-like weight w_j (product form).
KOKKOS_INLINE_FUNCTION double weight(int j, int m) {
  const double xj = node(j, m);
  double p = 1.0;
  for (int k = 0; k < m; ++k)
    if (k != j) p *= (xj - node(k, m));
  return 1.0 / p;
}

/// L_j(xi) given precomputed nodes/weights (arrays of length m).
KOKKOS_INLINE_FUNCTION double lagrange(int j, double xi, int m, const double* nodes,
                                       const double* weights) {
  double p = weights[j];
  for (int k = 0; k < m; ++k)
    if (k != j) p *= (xi - nodes[k]);
  return p;
}

/// Tensor basis function i at reference point xi[0..d-1].
KOKKOS_INLINE_FUNCTION double tensorLagrange(long i, const double* xi, int d, int m,
                                             const double* nodes, const double* weights) {
  double v = 1.0;
  for (int k = 0; k < d; ++k) {
    const int ik = static_cast<int>(i % m);
    i /= m;
    v *= lagrange(ik, xi[k], m, nodes, weights);
  }
  return v;
}

/// Largest m for which allTensorLagrange uses its fast path (per-dimension values in a
/// local array of 3*kMaxFastM doubles).
constexpr int kMaxFastM = 32;

/// out[i] = tensorLagrange(i, xi, ...) for all i < m^d (stride `stride` in out).
/// O(d m^2 + m^d) instead of O(d m^(d+1)) when m <= kMaxFastM.
KOKKOS_INLINE_FUNCTION void allTensorLagrange(const double* xi, int d, int m, const double* nodes,
                                              const double* weights, double* out, long count) {
  long md = 1;
  for (int k = 0; k < d; ++k) md *= m;
  if (m > kMaxFastM || count != md || d < 1 || d > 3) {
    for (long i = 0; i < count; ++i) out[i] = tensorLagrange(i, xi, d, m, nodes, weights);
    return;
  }
  double lv[3][kMaxFastM];
  for (int k = 0; k < d; ++k)
    for (int j = 0; j < m; ++j) lv[k][j] = lagrange(j, xi[k], m, nodes, weights);
  if (d == 1) {
    for (int i0 = 0; i0 < m; ++i0) out[i0] = lv[0][i0];
  } else if (d == 2) {
    for (int i1 = 0; i1 < m; ++i1)
      for (int i0 = 0; i0 < m; ++i0) out[i1 * m + i0] = lv[0][i0] * lv[1][i1];
  } else {
    for (int i2 = 0; i2 < m; ++i2)
      for (int i1 = 0; i1 < m; ++i1) {
        const double v12 = lv[1][i1] * lv[2][i2];
        for (int i0 = 0; i0 < m; ++i0) out[(i2 * m + i1) * m + i0] = lv[0][i0] * v12;
      }
  }
}

/// Physical coordinates of tensor node i in box [lo, hi].
KOKKOS_INLINE_FUNCTION void tensorNode(long i, int d, int m, const double* nodes,
                                       const double* lo, const double* hi, double* x) {
  for (int k = 0; k < d; ++k) {
    const int ik = static_cast<int>(i % m);
    i /= m;
    x[k] = 0.5 * (lo[k] + hi[k]) + 0.5 * (hi[k] - lo[k]) * nodes[ik];
  }
}

/// Reference coordinates of physical x in box [lo, hi].
KOKKOS_INLINE_FUNCTION void toReference(const double* x, int d, const double* lo,
                                        const double* hi, double* xi) {
  for (int k = 0; k < d; ++k) xi[k] = (2.0 * x[k] - lo[k] - hi[k]) / (hi[k] - lo[k]);
}

}  // namespace cheb
}  // namespace frach2

#endif
