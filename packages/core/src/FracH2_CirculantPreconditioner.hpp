// FracH2_CirculantPreconditioner.hpp -- a level-d circulant preconditioner of -A, A = K diag(V),
// for a translation-invariant symmetric kernel on a uniform grid: y = P^{-1} x by FFT in
// O(N log N) per vector.  Host only (Eigen's FFT on the host threads), no Kokkos, no Tpetra.
//
// On a uniform grid of n_k nodes per dimension -A is a d-level symmetric Toeplitz matrix T
// with t(j) = -k(j h) V, j_k in (-n_k, n_k).  The preconditioner is a d-level circulant C of m_k
// >= n_k points per dimension, built from the Toeplitz matrix T_m of the same kernel on m_k
// points (t(j) for |j_k| < m_k: the kernel is a function, so T_m extends T beyond the grid):
//   Strang (default): c(j) = t(j) for j_k <= m_k / 2, t(j - m) above (the central diagonals,
//                     wrapped; the two candidates averaged at j_k = m_k / 2 for even m_k);
//   T. Chan:          c(j) = sum over s in {0,1}^d of prod_k w_k t(j - s m), w_k = (m_k - j_k) / m_k
//                     for s_k = 0, j_k / m_k for s_k = 1 (the Frobenius-optimal circulant of T_m:
//                     positive definite whenever T_m is).
// Its eigenvalues lambda = FFT(c) are real (a symmetric kernel); P^{-1} = R C^{-1} R^T with R
// the restriction of the m-grid to the n-grid (R = I for m = n): x padded with zeros, FFT,
// divided by lambda, inverse FFT, the grid's entries read.  P^{-1} is symmetric positive
// definite when C is (a principal block of C^{-1}).
//
// The circulant size (CirculantSize): Grid (m = n) or Smooth (m = the next 2,3,5-smooth size
// >= n, ToeplitzGridOperator::fastSize: kissfft has no Bluestein, a large prime factor of n
// costs O(n p) per line, e.g. Nx = 321 = 3 * 107).  The default, Smooth, was chosen by
// measurement (benchmarks/circulant.md: about the same CG iterations, faster applies).
//
// What it refuses (std::invalid_argument starting with `what`, naming the input and what was
// expected): points that are not all the nodes of one uniform tensor grid or volumes that are
// not all equal (findUniformGrid, shared with ToeplitzGridOperator; "... needs a uniform grid of
// equal volumes"), a kernel without `is_translation_invariant = true` or whose values on the
// points depend on more than x - y (spot-checked), non-finite kernel values, a non-symmetric
// circulant (complex eigenvalues), a non-positive or non-finite eigenvalue (named, with its
// frequency; Strang's may be indefinite for other kernels: T. Chan's is not).
#ifndef FRACH2_CIRCULANT_PRECONDITIONER_HPP
#define FRACH2_CIRCULANT_PRECONDITIONER_HPP

#include "FracH2_HostParallel.hpp"
#include "FracH2_ToeplitzGridOperator.hpp"

#include <array>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace frach2 {

enum class CirculantType { Strang, TChan };
enum class CirculantSize { Smooth, Grid };

/// "Strang" / "T. Chan" (the parameter values) and back; unknown names: std::invalid_argument.
std::string circulantTypeName(CirculantType t);
CirculantType circulantTypeFromName(const std::string& name, const std::string& what = "Circulant type");
std::string circulantSizeName(CirculantSize s);  ///< "2,3,5-smooth" / "Grid"
CirculantSize circulantSizeFromName(const std::string& name, const std::string& what = "Circulant size");

class CirculantPreconditioner {
 public:
  /// Builds the circulant of -A = -K diag(V), K_ij = kernel(x_i, x_j), for the points
  /// (point-major coords, n points in dim dimensions) and volumes, and its eigenvalues.
  /// Kernel: the FracH2 kernel concept (double operator()(const double* x, const double* y)
  /// const, callable from several threads) with `static constexpr bool is_translation_invariant
  /// = true`, symmetric.  `what` opens every error message.
  template <class Kernel>
  CirculantPreconditioner(const double* coords, const double* volumes, std::int64_t n, int dim, const Kernel& kernel,
                          CirculantType type = CirculantType::Strang, CirculantSize size = CirculantSize::Smooth,
                          const std::string& what = "Preconditioner = Circulant");

