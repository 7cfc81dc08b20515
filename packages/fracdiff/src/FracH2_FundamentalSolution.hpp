// FracH2_FundamentalSolution.hpp -- the fundamental solution of du/dt = Delta^alpha u (paper
// Appendix A), the shape functions Phi_{d,alpha}, R_alpha, and box integrals.  Host only.
//
//   G_alpha(x, t) = t^(-d/alpha) Phi_{d,alpha}(|x| / t^(1/alpha)),
//   Phi_{d,alpha}(r) = (2 pi)^-d int_{R^d} exp(-|w|^alpha - i r.w) dw
//                    (d = 1: (1/pi) int_0^inf cos(r w) e^(-w^alpha) dw,
//                     d = 2: (1/2pi) int_0^inf w e^(-w^alpha) J0(r w) dw).
//
// Method (all in long double; accuracy ~1e-15 relative for 1 <= alpha <= 1.95, all r >= 0;
// ~1e-13 as alpha -> 2, where the Gaussian limit makes the series cancel):
//  * small r:  the power series Phi = C_d sum_k (-1)^k Gamma((2k+d)/alpha) / (k! Gamma(k+d/2)) (r^2/4)^k,
//              C_d = 2^(1-d) / (alpha pi^(d/2)), used while its terms do not cancel badly;
//  * large r:  the asymptotic series (A.6 generalised to d)
//              Phi ~ pi^(-d/2-1) r^-d sum_{n>=1} (-1)^(n+1)/n! Gamma(1+alpha n/2) Gamma((d+alpha n)/2)
//                    sin(pi alpha n/2) (2/r)^(alpha n), used where its smallest term is negligible;
//  * otherwise the Mellin-Barnes integral of the power series,
//              Phi = C_d (1/2 pi i) int_{c-i inf}^{c+i inf} Gamma(-s) Gamma((2s+d)/alpha)/Gamma(s+d/2) (r^2/4)^s ds,
//              -(d+alpha)/2 < c < 0, by the trapezoidal rule, which converges geometrically for this
//              analytic, exponentially decaying integrand.  It is valid for every r, has no Bessel
//              function and only mild cancellation, so it bridges the gap between the two series
//              (for alpha = 1.9 the gap is 3 < r < 11) and is the cross-check of both in the tests.
// Per (d, alpha) the series coefficients and the Mellin-Barnes weights are computed once and cached.
#ifndef FRACH2_FUNDAMENTALSOLUTION_HPP
#define FRACH2_FUNDAMENTALSOLUTION_HPP

namespace frach2 {

/// Phi_{d,alpha}(r) for d in {1, 2, 3}, 1 <= alpha <= 2 (alpha = 1: Cauchy, alpha = 2: Gaussian, in
/// closed form), r >= 0 (r = +inf gives 0).  Throws std::invalid_argument otherwise.
double Phi(int d, double alpha, double r);

/// G_alpha(x, t) = t^(-d/alpha) Phi(d, alpha, |x| / t^(1/alpha)) for t > 0, r_abs = |x| >= 0.
double fundamentalSolution(int d, double alpha, double r_abs, double t);

/// The source q of the paper's Case 2: the standard Gaussian (2 pi)^(-d/2) exp(-r^2 / 2) at |x| = r.
double case2Source(int d, double r);

/// R_alpha = 2 Gamma(1 - 1/alpha) / pi, the first absolute moment of Phi_{1,alpha} (A.4); 1 < alpha <= 2.
double R_alpha(double alpha);

/// Integral of G_alpha(x, t) over the box [-a, a]^d (d = 1, 2, 3; t > 0, a > 0), to ~1e-13 relative.
/// Used to normalise the L1 error (21) of the paper.
double fundamentalSolutionBoxIntegral(int d, double alpha, double t, double halfwidth);

/// Probability mass of Phi_{d,alpha} inside the ball |y| <= R (R >= 0): int_{|y|<=R} Phi(|y|) dy.
double PhiBallMass(int d, double alpha, double R);

/// Which evaluation of Phi to use.  Automatic picks the cheapest one that is accurate; the others
/// force one method (for cross-checks in tests).
enum class PhiMethod { Automatic, PowerSeries, Asymptotic, MellinBarnes };

/// Result of one evaluation with a forced method: value, an estimate of its relative error, and
/// whether the method is considered usable there (a series that does not converge, or cancels
/// too much, reports usable = false; its value is then only indicative).
struct PhiEvaluation {
  double value = 0;
  double relativeErrorEstimate = 0;
  bool usable = false;
  PhiMethod method = PhiMethod::Automatic;
};
PhiEvaluation PhiWithMethod(int d, double alpha, double r, PhiMethod method);

}  // namespace frach2

#endif
