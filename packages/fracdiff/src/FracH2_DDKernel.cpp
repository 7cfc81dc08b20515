// FracH2_DDKernel.cpp -- accurate (long double) evaluation of M(a, b, -x) and of the DD kernel
// G, and the construction of the device table of FracH2_DDKernel.hpp.  Host only.
#include "FracH2_DDKernel.hpp"

#include "FracH2_FormatNumber.hpp"

#include <cmath>
#include <stdexcept>

namespace frach2 {
namespace {

using ld = long double;

constexpr ld kPi = 3.141592653589793238462643383279502884L;

/// M(a, b, -x) for x >= 0 in long double (64-bit mantissa: the ~150 recurrence steps of the
/// series near x = 64 cost ~1e-17 relative, far below the double the tables store).
ld kummerNegLD(ld a, ld b, ld x) {
  if (x < 64) {
    // Kummer transform M(a,b,-x) = e^-x M(c,b,x), c = b - a.  For -1 < c < 0 every term
    // after the first is negative, so the sum of those terms has no cancellation; the only
    // cancellation is 1 + S near the sign change of G, where the error is absolute (~eps).
    const ld c = b - a;
    ld term = 1, S = 0;
    for (int k = 0; k < 100000; ++k) {
      term *= (c + k) / (b + k) * x / (k + 1);
      S += term;
      if (term == 0 || (k > x && std::fabs(term) < 1e-22L * std::fabs(S))) break;
    }
    return std::exp(-x) * (1 + S);
  }
  // Algebraic asymptotic series; the other (e^-x x^(a-b)) part is below 1e-24 relative here.
  // Terms decrease until s ~ x; stop at 1e-21 or at the smallest term (optimal truncation).
  const ld c2 = a - b + 1;
  ld term = 1, sum = 1;
  for (int s = 0; s < 100000; ++s) {
    const ld next = term * (a + s) * (c2 + s) / ((s + 1) * x);
    if (std::fabs(next) >= std::fabs(term)) break;
    term = next;
    sum += term;
    if (std::fabs(term) < 1e-21L * std::fabs(sum)) break;
  }
  return std::tgamma(b) / std::tgamma(b - a) * std::pow(x, -a) * sum;
}

/// -(2^alpha Gamma(a)) / (pi^(d/2) Gamma(b)), a = (alpha+d)/2, b = d/2.
ld ddPrefactorLD(int dim, ld alpha) {
  const ld a = (alpha + dim) / 2, b = ld(dim) / 2;
  return -std::pow(ld(2), alpha) * std::tgamma(a) / (std::pow(kPi, b) * std::tgamma(b));
}

ld ddKernelG_LD(int dim, ld alpha, ld x) {
  const ld a = (alpha + dim) / 2, b = ld(dim) / 2;
  return ddPrefactorLD(dim, alpha) * kummerNegLD(a, b, x);
}

}  // namespace

namespace detail {

void validateDDParameters(int dim, double alpha, double s, bool checkLength) {
  if (dim < 1 || dim > 3)
    throw std::invalid_argument("DDKernel: dim = " + std::to_string(dim) + " is not 1, 2 or 3");
  if (!(alpha > 0 && alpha < 2))
    throw std::invalid_argument("DDKernel: alpha = " + formatNumber(alpha) + " is outside (0, 2)");
  if (checkLength && !(s > 0 && std::isfinite(s)))
    throw std::invalid_argument("DDKernel: smoothing_length = " + formatNumber(s) +
                                " must be positive and finite");
}

void buildDDKernelTable(int dim, double alpha, double* out, double& asymPrefactor, double& asymExponent) {
  validateDDParameters(dim, alpha, 1.0, false);
  using L = DDTableLayout;
  // Chebyshev coefficients from N > degree+1 first-kind nodes: truncating a longer expansion
  // is within a factor ~2 of the best polynomial, and the dropped tail is ~1e-19 here.
  constexpr int N = 32;
  constexpr int D = L::degree;
  static_assert(N > D, "need more nodes than the degree");
  static_assert(L::xmax == double(1 << L::firstOctave) && L::xfar == double(1 << (L::firstOctave + L::octaves)),
                "the octave pieces must start at xmax and end at xfar");
  // Monomial coefficients of T_0..T_D (in long double): Tm[k][j] = coefficient of t^j in T_k.
  ld Tm[D + 1][D + 1] = {};
  Tm[0][0] = 1;
  Tm[1][1] = 1;
  for (int k = 1; k < D; ++k)
    for (int j = 0; j <= D; ++j)
      Tm[k + 1][j] = (j > 0 ? 2 * Tm[k][j - 1] : 0) - Tm[k - 1][j];
  ld f[N], nodes[N], cosTable[D + 1][N];
  for (int j = 0; j < N; ++j) nodes[j] = std::cos(kPi * (j + ld(0.5)) / N);
  for (int k = 0; k <= D; ++k)
    for (int j = 0; j < N; ++j) cosTable[k][j] = std::cos(kPi * k * (j + ld(0.5)) / N);
  // Piece p covers [x0, x0 + w]; t in [-1, 1] maps to x0 + (t + 1) w / 2.
  for (int p = 0; p < L::pieces + L::octavePieces; ++p) {
    ld x0, w;
    if (p < L::pieces) {
      w = ld(L::xmax) / L::pieces;
      x0 = p * w;
    } else {
      const int e = L::firstOctave + (p - L::pieces) / L::perOctave, j = (p - L::pieces) % L::perOctave;
      const ld X = std::ldexp(ld(1), e);
      w = X / L::perOctave;
      x0 = X + j * w;
    }
    for (int j = 0; j < N; ++j) f[j] = ddKernelG_LD(dim, alpha, x0 + (nodes[j] + 1) * w / 2);
    ld cheb[D + 1];
    for (int k = 0; k <= D; ++k) {
      ld sum = 0;
      for (int j = 0; j < N; ++j) sum += f[j] * cosTable[k][j];
      cheb[k] = (k == 0 ? 1 : 2) * sum / N;
    }
    // Re-expand in monomials of t: on these short pieces G is close to its Taylor series, so
    // the monomial coefficients decay like the Chebyshev ones and Horner stays well conditioned
    // (checked by the tests against the reference evaluator at many points).
    double* c = out + p * (D + 1);
    for (int j = 0; j <= D; ++j) {
      ld m = 0;
      for (int k = j; k <= D; ++k) m += cheb[k] * Tm[k][j];
      c[j] = static_cast<double>(m);
    }
  }
  // Asymptotic coefficients (a)_s (a-b+1)_s / s!  and the prefactor
  // G ~ -(2^alpha Gamma(a)) / (pi^(d/2) Gamma(b)) * Gamma(b)/Gamma(b-a) x^-a sum.
  const ld a = (ld(alpha) + dim) / 2, b = ld(dim) / 2, c2 = a - b + 1;
  ld coef = 1;
  double* asym = out + L::tableSize;
  for (int s = 0; s < L::asymTerms; ++s) {
    asym[s] = static_cast<double>(coef);
    coef *= (a + s) * (c2 + s) / (s + 1);
  }
  asymPrefactor = static_cast<double>(ddPrefactorLD(dim, alpha) * std::tgamma(b) / std::tgamma(b - a));
  asymExponent = static_cast<double>(a);
}

}  // namespace detail

double ddKernelG_reference(int dim, double alpha, double r) {
  detail::validateDDParameters(dim, alpha, 1.0, false);
  const ld rl = r;
  return static_cast<double>(ddKernelG_LD(dim, alpha, rl * rl));
}

double kummerM_negative_reference(double a, double b, double x) {
  if (!(b > 0) || !std::isfinite(a) || !std::isfinite(b))
    throw std::invalid_argument("kummerM_negative_reference: needs finite a and b > 0, got a = " +
                                formatNumber(a) + ", b = " + formatNumber(b));
  if (!(x >= 0))
    throw std::invalid_argument("kummerM_negative_reference: x = " + formatNumber(x) + " must be >= 0");
  return static_cast<double>(kummerNegLD(a, b, x));
}

}  // namespace frach2
