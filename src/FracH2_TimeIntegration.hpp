// Time integration of u' = A u - q for frach2's transient problems: the spectral radius (power
// iteration, or the Fourier-symbol bound on grids), the step choice (stability and accuracy),
// and the explicit Euler, RK4 and RKC steps on Tpetra vectors.  Internal to the application
// (included by FracH2_Problems.cpp only).
#pragma once

#include "FracH2_Discretization.hpp"
#include "FracH2_TpetraTypes.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_MultiVector.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace frach2 {
namespace app {

using MV = multivector_type;

template <class F>
void fillLocal(MV& v, F f) {
  auto view = v.getLocalViewHost(Tpetra::Access::OverwriteAll);
  const auto& map = *v.getMap();
  for (std::size_t i = 0; i < map.getNodeNumElements(); ++i)
    view(i, 0) = f(map.getGlobalElement(static_cast<LocalOrdinal>(i)));
}


/// Largest |eigenvalue| of A by power iteration (A is similar to a symmetric matrix).
inline double spectralRadius(const operator_type& A, int iterations) {
  MV v(A.getDomainMap(), 1), w(A.getDomainMap(), 1);
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> u(0.5, 1.5);
  // The same pseudo-random vector on any number of ranks: draw by global index.
  fillLocal(v, [&](GlobalOrdinal g) {
    std::mt19937_64 r(12345 + 7919 * static_cast<std::uint64_t>(g));
    return u(r) * ((g % 2) ? 1.0 : -1.0);
  });
  double lambda = 0;
  Teuchos::Array<double> nrm(1);
  for (int it = 0; it < iterations; ++it) {
    v.norm2(nrm());
    v.scale(1.0 / nrm[0]);
    A.apply(v, w);
    w.norm2(nrm());
    lambda = nrm[0];
    v.update(1.0, w, 0.0);  // (Tpetra's assignment is shallow: no std::swap)
  }
  return lambda;
}

/// Safety factor on the power-iteration estimate of rho(A) for non-grid particle sets.
constexpr double kSpectralRadiusMargin = 1.1;

/// The transient accuracy rule's cap: where rho(A) T is small the operator is compressed to
/// this (the paper's tolerance; Table 3's L1 errors move by < 0.2 % at Nx = 321).
constexpr double kTransientToleranceCap = 1e-6;

/// The Fourier-symbol estimate of rho(A) on a uniform grid (ARCHITECTURE.md §5).
inline double uniformGridRadius(double alpha, double s) {
  return std::pow(2 * alpha, alpha / 2) * std::exp(-alpha / 2) * std::pow(s, -alpha);
}

struct TimeStepChoice {
  double dt = 0;
  long long steps = 0;
  double limit = 0;
  double rho = 0;
  int stages = 0;  ///< RKC: stages per step (chosen for stability); RK4: 4, Euler: 1
};

/// RKC's default step (Case 1/Time step not given): RKC is second order in time, and at this step
/// its difference from RK4 is far below the L1 error down to Nx = 1,281 at alpha = 1.9
/// (benchmarks/paper/README.md).
constexpr double kRkcTimeStepCap = 0.005;
/// The most RKC stages per step: rho(A) dt up to ~6.5e5.  (More would be a step far too long
/// for accuracy, and the stage recurrence's rounding grows with s.)
constexpr int kRkcMaxStages = 1000;

/// The second-order Runge-Kutta-Chebyshev method with damping eps = 2/13 (Sommeijer,
/// Shampine & Verwer, J. Comput. Appl. Math. 88 (1998) 315-326, eqs. (2.1)-(2.6)): s stages,
/// one product with A each, stable on [-beta(s), 0] with beta(s) ~ 0.65 s^2.  Why: Case 1's
/// explicit step is bound by rho(A) ~ h^-alpha (RK4's step count at alpha = 1.9 and
/// Nx = 1,281: benchmarks/paper/README.md); the solution is smooth in time, so an
/// accuracy-bound step with s ~ sqrt(dt rho / 0.65) stages costs far fewer products.
struct RkcCoefficients {
  static constexpr double kDamping = 2.0 / 13.0;
  int s = 0;
  double w0 = 0, w1 = 0;
  // stage j = 1..s (index j; entries 0 unused): Y_j = (1 - mu - nu) Y_0 + mu Y_{j-1} + nu Y_{j-2}
  //                                                  + mut dt F(Y_{j-1}) + gamt dt F(Y_0)
  std::vector<double> mu, nu, mut, gamt;

