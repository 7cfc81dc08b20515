// core_test_utils.hpp -- shared helpers of the core tests and the benchmark:
// Kokkos environment, point sets, test kernels, exact products on sampled rows.
#ifndef FRACH2_CORE_TEST_UTILS_HPP
#define FRACH2_CORE_TEST_UTILS_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <Kokkos_Core.hpp>

#ifdef FRACH2_CORE_HAVE_FRACDIFF
#include "FracH2_DDKernel.hpp"
#endif

namespace frach2test {

using Device = Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>;
using MV = Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::HostSpace>;

// ---------------------------------------------------------------------------------
// Point sets (point-major coordinates).
// ---------------------------------------------------------------------------------
struct Points {
  int dim = 0;
  std::int64_t n = 0;
  std::vector<double> x;
  double h = 0.0;  // grid spacing (or a typical spacing)
};

/// lo + h i with the product rounded before the sum, on every ISA: a compiler that
/// contracts it into one FMA (-march=native) moves grid points by an ulp, and a uniform
/// grid's cluster tree and block tree are made of exact ties, so the structure (and the
/// benchmark tables) would depend on the build flags.  The volatile store forbids the
/// contraction; the point sets are built once, so its cost does not matter.
inline double gridCoordinate(double lo, double h, double i) {
  volatile double step = h * i;
  return lo + step;
}

/// n^d uniform grid on [lo, hi]^d (nodal: spacing (hi-lo)/(n-1)).
inline Points uniformGrid(int d, double lo, double hi, int n) {
  Points P;
  P.dim = d;
  P.h = (hi - lo) / (n - 1);
  std::int64_t total = 1;
  for (int k = 0; k < d; ++k) total *= n;
  P.n = total;
  P.x.resize(total * d);
  for (std::int64_t i = 0; i < total; ++i) {
    std::int64_t r = i;
    for (int k = 0; k < d; ++k) {
      P.x[i * d + k] = gridCoordinate(lo, P.h, double(r % n));
      r /= n;
    }
  }
  return P;
}

/// Grid points of spacing h = 2R/(n-1) inside the disk of radius R.
inline Points diskGrid(double R, int n) {
  Points P;
  P.dim = 2;
  P.h = 2 * R / (n - 1);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const double x = gridCoordinate(-R, P.h, i), y = gridCoordinate(-R, P.h, j);
      if (x * x + y * y <= R * R * (1 + 1e-12)) { P.x.push_back(x); P.x.push_back(y); }
    }
  P.n = static_cast<std::int64_t>(P.x.size() / 2);
  return P;
}

/// Uniform random points in [lo, hi]^d.
inline Points randomCloud(int d, std::int64_t n, double lo, double hi, unsigned seed = 1) {
  Points P;
  P.dim = d;
  P.n = n;
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  P.x.resize(n * d);
  for (auto& v : P.x) v = u(g);
  P.h = (hi - lo) / std::pow(double(n), 1.0 / d);
  return P;
}

/// Strongly clustered: a few tight Gaussian clumps of very different widths plus a
/// sparse uniform background.
inline Points clusteredCloud(int d, std::int64_t n, unsigned seed = 2) {
  Points P;
  P.dim = d;
  P.n = n;
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> nd(0.0, 1.0);
  const double centres[4][3] = {{-0.6, 0.5, 0.1}, {0.4, -0.3, -0.2}, {0.7, 0.7, 0.5}, {-0.2, -0.8, 0.0}};
  const double widths[4] = {0.001, 0.01, 0.05, 0.0002};
  P.x.resize(n * d);
  for (std::int64_t i = 0; i < n; ++i) {
    const int c = static_cast<int>(i % 5);
    for (int k = 0; k < d; ++k)
      P.x[i * d + k] = c == 4 ? u(g) : centres[c][k] + widths[c] * nd(g);
  }
  P.h = 2.0 / std::pow(double(n), 1.0 / d);
  return P;
}

/// n points on the segment from (-1, -0.5) to (1, 0.5) in 2D (a degenerate direction).
inline Points lineIn2D(std::int64_t n) {
  Points P;
  P.dim = 2;
  P.n = n;
  P.x.resize(2 * n);
  for (std::int64_t i = 0; i < n; ++i) {
    const double t = -1.0 + 2.0 * double(i) / double(n - 1);
    P.x[2 * i] = t;
    P.x[2 * i + 1] = 0.5 * t;
  }
  P.h = 2.0 * std::sqrt(1.25) / (n - 1);
  return P;
}

// ---------------------------------------------------------------------------------
// Kernels.
// ---------------------------------------------------------------------------------

