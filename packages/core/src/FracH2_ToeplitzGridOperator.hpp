// FracH2_ToeplitzGridOperator.hpp -- the exact operator A = K diag(V) of a translation-invariant
// kernel on a uniform grid, applied by FFT in O(N log N).  Host only, no Kokkos kernels, no Tpetra.
//
// On a uniform grid x_i = lo + (i_0 h_0, ..., i_{d-1} h_{d-1}) a kernel k(x, y) = k(x - y) gives
// K_ij = k((i - j) h): a d-level Toeplitz matrix.  Its (2 n_k - 1)^d distinct values are placed in
// a circulant of M_k >= 2 n_k - 1 points per dimension (M_k the next 2^a 3^b 5^c), so that
// K x = the first n_k entries of IFFT(FFT(c) .* FFT(x padded with zeros)) exactly (to rounding):
// no approximation, unlike the H^2 matrix.  The spectrum FFT(c) V / prod(M) is computed once
// (real for a symmetric kernel: half the memory); each apply packs two real vectors into one
// complex one (K is real), and skips the 1D transforms of lines that are all zero (forward) or
// whose results are not needed (inverse).  The 1D FFTs are Eigen's (unsupported/Eigen/FFT,
// kissfft: MPL2; FFTW would be GPL); the lines of every pass run on the host threads
// (FracH2_HostParallel.hpp).
//
// What it refuses (std::invalid_argument naming `what`, the input and what was expected): no
// points, dim outside 1..3, non-finite coordinates, points that are not all the nodes of one
// uniform tensor grid (a disk, a file of scattered points, a grid with a point missing or moved),
// volumes that are not all equal, a kernel without `is_translation_invariant = true` or one whose
// values on the grid depend on more than x - y (spot-checked), non-finite kernel values.
#ifndef FRACH2_TOEPLITZ_GRID_OPERATOR_HPP
#define FRACH2_TOEPLITZ_GRID_OPERATOR_HPP

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "FracH2_HostParallel.hpp"
#include "FracH2_KernelTraits.hpp"

namespace frach2 {

/// A uniform tensor grid found in a point set: n[k] nodes (1 for k >= dim) of spacing h[k]
/// from lo[k], and for every input point its grid index i_0 + n_0 (i_1 + n_1 i_2).
struct UniformGridShape {
  int dim = 0;
  std::array<std::int64_t, 3> n{{1, 1, 1}};
  std::array<double, 3> lo{{0, 0, 0}};
  std::array<double, 3> h{{0, 0, 0}};
  double volume = 0;                    ///< the common volume V
  std::vector<std::int64_t> gridIndex;  ///< per input point
  std::int64_t size() const { return n[0] * n[1] * n[2]; }
  std::string describe() const;  ///< e.g. "81 x 81 grid, h = 0.1 x 0.1"
};

/// Finds the uniform grid whose nodes the points (point-major coords, n points) are, in any
/// order; each coordinate may be off its node by 1e-9 h (rounding).  Throws
/// std::invalid_argument starting with `what` otherwise (see the top of the file).
UniformGridShape findUniformGrid(const double* coords, const double* volumes, std::int64_t n, int dim,
                                 const std::string& what);

namespace detail {
/// Unscaled 1D FFTs (Eigen's, on the host threads) along `axis` of the complex array a of
/// M[0] x M[1] x M[2] points (layout i_0 + M_0 (i_1 + M_1 i_2)): every line whose coordinates
/// below `axis` are < M and above it < limit (the lines that hold data or whose results are
/// read).  Shared by ToeplitzGridOperator and CirculantPreconditioner.
void gridFFTPass(std::complex<double>* a, const std::array<std::int64_t, 3>& M, const std::array<std::int64_t, 3>& limit,
                 int axis, bool inverse);

}  // namespace detail

class ToeplitzGridOperator {
 public:
  /// Builds the spectrum of A = K diag(V), K_ij = kernel(x_i, x_j), for the points (point-major
  /// coords, n points in dim dimensions) and volumes.  Kernel: the FracH2 kernel concept
  /// (double operator()(const double* x, const double* y) const, callable on the host, from
  /// several threads) with `static constexpr bool is_translation_invariant = true`.  `what` opens
  /// every error message (e.g. "Operator/Type = FFT").
  template <class Kernel>
  ToeplitzGridOperator(const double* coords, const double* volumes, std::int64_t n, int dim, const Kernel& kernel,
                       const std::string& what = "FFT operator");

