// FracH2_DDKernel.hpp -- the fractional "direct differentiation" (DD) kernel (paper §2.2, eq. (8)).
//
//   A_ij = V_j * k(x_i, x_j),   k(x, y) = s^(-alpha-d) G(|x - y| / s),
//   G(r) = -(2^alpha Gamma((alpha+d)/2)) / (pi^(d/2) Gamma(d/2)) * M((alpha+d)/2, d/2, -r^2),
//
// with M = 1F1 (Kummer).  The volume V_j is applied by the caller, not here.
//
// Why a table: M is expensive (a series of ~100 terms near r = 8) and the H^2 build evaluates
// the kernel ~10^8..10^10 times.  G is an entire function of x = r^2, so on [0, 64] we store a
// piecewise polynomial in x (Chebyshev interpolant of an accurate long-double evaluator,
// re-expanded in monomials of the local variable t in [-1, 1] so the device evaluation is a
// plain Horner loop).  Working in x = r^2 also means operator() never needs a sqrt.  For
// x >= 64 the algebraic asymptotic series of M is short (<= ~25 terms at x = 64, ~8 at
// x = 1000) and is evaluated directly:
//   M(a, b, -x) ~ Gamma(b)/Gamma(b-a) x^-a sum_s (a)_s (a-b+1)_s / s! x^-s.
// The dropped exponentially small part is ~1e-24 relative at x = 64 (DESIGN.md §4: do not
// switch lower, at x = 45 it reaches 4e-14).
//
// Device code rules (this header is compiled by nvcc in the engine-only CUDA build): no
// std::vector, no exceptions, no long double inside KOKKOS_INLINE_FUNCTIONs; plain ::pow
// etc., which CUDA provides for device code.
#ifndef FRACH2_DDKERNEL_HPP
#define FRACH2_DDKERNEL_HPP

#include <math.h>

#include <string>

#include <Kokkos_Core.hpp>

namespace frach2 {

/// Accurate (long double) evaluation of the dimensionless DD kernel G(r) for d = 1, 2, 3 and
/// 0 < alpha < 2: Kummer-transformed series for r^2 < 64, asymptotic series beyond.
/// Relative error ~1e-17 except near the sign change (absolute ~1e-18 |G(0)|).  Host only; used to
/// build the tables and by the tests.  Throws std::invalid_argument for bad parameters.
double ddKernelG_reference(int dim, double alpha, double r);

/// M(a, b, -x) = 1F1(a; b; -x) for x >= 0, b > 0, by the same method as ddKernelG_reference
/// (Kummer transform M(a,b,-x) = e^-x M(b-a,b,x) for x < 64, asymptotic series for x >= 64).
/// Designed for the DD case -1 < b - a < 0, where the transformed series' terms after the first
/// share one sign (no cancellation); for other (a, b) it is a plain series and may lose digits.
double kummerM_negative_reference(double a, double b, double x);

namespace detail {

/// Table geometry shared by the builder (.cpp) and the device evaluator.
struct DDTableLayout {
  // 64 pieces of width 1 with degree 13: measured max error 1e-15 relative (away from the sign
  // change) and 1.1e-16 |G(0)| absolute (near it) for d = 1..3, 0.2 <= alpha <= 1.99; 6.7 KB.
  static constexpr int pieces = 64;         ///< uniform pieces of [0, xmax] in x = r^2
  static constexpr int degree = 13;         ///< polynomial degree per piece
  static constexpr double xmax = 64.0;      ///< table range; asymptotic series above
  static constexpr int asymTerms = 40;      ///< stored asymptotic coefficients (enough at x = 64)
  static constexpr int tableSize = pieces * (degree + 1);
  static constexpr int size = tableSize + asymTerms;
};

/// Host: fills `out` (DDTableLayout::size doubles) with the table of G for (dim, alpha):
/// per piece p the monomial coefficients c_0..c_degree of G(x) in t = 2 (x - x_p)/w - 1, then the
/// asymptotic coefficients (a)_s (a-b+1)_s / s!.  Returns via the out-parameters the prefactor of
/// the asymptotic series (G ~ asymPrefactor x^-a sum ...) and a = (alpha+d)/2.
void buildDDKernelTable(int dim, double alpha, double* out, double& asymPrefactor, double& asymExponent);

/// Host: throws std::invalid_argument unless dim in {1,2,3}, 0 < alpha < 2 (and finite), and,
/// when checkLength, 0 < smoothing_length < inf.
void validateDDParameters(int dim, double alpha, double smoothing_length, bool checkLength);

}  // namespace detail

/// The fractional DD kernel k(x, y) = s^(-alpha-d) G(|x-y|/s), tabulated per (alpha, d).
///
/// Copy it by value into Kokkos kernels: it holds one Kokkos::View (the table) and scalars.
/// The table lives in MemorySpace; build on the host, evaluate where MemorySpace is accessible.
template <class MemorySpace = Kokkos::HostSpace>
class DDKernel {
 public:
  using memory_space = MemorySpace;
  using layout = detail::DDTableLayout;
  static constexpr bool is_symmetric = true;