  /// Y(:, c) = P^{-1} X(:, c) for c < nv: X and Y column-major (leading dimensions ldx, ldy >= N),
  /// in the input point order.  Y is overwritten; X and Y must not overlap.  Two columns per FFT
  /// (P^{-1} is real); safe to call from several threads at once.
  void apply(const double* X, std::size_t ldx, double* Y, std::size_t ldy, std::size_t nv) const;

  std::int64_t size() const { return static_cast<std::int64_t>(pos_.size()); }
  const UniformGridShape& grid() const { return grid_; }
  CirculantType type() const { return type_; }
  CirculantSize sizeRule() const { return sizeRule_; }
  /// The circulant's size m_k per dimension (1 for k >= dim).
  const std::array<std::int64_t, 3>& circulantSize() const { return m_; }
  std::int64_t circulantPoints() const { return m_[0] * m_[1] * m_[2]; }
  /// The extreme eigenvalues of the circulant C (of -A's scale: -k V).
  double minEigenvalue() const { return lambdaMin_; }
  double maxEigenvalue() const { return lambdaMax_; }
  /// Bytes kept between applies (1 / lambda and the point -> circulant positions).
  std::size_t memoryBytes() const { return invLambda_.size() * sizeof(double) + pos_.size() * sizeof(std::int64_t); }
  /// Bytes an apply allocates for its duration (one complex array of the circulant's size).
  std::size_t applyWorkBytes() const {
    return static_cast<std::size_t>(circulantPoints()) * sizeof(std::complex<double>);
  }
  /// e.g. "Strang circulant 162 x 162 of the 161 x 161 grid, lambda in [9.1e-06, 34]"
  std::string description() const;

 private:
  // table: t(w) = -k(w h) V for w_k in (-L_k, L_k), layout (w_0 + L_0 - 1) + (2 L_0 - 1) (...)
  void finish(const std::vector<double>& table, const std::array<std::int64_t, 3>& L);

  UniformGridShape grid_;
  CirculantType type_;
  CirculantSize sizeRule_;
  std::array<std::int64_t, 3> m_{{1, 1, 1}};
  std::vector<std::int64_t> pos_;
  std::vector<double> invLambda_;  // 1 / (lambda prod(m)): the inverse FFT is unscaled
  double lambdaMin_ = 0, lambdaMax_ = 0;
  std::string what_;
};

// ---------------------------------------------------------------------------------------------