  explicit RkcCoefficients(int stages) : s(stages), mu(s + 1), nu(s + 1), mut(s + 1), gamt(s + 1) {
    if (s < 2) throw std::invalid_argument("RKC needs at least 2 stages");
    w0 = 1 + kDamping / (static_cast<double>(s) * s);
    // Chebyshev T_j(w0) and its first two derivatives, j = 0..s.
    std::vector<double> T(s + 1), dT(s + 1), ddT(s + 1);
    T[0] = 1, dT[0] = 0, ddT[0] = 0, T[1] = w0, dT[1] = 1, ddT[1] = 0;
    for (int j = 2; j <= s; ++j) {
      T[j] = 2 * w0 * T[j - 1] - T[j - 2];
      dT[j] = 2 * T[j - 1] + 2 * w0 * dT[j - 1] - dT[j - 2];
      ddT[j] = 4 * dT[j - 1] + 2 * w0 * ddT[j - 1] - ddT[j - 2];
    }
    w1 = dT[s] / ddT[s];
    std::vector<double> b(s + 1);
    for (int j = 2; j <= s; ++j) b[j] = ddT[j] / (dT[j] * dT[j]);
    b[0] = b[1] = b[2];
    auto a = [&](int j) { return 1 - b[j] * T[j]; };
    mut[1] = b[1] * w1;
    for (int j = 2; j <= s; ++j) {
      mu[j] = 2 * b[j] * w0 / b[j - 1];
      nu[j] = -b[j] / b[j - 2];
      mut[j] = 2 * b[j] * w1 / b[j - 1];
      gamt[j] = -a(j - 1) * mut[j];
    }
    beta = (w0 + 1) * ddT[s] / dT[s];
  }
  double beta = 0;  ///< the real stability boundary: stable for dt * rho(A) <= beta

  /// The fewest stages (>= 2) stable for dt * rho <= 0.9 beta(s); 0 if more than kRkcMaxStages.
  static int stagesFor(double dtRho) {
    if (!(dtRho <= 0.9 * 0.6 * kRkcMaxStages * kRkcMaxStages)) return 0;  // beta(s) > 0.6 s^2 (s >= 2)
    // beta(s) < (2/3) s^2: start just below the answer
    int s = std::max(2, static_cast<int>(std::sqrt(dtRho / (0.9 * 2.0 / 3.0))) - 1);
    while (s <= kRkcMaxStages && RkcCoefficients(s).beta * 0.9 < dtRho) ++s;
    return s <= kRkcMaxStages ? s : 0;
  }
};

/// The number of steps of a given dt over `duration`; an error if dt does not divide it.
inline long long wholeSteps(const std::string& where, double givenDt, double duration) {
  const auto steps = static_cast<long long>(std::llround(duration / givenDt));
  if (steps < 1 || std::abs(steps * givenDt - duration) > 1e-9 * duration) {
    std::ostringstream msg;
    msg << where << "/Time step = " << givenDt << " does not divide the interval " << duration
        << " into whole steps";
    throw std::invalid_argument(msg.str());
  }
  return steps;
}

inline TimeStepChoice chooseTimeStep(const std::string& where, const std::string& integrator, double duration,
                              bool given, double givenDt, double cap, const operator_type& A,
                              const Discretization& disc) {
  TimeStepChoice c;
  // Power iteration approaches rho(A) from below; a time step just above the true limit
  // must not pass.  Grids: the Fourier-symbol value is an upper bound.  Other sets (Disk,
  // File): a 10 % margin over 40 iterations (on a disk they come well within it).
  c.rho = spectralRadius(A, 40);
  if (disc.particleKind == "Grid")
    c.rho = std::max(c.rho, uniformGridRadius(disc.alpha, disc.s));
  else
    c.rho *= kSpectralRadiusMargin;
  if (integrator == "RKC") {
    // Stable for any dt with enough stages: dt is the accuracy cap (or the given step).
    c.steps = given ? wholeSteps(where, givenDt, duration) : static_cast<long long>(std::ceil(duration / cap - 1e-12));
    c.dt = duration / c.steps;
    c.stages = RkcCoefficients::stagesFor(c.dt * c.rho);
    if (c.stages == 0) {
      std::ostringstream msg;
      msg << where << "/Time step = " << c.dt << " needs more than " << kRkcMaxStages
          << " RKC stages (rho(A) dt = " << c.rho * c.dt << "): expected dt <= "
          << 0.9 * 0.6 * kRkcMaxStages * kRkcMaxStages / c.rho;
      throw std::invalid_argument(msg.str());
    }
    c.limit = 0.9 * RkcCoefficients(c.stages).beta / c.rho;
    return c;
  }
  const double factor = integrator == "RK4" ? 2.78 : 2.0;
  c.stages = integrator == "RK4" ? 4 : 1;
  c.limit = factor / c.rho;
  if (given) {
    if (givenDt > c.limit) {
      std::ostringstream msg;
      msg << where << "/Time step = " << givenDt << " is unstable for " << integrator
          << ": expected dt < " << factor << "/rho(A) = " << c.limit << " (rho(A) = " << c.rho << ")";
      throw std::invalid_argument(msg.str());
    }
    c.dt = givenDt;
    c.steps = wholeSteps(where, givenDt, duration);
  } else {
    const double target = std::min(cap, 0.9 * c.limit);
    c.steps = static_cast<long long>(std::ceil(duration / target - 1e-12));
    c.dt = duration / c.steps;
  }
  return c;
}

/// One step of u' = A u - q (q may be null) by explicit Euler, RK4 or RKC (s stages).
class Integrator {
 public:
  Integrator(const operator_type& A, const MV* q, const std::string& method, int stages = 0)
      : A_(A), q_(q), rk4_(method == "RK4"),
        k1_(A.getDomainMap(), 1), k2_(A.getDomainMap(), 1), k3_(A.getDomainMap(), 1),
        k4_(A.getDomainMap(), 1), tmp_(A.getDomainMap(), 1) {
    if (method == "RKC") rkc_ = std::make_unique<RkcCoefficients>(stages);
  }