  /// Y(:, c) = A X(:, c) for c < nv: X and Y column-major (leading dimensions ldx, ldy >= N), in
  /// the input point order.  Y is overwritten; X and Y must not overlap.  Safe to call from
  /// several threads at once (the work array is the call's own).
  void apply(const double* X, std::size_t ldx, double* Y, std::size_t ldy, std::size_t nv) const;

  std::int64_t size() const { return static_cast<std::int64_t>(pos_.size()); }
  const UniformGridShape& grid() const { return grid_; }
  /// Circulant (FFT) size per dimension (1 for k >= dim).
  const std::array<std::int64_t, 3>& fftSize() const { return m_; }
  /// "the 81 x 81 grid, h = ..., circulant 162 x 162; exact (block Toeplitz by FFT)"
  std::string description() const;
  /// Whether the spectrum is real (a symmetric kernel) and stored as such.
  bool realSpectrum() const { return !spectrumRe_.empty(); }
  /// Bytes kept between applies: the spectrum and the point -> grid positions.
  std::size_t memoryBytes() const {
    return spectrumRe_.size() * sizeof(double) + spectrum_.size() * sizeof(std::complex<double>) +
           pos_.size() * sizeof(std::int64_t);
  }
  /// Bytes an apply allocates for its duration (one complex array of the FFT size).
  std::size_t applyWorkBytes() const { return static_cast<std::size_t>(fftPoints()) * sizeof(std::complex<double>); }
  std::int64_t fftPoints() const { return m_[0] * m_[1] * m_[2]; }
  /// A_ii (all equal: k(0) V).
  double diagonal() const { return diagonal_; }

  /// The smallest M >= n whose prime factors are 2, 3 and 5 only (kissfft's fast radices).
  static std::int64_t fastSize(std::int64_t n);

 private:
  // The circulant's first column c (fftPoints() complex values, layout i_0 + M_0 (i_1 + M_1 i_2))
  // -> the spectrum (times V / prod M), stored real if its imaginary part is rounding.
  void finishSpectrum(std::vector<std::complex<double>>& c, double kernelMax);