template <class Kernel>
CirculantPreconditioner::CirculantPreconditioner(const double* coords, const double* volumes, std::int64_t n, int dim,
                                                 const Kernel& kernel, CirculantType type, CirculantSize size,
                                                 const std::string& what)
    : type_(type), sizeRule_(size), what_(what) {
  if (!detail::kernelIsTranslationInvariant(kernel))
    throw std::invalid_argument(what +
                                ": the kernel is not translation invariant (its type does not declare "
                                "is_translation_invariant = true): a circulant needs k(x, y) = k(x - y)");
  try {
    grid_ = findUniformGrid(coords, volumes, n, dim, what);
  } catch (const std::invalid_argument& e) {
    std::string msg = e.what();
    if (msg.find("needs a uniform grid of equal volumes") == std::string::npos)
      msg += "; " + what + " needs a uniform grid of equal volumes";
    throw std::invalid_argument(msg);
  }
  for (int k = 0; k < dim; ++k)
    m_[k] = size == CirculantSize::Smooth ? ToeplitzGridOperator::fastSize(grid_.n[k]) : grid_.n[k];
  pos_.resize(static_cast<std::size_t>(n));
  for (std::int64_t p = 0; p < n; ++p) {
    std::int64_t g = grid_.gridIndex[p];
    const std::int64_t i0 = g % grid_.n[0];
    g /= grid_.n[0];
    const std::int64_t i1 = g % grid_.n[1], i2 = g / grid_.n[1];
    pos_[p] = i0 + m_[0] * (i1 + m_[1] * i2);
  }
  // The kernel's values at the offsets the circulant's rule needs: |w_k| < L_k.
  std::array<std::int64_t, 3> L{{1, 1, 1}};
  for (int k = 0; k < dim; ++k) L[k] = type == CirculantType::Strang ? m_[k] / 2 + 1 : m_[k];
  const std::array<std::int64_t, 3> W{{2 * L[0] - 1, 2 * L[1] - 1, 2 * L[2] - 1}};
  std::vector<double> table(static_cast<std::size_t>(W[0] * W[1] * W[2]));
  std::vector<int> bad(static_cast<std::size_t>(W[2]), 0);
  const double V = grid_.volume;
  const auto& h = grid_.h;
  detail::hostParallelFor(0, W[2], [&](std::int64_t p2) {
    const double zero[3] = {0, 0, 0};
    const double x2 = static_cast<double>(p2 - (L[2] - 1)) * h[2];
    for (std::int64_t p1 = 0; p1 < W[1]; ++p1)
      for (std::int64_t p0 = 0; p0 < W[0]; ++p0) {
        const double x[3] = {static_cast<double>(p0 - (L[0] - 1)) * h[0], static_cast<double>(p1 - (L[1] - 1)) * h[1],
                             x2};
        const double v = -kernel(x, zero) * V;
        if (!std::isfinite(v)) bad[p2] = 1;
        table[static_cast<std::size_t>(p0 + W[0] * (p1 + W[1] * p2))] = v;
      }
  });
  for (std::int64_t p2 = 0; p2 < W[2]; ++p2)
    if (bad[p2])
      throw std::invalid_argument(what + ": the kernel is not finite at some offset x - y of the " + grid_.describe() +
                                  " (expected finite kernel values)");
  double tMax = 0;
  for (double v : table) tMax = std::max(tMax, std::abs(v));
  // Spot check: the kernel on the points themselves is the table's k(x_i - x_j) (a kernel that
  // declares translation invariance but depends on x is refused, not applied wrongly).
  {
    std::uint64_t state = 0x2545F4914F6CDD1Dull;
    auto next = [&state, n] {
      state = state * 6364136223846793005ull + 1442695040888963407ull;
      return static_cast<std::int64_t>((state >> 33) % static_cast<std::uint64_t>(n));
    };
    for (int t = 0; t < 32; ++t) {
      const std::int64_t i = t == 0 ? 0 : next(), j = t == 0 ? n - 1 : next();
      std::int64_t gi = grid_.gridIndex[i], gj = grid_.gridIndex[j];
      std::int64_t off = 0, scale = 1;
      bool inTable = true;
      for (int k = 0; k < 3; ++k) {
        const std::int64_t d = gi % grid_.n[k] - gj % grid_.n[k];
        gi /= grid_.n[k];
        gj /= grid_.n[k];
        if (d <= -L[k] || d >= L[k]) inTable = false;
        off += (d + L[k] - 1) * scale;
        scale *= W[k];
      }
      if (!inTable) continue;
      const double direct = -kernel(coords + i * dim, coords + j * dim) * V;
      if (!(std::abs(direct - table[static_cast<std::size_t>(off)]) <= 1e-9 * tMax)) {
        std::ostringstream msg;
        msg.precision(17);
        msg << what << ": the kernel is not translation invariant on this grid: k(x_" << i << ", x_" << j
            << ") differs from k(x_" << i << " - x_" << j << ", 0) (expected equal: a circulant needs k(x, y) = "
            << "k(x - y))";
        throw std::invalid_argument(msg.str());
      }
    }
  }
  finish(table, L);
}

}  // namespace frach2

#endif
