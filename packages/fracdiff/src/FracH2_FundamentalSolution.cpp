// FracH2_FundamentalSolution.cpp -- Phi_{d,alpha}, its ball mass, box integrals (see the header
// for the three methods).  Everything is computed in long double (64-bit mantissa on x86) so
// that the moderate cancellation we accept in each method (<= 1e3) still leaves ~1e-15.
#include "FracH2_FundamentalSolution.hpp"

#include "FracH2_FormatNumber.hpp"

#include <cmath>
#include <complex>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

namespace frach2 {
namespace {

using ld = long double;
using cld = std::complex<ld>;

constexpr ld kPi = 3.141592653589793238462643383279502884L;
constexpr ld kEps = std::numeric_limits<ld>::epsilon();  // 1.1e-19 (x86 80-bit)

// Acceptance thresholds of the two series: a series result is used when its estimated relative
// error is below kSeriesTol; otherwise the Mellin-Barnes integral is.
constexpr ld kSeriesTol = 1e-16L;
constexpr ld kMaxCancellation = 1e3L;  // sum |terms| / |sum| we accept (costs 3 of 19 digits)

/// Gamma(z) for complex z off the poles: shift to Re >= 20, then Stirling's series (8 terms,
/// truncation < 1e-23 there).  The shift product keeps relative accuracy next to poles.
cld cgamma(cld z) {
  cld prod = 1, w = z;
  while (w.real() < 20) {
    prod *= w;
    w += ld(1);
  }
  // B_{2k} / (2k (2k-1)), k = 1..8.
  static const ld c[8] = {1.0L / 12,        -1.0L / 360,         1.0L / 1260,      -1.0L / 1680,
                          1.0L / 1188,      -691.0L / 360360,    1.0L / 156,       -3617.0L / 122400};
  const cld winv = ld(1) / w, w2inv = winv * winv;
  cld series = 0, p = winv;
  for (int k = 0; k < 8; ++k) {
    series += c[k] * p;
    p *= w2inv;
  }
  const cld lg = (w - ld(0.5)) * std::log(w) - w + ld(0.5) * std::log(2 * kPi) + series;
  return std::exp(lg) / prod;
}

/// Per (d, alpha): series coefficients, Mellin-Barnes weights and the switch-over radii.
struct PhiTables {
  int d = 0;
  ld alpha = 0;
  ld Cd = 0;      ///< 2^(1-d) / (alpha pi^(d/2)), the power-series prefactor
  ld omega = 0;   ///< surface of the unit sphere, 2 pi^(d/2) / Gamma(d/2)
  ld asPref = 0;  ///< pi^(-d/2-1), the asymptotic-series prefactor
  // Power series: term k = (-1)^k exp(psLog[k]) z^k, z = r^2/4.
  std::vector<ld> psLog;
  // Asymptotic series: term n = asSin[n] exp(asLog[n]) (2/r)^(alpha n) (index 0 unused).
  std::vector<ld> asLog, asSin;
  // Mellin-Barnes trapezoidal rule on s = c + i j h:  g_j = Gamma(-s) Gamma((2s+d)/alpha) / Gamma(s+d/2)
  // (Phi), and gM_j = g_j / (2s + d) on its own line (ball mass).
  ld c = 0, h = 0, cM = 0, hM = 0;
  std::vector<cld> g, gM;
  // Radii of the method switches (found once by bisection on the error estimates).
  ld rPower = 0, rAsym = 0;
};

struct SeriesResult {
  ld value = 0;   ///< the sum (without prefactors)
  ld relErr = 1;  ///< estimated relative error
  bool usable = false;
};

/// sum_k (-1)^k exp(psLog[k]) z^k [/(2k+d) when mass].  Rejects early once a term exceeds
/// kMaxCancellation times the first (the sum cannot exceed the first term in size).
SeriesResult powerSeries(const PhiTables& T, ld z, bool mass) {
  SeriesResult res;
  if (z == 0) {
    res.value = std::exp(T.psLog[0]) / (mass ? T.d : 1);
    res.relErr = kEps;
    res.usable = true;
    return res;
  }
  const ld L = std::log(z);
  ld sum = 0, abs = 0, first = 0, prev = 0;
  for (std::size_t k = 0; k < T.psLog.size(); ++k) {
    ld t = std::exp(T.psLog[k] + ld(k) * L);
    if (mass) t /= ld(2 * k + T.d);
    if (k == 0) first = t;
    if (t > kMaxCancellation * first) return res;  // hopeless cancellation: use another method
    sum += (k % 2 ? -t : t);
    abs += t;
    if (k > 0 && t < prev && t < 1e-21L * abs) {
      res.value = sum;
      res.relErr = 4 * kEps * abs / std::fabs(sum);
      res.usable = res.relErr < kSeriesTol && abs < kMaxCancellation * std::fabs(sum);
      return res;
    }
    prev = t;
  }
  return res;  // not converged within the stored terms
}

/// sum_{n>=1} asSin[n] exp(asLog[n]) (2/r)^(alpha n) [/(alpha n) when mass], truncated at the
/// smallest term (it is asymptotic, i.e. divergent, for alpha > 1).
SeriesResult asymptoticSeries(const PhiTables& T, ld r, bool mass) {
  SeriesResult res;
  const ld Lw = T.alpha * std::log(2 / r);
  ld sum = 0, abs = 0, prevMag = std::numeric_limits<ld>::infinity();
  for (std::size_t n = 1; n < T.asLog.size(); ++n) {
    ld mag = std::exp(T.asLog[n] + ld(n) * Lw);
    if (mass) mag /= T.alpha * ld(n);
    if (mag > prevMag) {  // past the smallest term: the truncation error is about that term
      if (abs == 0) return res;
      res.value = sum;
      res.relErr = (prevMag + 4 * kEps * abs) / std::fabs(sum);
      res.usable = res.relErr < kSeriesTol && abs < kMaxCancellation * std::fabs(sum);
      return res;
    }
    const ld term = mag * T.asSin[n];
    sum += term;
    abs += std::fabs(term);
    if (abs > 0 && mag < 1e-21L * abs) {
      res.value = sum;
      res.relErr = 4 * kEps * abs / std::fabs(sum);
      res.usable = res.relErr < kSeriesTol && abs < kMaxCancellation * std::fabs(sum);
      return res;
    }
    prevMag = mag;
  }
  return res;
}

/// Trapezoidal rule for (1/2pi) int Re[g(t) z^(c+it)] dt over the real line (g(-t) = conj g(t)):
/// (h/pi) z^c [Re g_0 / 2 + sum_j Re(g_j e^(i j h log z))].  The phase is advanced by complex
/// multiplication and re-synchronised every 32 steps.
ld mellinBarnesSum(const std::vector<cld>& g, ld c, ld h, ld z) {
  const ld L = std::log(z);
  const cld step(std::cos(h * L), std::sin(h * L));
  cld e = 1;
  ld sum = g[0].real() / 2;
  for (std::size_t j = 1; j < g.size(); ++j) {
    if (j % 32 == 0)
      e = cld(std::cos(ld(j) * h * L), std::sin(ld(j) * h * L));
    else
      e *= step;
    sum += g[j].real() * e.real() - g[j].imag() * e.imag();
  }
  return h / kPi * std::exp(c * L) * sum;
}

/// Weights g_j on s = c + i j h until they drop below 1e-25 of their maximum.
std::vector<cld> mellinBarnesWeights(int d, ld alpha, ld c, ld h, bool mass) {
  std::vector<cld> g;
  ld gmax = 0;
  for (int j = 0; j < 200000; ++j) {
    const cld s(c, j * h);
    cld v = cgamma(-s) * cgamma((ld(2) * s + ld(d)) / alpha) / cgamma(s + ld(d) / 2);
    if (mass) v /= (ld(2) * s + ld(d));
    g.push_back(v);
    gmax = std::max(gmax, std::abs(v));
    if (j > 8 && std::abs(v) < 1e-25L * gmax) break;
  }
  return g;
}

ld phiMellinBarnes(const PhiTables& T, ld r) { return T.Cd * mellinBarnesSum(T.g, T.c, T.h, r * r / 4); }

std::shared_ptr<const PhiTables> buildTables(int d, double alpha_d) {
  auto T = std::make_shared<PhiTables>();
  const ld alpha = alpha_d;
  T->d = d;
  T->alpha = alpha;
  T->Cd = std::pow(ld(2), ld(1 - d)) / (alpha * std::pow(kPi, ld(d) / 2));
  T->omega = 2 * std::pow(kPi, ld(d) / 2) / std::tgamma(ld(d) / 2);
  T->asPref = std::pow(kPi, -ld(d) / 2 - 1);
  // Power series: its terms decay for alpha > 1 only; 600 terms cover every r where it is used.
  const int K = 600;
  T->psLog.resize(K);
  for (int k = 0; k < K; ++k)
    T->psLog[k] = std::lgamma((2 * ld(k) + d) / alpha) - std::lgamma(ld(k) + 1) - std::lgamma(ld(k) + ld(d) / 2);
  // Asymptotic series.  sin(pi alpha n / 2) with the argument reduced mod 2 first (exact zeros
  // for rational alpha stay ~0 instead of ~1e-16 n).
  const int N = 1200;
  T->asLog.assign(N, 0);
  T->asSin.assign(N, 0);
  for (int n = 1; n < N; ++n) {
    T->asLog[n] = std::lgamma(1 + alpha * n / 2) + std::lgamma((d + alpha * n) / 2) - std::lgamma(ld(n) + 1);
    const ld x = std::fmod(alpha * n / 2, ld(2));
    T->asSin[n] = (n % 2 ? 1 : -1) * std::sin(kPi * x);
  }
  // Mellin-Barnes lines: Phi on the middle of the strip -(d+alpha)/2 < c < 0 (the pole of
  // Gamma((2s+d)/alpha) at s = -d/2 cancels against 1/Gamma(s+d/2)); the mass on the middle of
  // -(d+alpha)/2 < c < -d/2 (left of the pole of 1/(2s+d), whose residue is the total mass 1).
  // Trapezoidal error ~ exp(-2 pi delta'/h) for a strip half-width delta' = 0.75 delta: the
  // factor 50 gives ~1e-22, leaving room for the z^(+-delta') growth on the strip edges.
  const ld delta = (d + alpha) / 4, deltaM = alpha / 4;
  T->c = -(d + alpha) / 4;
  // For d = 1, alpha = 1 the middle is exactly the removable point s = -d/2 (0/0 in floating
  // point at t = 0); step off it (the margin 0.75 delta below still holds).
  if (std::fabs(T->c + ld(d) / 2) < 0.01L) T->c -= 0.05L;
  T->h = 2 * kPi * 0.75L * delta / 50;
  T->cM = -(d + alpha / 2) / 2;
  T->hM = 2 * kPi * 0.75L * deltaM / 50;
  T->g = mellinBarnesWeights(d, alpha, T->c, T->h, false);
  T->gM = mellinBarnesWeights(d, alpha, T->cM, T->hM, true);
  // Switch radii by bisection of "usable" (both are monotone in r): the power series up to
  // rPower, the asymptotic series from rAsym on.
  {
    ld lo = 0, hi = 64;
    if (powerSeries(*T, hi * hi / 4, false).usable) lo = hi;
    for (int it = 0; it < 40 && lo < hi; ++it) {
      const ld mid = (lo + hi) / 2;
      (powerSeries(*T, mid * mid / 4, false).usable ? lo : hi) = mid;
    }
    T->rPower = lo;
  }
  {
    ld lo = 0.01L, hi = 4096;
    if (!asymptoticSeries(*T, hi, false).usable) lo = hi = std::numeric_limits<ld>::infinity();
    for (int it = 0; it < 40 && std::isfinite(hi); ++it) {
      const ld mid = (lo + hi) / 2;
      (asymptoticSeries(*T, mid, false).usable ? hi : lo) = mid;
    }
    T->rAsym = hi;
  }
  return T;
}

/// Cached tables (a handful of (d, alpha) pairs are used per run).
std::shared_ptr<const PhiTables> tables(int d, double alpha) {
  static std::mutex mutex;
  static std::vector<std::shared_ptr<const PhiTables>> cache;
  std::lock_guard<std::mutex> lock(mutex);
  for (const auto& t : cache)
    if (t->d == d && t->alpha == ld(alpha)) return t;
  auto t = buildTables(d, alpha);
  if (cache.size() >= 16) cache.erase(cache.begin());
  cache.push_back(t);
  return t;
}

void validate(const char* fn, int d, double alpha) {
  if (d < 1 || d > 3)
    throw std::invalid_argument(std::string(fn) + ": dimension d = " + std::to_string(d) + " is not 1, 2 or 3");
  // alpha < 1 would need other methods near r = 0 (the power series diverges there); the
  // paper's range is 1 < alpha < 2.
  if (!(alpha >= 1 && alpha <= 2))
    throw std::invalid_argument(std::string(fn) + ": alpha = " + formatNumber(alpha) + " is outside [1, 2]");
}

void validateNonNegative(const char* fn, const char* name, double v) {
  if (!(v >= 0))
    throw std::invalid_argument(std::string(fn) + ": " + name + " = " + formatNumber(v) + " must be >= 0");
}

void validatePositive(const char* fn, const char* name, double v) {
  if (!(v > 0 && std::isfinite(v)))
    throw std::invalid_argument(std::string(fn) + ": " + name + " = " + formatNumber(v) +
                                " must be positive and finite");
}

/// Closed forms for alpha = 1 (Cauchy) and alpha = 2 (Gaussian, variance 2 per coordinate).
ld phiClosedForm(int d, ld alpha, ld r) {
  if (alpha == 2) return std::pow(4 * kPi, -ld(d) / 2) * std::exp(-r * r / 4);
  return std::tgamma(ld(d + 1) / 2) / std::pow(kPi, ld(d + 1) / 2) * std::pow(1 + r * r, -ld(d + 1) / 2);
}

/// Mass of the ball |y| <= R and its complement 1 - mass, each to relative accuracy.
struct Mass {
  ld inside, outside;
};

Mass massClosedForm(int d, ld alpha, ld R) {
  ld in;
  if (alpha == 2) {
    if (d == 1) return {std::erf(R / 2), std::erfc(R / 2)};
    if (d == 2) return {-std::expm1(-R * R / 4), std::exp(-R * R / 4)};
    const ld tail = std::erfc(R / 2) + R / std::sqrt(kPi) * std::exp(-R * R / 4);
    return {std::erf(R / 2) - R / std::sqrt(kPi) * std::exp(-R * R / 4), tail};
  }
  if (d == 1) {
    in = 2 / kPi * std::atan(R);
    return {in, 2 / kPi * std::atan(1 / R)};
  }
  if (d == 2) {
    const ld q = 1 / std::sqrt(1 + R * R);
    return {R * R * q / (1 + q) * q, q};  // 1 - q = R^2 q^2 / (1 + q)
  }
  in = 2 / kPi * (std::atan(R) - R / (1 + R * R));
  return {in, 2 / kPi * (std::atan(1 / R) + R / (1 + R * R))};
}

Mass ballMass(const PhiTables& T, ld R) {
  if (R == 0) return {0, 1};
  if (std::isinf(R)) return {1, 0};
  if (T.alpha == 1 || T.alpha == 2) return massClosedForm(T.d, T.alpha, R);
  const ld z = R * R / 4;
  if (R <= T.rPower) {
    const auto s = powerSeries(T, z, true);
    if (s.usable) {
      const ld in = T.omega * T.Cd * std::pow(R, ld(T.d)) * s.value;
      return {in, 1 - in};
    }
  }
  if (R >= T.rAsym) {
    const auto s = asymptoticSeries(T, R, true);
    if (s.usable) {
      const ld out = T.omega * T.asPref * s.value;
      return {1 - out, out};
    }
  }
  // Mellin-Barnes on the line left of the pole at s = -d/2: mass = 1 + integral.
  const ld out = -T.omega * T.Cd * std::pow(R, ld(T.d)) * mellinBarnesSum(T.gM, T.cM, T.hM, z);
  return {1 - out, out};
}

/// Gauss-Legendre nodes and weights on [0, 1] (Newton on P_n in long double).
struct GaussRule {
  std::vector<ld> x, w;
};

const GaussRule& gaussLegendre01() {
  static const GaussRule rule = [] {
    const int n = 64;
    GaussRule g;
    g.x.resize(n);
    g.w.resize(n);
    for (int i = 0; i < n; ++i) {
      ld x = std::cos(kPi * (i + ld(0.75)) / (n + ld(0.5))), dp = 0;
      for (int it = 0; it < 100; ++it) {
        ld p0 = 1, p1 = x;
        for (int k = 2; k <= n; ++k) {
          const ld p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
          p0 = p1;
          p1 = p2;
        }
        dp = n * (x * p1 - p0) / (x * x - 1);
        const ld dx = p1 / dp;
        x -= dx;
        if (std::fabs(dx) < 1e-21L) break;
      }
      g.x[i] = (1 - x) / 2;
      g.w[i] = 1 / ((1 - x * x) * dp * dp);  // 2/((1-x^2) P_n'^2), halved for [0, 1]
    }
    return g;
  }();
  return rule;
}

}  // namespace

PhiEvaluation PhiWithMethod(int d, double alpha, double r, PhiMethod method) {
  validate("Phi", d, alpha);
  validateNonNegative("Phi", "r", r);
  PhiEvaluation out;
  out.method = method;
  const ld rl = r;
  if (std::isinf(rl)) {
    out.usable = true;
    return out;
  }
  const bool closed = (alpha == 1 || alpha == 2);
  if (method == PhiMethod::Automatic) {
    if (closed) {
      out.value = static_cast<double>(phiClosedForm(d, alpha, rl));
      out.relativeErrorEstimate = static_cast<double>(8 * kEps);
      out.usable = true;
      return out;
    }
    const auto T = tables(d, alpha);
    if (rl <= T->rPower) method = PhiMethod::PowerSeries;
    else if (rl >= T->rAsym) method = PhiMethod::Asymptotic;
    else method = PhiMethod::MellinBarnes;
    out = PhiWithMethod(d, alpha, r, method);
    if (!out.usable) out = PhiWithMethod(d, alpha, r, PhiMethod::MellinBarnes);
    return out;
  }
  const auto T = tables(d, alpha);
  if (method == PhiMethod::PowerSeries) {
    const auto s = powerSeries(*T, rl * rl / 4, false);
    out.value = static_cast<double>(T->Cd * s.value);
    out.relativeErrorEstimate = static_cast<double>(s.relErr);
    out.usable = s.usable;
  } else if (method == PhiMethod::Asymptotic) {
    if (rl == 0) return out;  // not usable at 0
    const auto s = asymptoticSeries(*T, rl, false);
    out.value = static_cast<double>(T->asPref * std::pow(rl, -ld(d)) * s.value);
    out.relativeErrorEstimate = static_cast<double>(s.relErr);
    out.usable = s.usable;
  } else {
    if (rl == 0) {  // z^s at z = 0: use the power series' first term instead
      out.value = static_cast<double>(T->Cd * std::exp(T->psLog[0]));
      out.usable = true;
      return out;
    }
    out.value = static_cast<double>(phiMellinBarnes(*T, rl));
    out.relativeErrorEstimate = 1e-15;  // verified against the series and references in the tests
    out.usable = true;
  }
  return out;
}

double Phi(int d, double alpha, double r) { return PhiWithMethod(d, alpha, r, PhiMethod::Automatic).value; }

double fundamentalSolution(int d, double alpha, double r_abs, double t) {
  validate("fundamentalSolution", d, alpha);
  validateNonNegative("fundamentalSolution", "|x|", r_abs);
  validatePositive("fundamentalSolution", "t", t);
  const double tau = std::pow(t, 1.0 / alpha);  // t^(1/alpha): the similarity length
  return std::pow(tau, -d) * Phi(d, alpha, r_abs / tau);
}

double case2Source(int d, double r) { return std::pow(2.0 * M_PI, -0.5 * d) * std::exp(-0.5 * r * r); }

double R_alpha(double alpha) {
  if (!(alpha > 1 && alpha <= 2))
    throw std::invalid_argument("R_alpha: alpha = " + formatNumber(alpha) +
                                " is outside (1, 2] (the first moment diverges for alpha <= 1)");
  return static_cast<double>(2 * std::tgamma(1 - 1 / ld(alpha)) / kPi);
}

double PhiBallMass(int d, double alpha, double R) {
  validate("PhiBallMass", d, alpha);
  validateNonNegative("PhiBallMass", "R", R);
  return static_cast<double>(ballMass(*tables(d, alpha), R).inside);
}

double fundamentalSolutionBoxIntegral(int d, double alpha, double t, double halfwidth) {
  validate("fundamentalSolutionBoxIntegral", d, alpha);
  validatePositive("fundamentalSolutionBoxIntegral", "t", t);
  validatePositive("fundamentalSolutionBoxIntegral", "halfwidth", halfwidth);
  const auto T = tables(d, alpha);
  // In similarity variables the box is [-A, A]^d, A = a / t^(1/alpha).
  const ld A = ld(halfwidth) / std::pow(ld(t), 1 / ld(alpha));
  if (d == 1) return static_cast<double>(ballMass(*T, A).inside);
  // Radial integration from the centre: int_box Phi = sum over the 2d faces of
  // int_face Psi(rho_max) dOmega, Psi = ball mass / omega_d.  Written as 1 - (mass outside the
  // ball through that direction) so that values near 1 keep their relative accuracy.  On the
  // face x_1 = A with u = A v:  dOmega = dv.. / (1 + |v|^2)^(d/2), rho_max = A sqrt(1 + |v|^2).
  const GaussRule& gl = gaussLegendre01();
  const std::size_t n = gl.x.size();
  ld outside = 0;
  if (d == 2) {
    // 4 faces x 2 halves: (8 / 2pi) int_0^1 out(A sqrt(1+v^2)) / (1+v^2) dv
    for (std::size_t i = 0; i < n; ++i) {
      const ld q = 1 + gl.x[i] * gl.x[i];
      outside += gl.w[i] * ballMass(*T, A * std::sqrt(q)).outside / q;
    }
    outside *= 4 / kPi;
  } else {
    // 6 faces x 4 quarters: (24 / 4pi) int_0^1 int_0^1 out(A sqrt(q)) / q^(3/2), q = 1+v^2+w^2
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = 0; j < n; ++j) {
        const ld q = 1 + gl.x[i] * gl.x[i] + gl.x[j] * gl.x[j];
        outside += gl.w[i] * gl.w[j] * ballMass(*T, A * std::sqrt(q)).outside / (q * std::sqrt(q));
      }
    outside *= 6 / kPi;
  }
  return static_cast<double>(1 - outside);
}

}  // namespace frach2