/// Gaussian exp(-|x-y|^2 / l^2): cheap, smooth.
struct TestGaussianKernel {
  int d = 2;
  double inv_l2 = 1.0;
  TestGaussianKernel(int dim, double l) : d(dim), inv_l2(1.0 / (l * l)) {}
  KOKKOS_INLINE_FUNCTION int dim() const { return d; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    double r2 = 0.0;
    for (int k = 0; k < d; ++k) r2 += (x[k] - y[k]) * (x[k] - y[k]);
    return exp(-r2 * inv_l2);
  }
  static constexpr bool is_symmetric = true;
  static constexpr bool is_translation_invariant = true;
};

/// A deliberately non-symmetric smooth kernel (for the non-symmetric path).
struct TestNonsymKernel {
  int d = 2;
  explicit TestNonsymKernel(int dim) : d(dim) {}
  KOKKOS_INLINE_FUNCTION int dim() const { return d; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    double r2 = 0.0;
    for (int k = 0; k < d; ++k) r2 += (x[k] - y[k]) * (x[k] - y[k]);
    return (1.0 + 0.3 * x[0] - 0.2 * y[0]) / (1.0 + r2);
  }
  static constexpr bool is_symmetric = false;
};

/// Stand-in for fracdiff's DD kernel (same formula, ARCHITECTURE.md §4):
///   k(x,y) = s^(-alpha-d) G(|x-y|/s),
///   G(r) = -(2^alpha Gamma(a)) / (pi^(d/2) Gamma(b)) M(a, b, -r^2), a = (alpha+d)/2, b = d/2.
/// M(a,b,-x) by the Kummer-transformed series e^-x M(b-a, b, x) for x < 64 and the
/// algebraic asymptotic series for x >= 64, tabulated once in x on [0, 64] by piecewise
/// Chebyshev interpolation (64 pieces, degree 15) for speed.
struct TestDDKernel {
  static constexpr int kPieces = 64;
  static constexpr int kDeg = 16;
  int d = 2;
  double alpha = 1.5, s = 1.0;
  double scale = 0.0;     // -(2^alpha Gamma(a)) / (pi^(d/2) Gamma(b)) * s^(-alpha-d)
  double asym_c = 0.0;    // Gamma(b)/Gamma(b-a)
  double a = 0, b = 0;
  double coef[kPieces][kDeg];  // Chebyshev coefficients of M(a,b,-x) per piece
  static constexpr int kAsym = 40;
  double asym[kAsym];          // (a)_k (a-b+1)_k / k!

  static double kummerSeries(double a, double b, double x) {  // M(a,b,-x), x < 64
    const double c = b - a;
    double term = 1.0, sum = 1.0;
    for (int k = 0; k < 2000; ++k) {
      term *= (c + k) / (b + k) * x / (k + 1);
      sum += term;
      if (std::fabs(term) < 1e-17 * std::fabs(sum) && k > x) break;
    }
    return std::exp(-x) * sum;
  }
  double asymptotic(double x) const {
    double term = 1.0, sum = 1.0;
    for (int k = 0; k < 60; ++k) {
      const double nt = term * (a + k) * (a - b + 1 + k) / ((k + 1) * x);
      if (std::fabs(nt) > std::fabs(term)) break;
      term = nt;
      sum += term;
      if (std::fabs(term) < 1e-17 * std::fabs(sum)) break;
    }
    return asym_c * std::pow(x, -a) * sum;
  }