  void step(MV& u, double dt) {
    if (rkc_) {
      rkcStep(u, dt);
      return;
    }
    if (!rk4_) {
      rhs(u, k1_);
      u.update(dt, k1_, 1.0);
      return;
    }
    rhs(u, k1_);
    tmp_.update(1.0, u, 0.5 * dt, k1_, 0.0);
    rhs(tmp_, k2_);
    tmp_.update(1.0, u, 0.5 * dt, k2_, 0.0);
    rhs(tmp_, k3_);
    tmp_.update(1.0, u, dt, k3_, 0.0);
    rhs(tmp_, k4_);
    u.update(dt / 6, k1_, dt / 3, k2_, 1.0);
    u.update(dt / 3, k3_, dt / 6, k4_, 1.0);
  }

 private:
  // Y_0 = u; F_0 = F(u) in k1_; the stages rotate through tmp_, k3_, k4_ (Y_{j-1}, Y_{j-2}, Y_j).
  void rkcStep(MV& u, double dt) {
    const RkcCoefficients& c = *rkc_;
    MV* prev2 = &k3_;  // Y_{j-2}
    MV* prev1 = &tmp_; // Y_{j-1}
    MV* next = &k4_;   // Y_j
    rhs(u, k1_);
    prev2->update(1.0, u, 0.0);
    prev1->update(1.0, u, c.mut[1] * dt, k1_, 0.0);
    for (int j = 2; j <= c.s; ++j) {
      rhs(*prev1, k2_);
      next->update(1 - c.mu[j] - c.nu[j], u, c.mu[j], *prev1, 0.0);
      next->update(c.nu[j], *prev2, c.mut[j] * dt, k2_, 1.0);
      next->update(c.gamt[j] * dt, k1_, 1.0);
      std::swap(prev2, prev1);  // Y_{j-1} becomes Y_{j-2} ...
      std::swap(prev1, next);   // ... and Y_j becomes Y_{j-1}
    }
    u.update(1.0, *prev1, 0.0);
  }

  void rhs(const MV& u, MV& out) {
    A_.apply(u, out);
    if (q_) out.update(-1.0, *q_, 1.0);
  }
  const operator_type& A_;
  const MV* q_;
  bool rk4_;
  MV k1_, k2_, k3_, k4_, tmp_;
  std::unique_ptr<RkcCoefficients> rkc_;
};

}  // namespace app
}  // namespace frach2