  UniformGridShape grid_;
  std::array<std::int64_t, 3> m_{{1, 1, 1}};
  std::vector<std::int64_t> pos_;                 // per input point: its place in the FFT array
  std::vector<double> spectrumRe_;                // real spectrum, or
  std::vector<std::complex<double>> spectrum_;    // complex spectrum
  double diagonal_ = 0;
  std::string what_;
};

// ---------------------------------------------------------------------------------------------

template <class Kernel>
ToeplitzGridOperator::ToeplitzGridOperator(const double* coords, const double* volumes, std::int64_t n, int dim,
                                           const Kernel& kernel, const std::string& what)
    : what_(what) {
  if (!detail::kernelIsTranslationInvariant(kernel))
    throw std::invalid_argument(what +
                                ": the kernel is not translation invariant (its type does not declare "
                                "is_translation_invariant = true): the FFT needs k(x, y) = k(x - y)");
  grid_ = findUniformGrid(coords, volumes, n, dim, what);
  for (int k = 0; k < dim; ++k) m_[k] = grid_.n[k] > 1 ? fastSize(2 * grid_.n[k] - 1) : 1;
  const std::int64_t M0 = m_[0], M1 = m_[1];
  pos_.resize(static_cast<std::size_t>(n));
  for (std::int64_t p = 0; p < n; ++p) {
    std::int64_t g = grid_.gridIndex[p];
    const std::int64_t i0 = g % grid_.n[0];
    g /= grid_.n[0];
    const std::int64_t i1 = g % grid_.n[1], i2 = g / grid_.n[1];
    pos_[p] = i0 + M0 * (i1 + M1 * i2);
  }
  // The circulant's first column: c at the wrapped offset (d mod M) holds k(d h, 0), for
  // d_k in (-n_k, n_k).  Planes of the last dimension in parallel.
  std::vector<std::complex<double>> c(static_cast<std::size_t>(fftPoints()));
  const auto& nn = grid_.n;
  const auto& h = grid_.h;
  const std::int64_t planes = 2 * nn[2] - 1;
  std::vector<double> planeMax(static_cast<std::size_t>(planes), 0.0);
  std::vector<int> planeBad(static_cast<std::size_t>(planes), 0);
  detail::hostParallelFor(0, planes, [&](std::int64_t p2) {
    const std::int64_t d2 = p2 - (nn[2] - 1);
    const std::int64_t w2 = d2 < 0 ? d2 + m_[2] : d2;
    const double zero[3] = {0, 0, 0};
    double mx = 0;
    for (std::int64_t d1 = -(nn[1] - 1); d1 < nn[1]; ++d1) {
      const std::int64_t w1 = d1 < 0 ? d1 + M1 : d1;
      for (std::int64_t d0 = -(nn[0] - 1); d0 < nn[0]; ++d0) {
        const std::int64_t w0 = d0 < 0 ? d0 + M0 : d0;
        const double x[3] = {static_cast<double>(d0) * h[0], static_cast<double>(d1) * h[1],
                             static_cast<double>(d2) * h[2]};
        const double v = kernel(x, zero);
        if (!std::isfinite(v)) planeBad[p2] = 1;
        mx = std::max(mx, std::abs(v));
        c[static_cast<std::size_t>(w0 + M0 * (w1 + M1 * w2))] = v;
      }
    }
    planeMax[p2] = mx;
  });
  double kernelMax = 0;
  for (std::int64_t p2 = 0; p2 < planes; ++p2) {
    if (planeBad[p2])
      throw std::invalid_argument(what + ": the kernel is not finite at some offset x - y of the grid (" +
                                  grid_.describe() + ")");
    kernelMax = std::max(kernelMax, planeMax[p2]);
  }
  // Spot check that the kernel on the points themselves is the table's k(x_i - x_j): a kernel
  // that declares translation invariance but depends on x (or a grid the table misreads) is
  // refused, not applied wrongly.  32 pairs of a fixed pseudo-random sequence, the corners first.
  {
    std::uint64_t state = 0x9E3779B97F4A7C15ull;
    auto next = [&state, n] {
      state = state * 6364136223846793005ull + 1442695040888963407ull;
      return static_cast<std::int64_t>((state >> 33) % static_cast<std::uint64_t>(n));
    };
    for (int t = 0; t < 32; ++t) {
      const std::int64_t i = t == 0 ? 0 : t == 1 ? n - 1 : next(), j = t == 0 ? n - 1 : t == 1 ? 0 : next();
      std::int64_t gi = grid_.gridIndex[i], gj = grid_.gridIndex[j];
      std::int64_t w[3];
      for (int k = 0; k < 3; ++k) {
        const std::int64_t d = gi % nn[k] - gj % nn[k];
        gi /= nn[k];
        gj /= nn[k];
        w[k] = d < 0 ? d + m_[k] : d;
      }
      const double table = c[static_cast<std::size_t>(w[0] + M0 * (w[1] + M1 * w[2]))].real();
      const double direct = kernel(coords + i * dim, coords + j * dim);
      if (!(std::abs(direct - table) <= 1e-9 * kernelMax)) {
        std::ostringstream msg;
        msg.precision(17);
        msg << what << ": the kernel is not translation invariant on this grid: k(x_" << i << ", x_" << j
            << ") = " << direct << " but k(x_" << i << " - x_" << j << ", 0) = " << table
            << " (expected equal: the FFT needs k(x, y) = k(x - y))";
        throw std::invalid_argument(msg.str());
      }
    }
  }
  {
    const double zero[3] = {0, 0, 0};
    diagonal_ = kernel(zero, zero) * grid_.volume;
  }
  finishSpectrum(c, kernelMax);
}

}  // namespace frach2

#endif