  TestDDKernel(int dim, double alpha_, double smoothing) : d(dim), alpha(alpha_), s(smoothing) {
    a = 0.5 * (alpha + d);
    b = 0.5 * d;
    const double pi = 3.14159265358979323846;
    scale = -std::pow(2.0, alpha) * std::tgamma(a) / (std::pow(pi, 0.5 * d) * std::tgamma(b)) *
            std::pow(s, -alpha - d);
    asym_c = std::tgamma(b) / std::tgamma(b - a);
    asym[0] = 1.0;
    for (int k = 1; k < kAsym; ++k) asym[k] = asym[k - 1] * (a + k - 1) * (a - b + k) / k;
    for (int p = 0; p < kPieces; ++p) {
      const double x0 = 64.0 * p / kPieces, x1 = 64.0 * (p + 1) / kPieces;
      double f[kDeg];
      for (int j = 0; j < kDeg; ++j) {
        const double t = std::cos(pi * (j + 0.5) / kDeg);
        f[j] = kummerSeries(a, b, 0.5 * (x0 + x1) + 0.5 * (x1 - x0) * t);
      }
      for (int k = 0; k < kDeg; ++k) {
        double c = 0.0;
        for (int j = 0; j < kDeg; ++j) c += f[j] * std::cos(pi * k * (j + 0.5) / kDeg);
        coef[p][k] = c * (k == 0 ? 1.0 : 2.0) / kDeg;
      }
    }
  }
  KOKKOS_INLINE_FUNCTION int dim() const { return d; }
  KOKKOS_INLINE_FUNCTION double M(double x) const {  // M(a, b, -x)
    if (x >= 64.0) {
      const double ux = 1.0 / x;
      double p = ux, sum = 1.0;
      for (int k = 1; k < kAsym; ++k) {
        const double term = asym[k] * p;
        sum += term;
        if (fabs(term) < 1e-17 * fabs(sum)) break;
        p *= ux;
      }
      return asym_c * pow(x, -a) * sum;
    }
    int p = static_cast<int>(x * (kPieces / 64.0));
    if (p >= kPieces) p = kPieces - 1;
    const double x0 = 64.0 * p / kPieces;
    const double t = 2.0 * (x - x0) * (kPieces / 64.0) - 1.0;
    // Clenshaw
    double b1 = 0.0, b2 = 0.0;
    for (int k = kDeg - 1; k >= 1; --k) {
      const double b0 = 2.0 * t * b1 - b2 + coef[p][k];
      b2 = b1;
      b1 = b0;
    }
    return t * b1 - b2 + coef[p][0];
  }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    double r2 = 0.0;
    for (int k = 0; k < d; ++k) r2 += (x[k] - y[k]) * (x[k] - y[k]);
    return scale * M(r2 / (s * s));
  }
  static constexpr bool is_symmetric = true;
  static constexpr bool is_translation_invariant = true;
};

/// The DD kernel the accuracy tests use: fracdiff's when that package is built,
/// otherwise the stand-in above (same formula; checked against the mpmath reference).
#ifdef FRACH2_CORE_HAVE_FRACDIFF
using DDKernelForTests = frach2::DDKernel<Kokkos::HostSpace>;
constexpr const char* kDDKernelName = "frach2::DDKernel (fracdiff)";
#else
using DDKernelForTests = TestDDKernel;
constexpr const char* kDDKernelName = "frach2test::TestDDKernel (stand-in)";
#endif

// ---------------------------------------------------------------------------------
// Exact products on sampled rows (input order) and relative errors.
// ---------------------------------------------------------------------------------
inline std::vector<std::int64_t> sampleRows(std::int64_t n, double fraction, unsigned seed = 7) {
  std::vector<std::int64_t> rows;
  if (fraction >= 1.0 || n <= 200) {
    rows.resize(n);
    for (std::int64_t i = 0; i < n; ++i) rows[i] = i;
    return rows;
  }
  std::mt19937_64 g(seed);
  std::uniform_int_distribution<std::int64_t> u(0, n - 1);
  const std::int64_t m = std::max<std::int64_t>(100, static_cast<std::int64_t>(fraction * n));
  for (std::int64_t k = 0; k < m; ++k) rows.push_back(u(g));
  std::sort(rows.begin(), rows.end());
  rows.erase(std::unique(rows.begin(), rows.end()), rows.end());
  return rows;
}

/// y_i = sum_j k(x_i, x_j) v_j for i in rows (all columns of V, LayoutLeft N x nv).
template <class Kernel>
std::vector<double> exactRows(const Kernel& k, const Points& P, const MV& V,
                              const std::vector<std::int64_t>& rows) {
  const int nv = static_cast<int>(V.extent(1));
  std::vector<double> y(rows.size() * nv, 0.0);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const double* xi = &P.x[rows[r] * P.dim];
    for (int v = 0; v < nv; ++v) {
      double s = 0.0;
      for (std::int64_t j = 0; j < P.n; ++j) s += k(xi, &P.x[j * P.dim]) * V(j, v);
      y[r * nv + v] = s;
    }
  }
  return y;
}

/// ||Y(rows) - yexact|| / ||yexact|| over all sampled rows and columns.
inline double relError(const MV& Y, const std::vector<double>& yexact,
                       const std::vector<std::int64_t>& rows) {
  const int nv = static_cast<int>(Y.extent(1));
  double num = 0.0, den = 0.0;
  for (std::size_t r = 0; r < rows.size(); ++r)
    for (int v = 0; v < nv; ++v) {
      const double e = Y(rows[r], v) - yexact[r * nv + v];
      num += e * e;
      den += yexact[r * nv + v] * yexact[r * nv + v];
    }
  return std::sqrt(num / den);
}

inline MV randomMV(std::int64_t n, int nv, unsigned seed = 3) {
  MV X("X", n, nv);
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int v = 0; v < nv; ++v)
    for (std::int64_t i = 0; i < n; ++i) X(i, v) = u(g);
  return X;
}

}  // namespace frach2test

#endif