  DDKernel() = default;

  /// Builds the table (host, ~1 ms).  Throws std::invalid_argument for dim outside {1,2,3},
  /// alpha outside (0, 2), or a non-positive / non-finite smoothing length.
  DDKernel(int dim, double alpha, double smoothing_length)
      : dim_(dim), alpha_(alpha), s_(smoothing_length) {
    detail::validateDDParameters(dim, alpha, smoothing_length, true);
    inv_s2_ = 1.0 / (s_ * s_);
    scale_ = ::pow(s_, -alpha_ - dim_);
    table_ = Kokkos::View<double*, MemorySpace>("frach2::DDKernel::table", layout::size);
    auto host = Kokkos::create_mirror_view(table_);
    double asymExponent = 0;  // (alpha+d)/2; evaluated as alpha/2 and d/2 separately, see Gx
    detail::buildDDKernelTable(dim_, alpha_, host.data(), asym_prefactor_, asymExponent);
    half_alpha_ = 0.5 * alpha_;
    Kokkos::deep_copy(table_, host);
  }

  KOKKOS_INLINE_FUNCTION int dim() const { return dim_; }
  KOKKOS_INLINE_FUNCTION double alpha() const { return alpha_; }
  KOKKOS_INLINE_FUNCTION double smoothingLength() const { return s_; }

  /// k(x, y) = s^(-alpha-d) G(|x-y|/s) for points of dim() coordinates.
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    double r2 = 0.0;
    for (int k = 0; k < dim_; ++k) {
      const double dk = x[k] - y[k];
      r2 += dk * dk;
    }
    return scale_ * Gx(r2 * inv_s2_);
  }

  /// Dimensionless G(r) (DESIGN.md §4), r >= 0 (G is even).
  KOKKOS_INLINE_FUNCTION double G(double r) const { return Gx(r * r); }

  /// G as a function of x = r^2 >= 0 (what the table is built in).
  KOKKOS_INLINE_FUNCTION double Gx(double x) const {
    if (x < layout::xmax) {
      // Uniform pieces: index from one multiply; x in piece p maps to t in [-1, 1].
      constexpr double inv_half_width = 2.0 * layout::pieces / layout::xmax;
      const double u = x * inv_half_width;  // in [0, 2 pieces)
      int p = static_cast<int>(0.5 * u);
      if (p > layout::pieces - 1) p = layout::pieces - 1;  // rounding just below xmax
      const double t = u - (2 * p + 1);
      const double* c = table_.data() + p * (layout::degree + 1);
      double v = c[layout::degree];
      for (int k = layout::degree - 1; k >= 0; --k) v = v * t + c[k];
      return v;
    }
    // Asymptotic series (also reached by NaN/inf: NaN propagates, inf gives 0).  All terms are
    // positive, so summing them in double is accurate to a few ulp.
    const double* c = table_.data() + layout::tableSize;
    const double ux = 1.0 / x;
    double sum = 1.0, p = ux;
    for (int s = 1; s < layout::asymTerms; ++s) {
      const double term = c[s] * p;
      sum += term;
      if (term < 1e-17 * sum) break;
      p *= ux;
    }
    // x^-a with a = (alpha + d)/2 split as x^(-alpha/2) x^(-d/2): alpha/2 is exact in double,
    // while alpha + d would round (1 ulp of a costs log(x) ulps of G: 4e-15 at r = 3000).
    const double xd = dim_ == 1 ? ::sqrt(x) : dim_ == 2 ? x : x * ::sqrt(x);
    return asym_prefactor_ * sum * ::pow(x, -half_alpha_) / xd;
  }

  /// The table (for diagnostics and memory accounting).
  const Kokkos::View<double*, MemorySpace>& table() const { return table_; }

 private:
  int dim_ = 0;
  double alpha_ = 0, s_ = 0;
  double inv_s2_ = 0, scale_ = 0;
  double asym_prefactor_ = 0, half_alpha_ = 0;
  Kokkos::View<double*, MemorySpace> table_;
};

}  // namespace frach2

#endif
