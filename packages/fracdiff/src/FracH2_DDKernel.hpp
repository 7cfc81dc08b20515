// FracH2_DDKernel.hpp -- the fractional "direct differentiation" (DD) kernel (paper §2.2, eq. (8)).
//
//   A_ij = V_j * k(x_i, x_j),   k(x, y) = s^(-alpha-d) G(|x - y| / s),
//   G(r) = -(2^alpha Gamma((alpha+d)/2)) / (pi^(d/2) Gamma(d/2)) * M((alpha+d)/2, d/2, -r^2),
//
// with M = 1F1 (Kummer).  The volume V_j is applied by the caller, not here.
//
// Why a table: M is expensive (a series of ~100 terms near r = 8) and the H^2 build evaluates
// the kernel ~10^8..10^10 times.  G is an entire function of x = r^2, so we store it as a
// piecewise polynomial in x (Chebyshev interpolant of an accurate long-double evaluator,
// re-expanded in monomials of the local variable t in [-1, 1] so the device evaluation is a
// plain Horner loop of degree 13).  Working in x = r^2 also means operator() needs no sqrt.
//  * x in [0, 64): 64 uniform pieces of width 1;
//  * x in [64, 2^22) (8 <= r < 2048): 8 pieces per octave [2^e, 2^(e+1)), found from the
//    exponent and the top three mantissa bits of x.  Relative width 1/8 keeps the Bernstein
//    ellipse of each piece in Re x > x/2, where the e^-x part of M is negligible, so degree 13
//    still gives ~1e-16 relative although G decays like x^-(d+alpha)/2 there;
//  * x >= 2^22: the algebraic asymptotic series of M (3-4 terms there),
//      M(a, b, -x) ~ Gamma(b)/Gamma(b-a) x^-a sum_s (a)_s (a-b+1)_s / s! x^-s.
// The builder evaluates x >= 64 with the same asymptotic series (in long double), whose dropped
// exponentially small part is ~1e-24 relative at x = 64 (ARCHITECTURE.md §4: do not switch lower, at
// x = 45 it reaches 4e-14).
//
// Device code rules (this header is compiled by nvcc in the engine-only CUDA build): no
// std::vector, no exceptions, no long double inside KOKKOS_INLINE_FUNCTIONs; plain ::pow
// etc., which CUDA provides for device code.
#ifndef FRACH2_DDKERNEL_HPP
#define FRACH2_DDKERNEL_HPP

#include <math.h>
#include <string.h>

#include <cstdint>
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
  // Accurate to rounding, relative away from the sign change and absolute (in |G(0)|) near it,
  // for d = 1..3, 0.2 <= alpha <= 1.99 (test fracdiff_kernels_test; benchmarks/NOTES.md); 22 KB in all.
  static constexpr int degree = 13;                ///< polynomial degree per piece
  static constexpr int pieces = 64;                ///< uniform pieces of [0, xmax) in x = r^2
  static constexpr double xmax = 64.0;             ///< = 2^firstOctave: end of the uniform part
  static constexpr int firstOctave = 6;            ///< octave pieces start at x = 2^6
  static constexpr int octaves = 16;               ///< ... and end at x = 2^22 (r = 2048)
  static constexpr int perOctave = 8;              ///< pieces per octave (top 3 mantissa bits)
  static constexpr double xfar = 4194304.0;        ///< 2^(firstOctave + octaves): series above
  static constexpr int octavePieces = octaves * perOctave;
  static constexpr int asymTerms = 40;             ///< stored asymptotic coefficients
  static constexpr int tableSize = (pieces + octavePieces) * (degree + 1);
  static constexpr int size = tableSize + asymTerms;
};

/// Host: fills `out` (DDTableLayout::size doubles) with the table of G for (dim, alpha):
/// per piece the monomial coefficients c_0..c_degree of G(x) in the local t in [-1, 1] (uniform
/// pieces first, then the octave pieces in increasing x), then the asymptotic coefficients
/// (a)_s (a-b+1)_s / s!.  Returns via the out-parameters the prefactor of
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
  static constexpr bool is_translation_invariant = true;  ///< k(x, y) = k(x - y): congruent dense blocks shared

  DDKernel() = default;

  /// Builds the table (on the host, once per kernel).  Throws std::invalid_argument for dim outside {1,2,3},
  /// alpha outside (0, 2), or a non-positive / non-finite smoothing length.
  DDKernel(int dim, double alpha, double smoothing_length)
      : dim_(dim), alpha_(alpha), s_(smoothing_length) {
    detail::validateDDParameters(dim, alpha, smoothing_length, true);
    inv_s2_ = 1.0 / (s_ * s_);
    // s^(-alpha-d) as s^-alpha / s^d: the exponent alpha + d would round (see asymptotic()).
    scale_ = ::pow(s_, -alpha_) / (dim_ == 1 ? s_ : dim_ == 2 ? s_ * s_ : s_ * s_ * s_);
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

  /// Dimensionless G(r) (ARCHITECTURE.md §4), r >= 0 (G is even).
  KOKKOS_INLINE_FUNCTION double G(double r) const { return Gx(r * r); }

  /// G as a function of x = r^2 >= 0 (what the table is built in).
  KOKKOS_INLINE_FUNCTION double Gx(double x) const {
    int p;     // piece
    double t;  // local variable in [-1, 1]
    if (x < layout::xmax) {
      // Uniform pieces: index from one multiply.
      constexpr double inv_half_width = 2.0 * layout::pieces / layout::xmax;
      const double u = x * inv_half_width;  // in [0, 2 pieces)
      p = static_cast<int>(0.5 * u);
      if (p > layout::pieces - 1) p = layout::pieces - 1;  // rounding just below xmax
      t = u - (2 * p + 1);
    } else if (x < layout::xfar) {
      // Octave pieces: x = 2^e m, m in [1, 2); piece j of the octave holds m in [1 + j/8,
      // 1 + (j+1)/8), t = 16 (m - 1) - (2j + 1).  Pure bit operations: exact, no libm call.
      std::uint64_t bits;
      memcpy(&bits, &x, sizeof bits);
      const int e = static_cast<int>(bits >> 52) - 1023;
      const int j = static_cast<int>(bits >> 49) & 7;
      const std::uint64_t mbits = (bits & 0x000FFFFFFFFFFFFFull) | 0x3FF0000000000000ull;
      double m;
      memcpy(&m, &mbits, sizeof m);
      p = layout::pieces + (e - layout::firstOctave) * layout::perOctave + j;
      t = 16.0 * m - (17 + 2 * j);
    } else {
      return asymptotic(x);  // also NaN (propagates) and inf (gives 0)
    }
    const double* c = table_.data() + p * (layout::degree + 1);
    double v = c[layout::degree];
    for (int k = layout::degree - 1; k >= 0; --k) v = v * t + c[k];
    return v;
  }

  /// The asymptotic series of G, used for x >= xfar (and by the tests at smaller x).  All terms
  /// are positive, so summing them in double is accurate to a few ulp.
  KOKKOS_INLINE_FUNCTION double asymptotic(double x) const {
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
