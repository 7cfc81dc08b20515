// FracH2_Hyperpower.hpp -- an H^2 approximate inverse by hyperpower iterations (paper §3.5).
//
//   H2Matrix<Device> hyperpowerInverse(const H2Matrix<Device>& K, double scale,
//                                      const HyperpowerParams&, HyperpowerStats* = nullptr);
//
// returns X ~ At^{-1} for the SPD matrix At = scale * K + sigma * I (the matrix a Krylov
// solver sees: for the fractional operator A = h^d K, CG runs on -A, so scale = -h^d; the
// sign is handled here, not by a wrapper).  X is an H^2 matrix on K's cluster and block
// trees, symmetric (V = U, pairs stored once), in the CLUSTER order of K (apply() takes the
// input order, as K's does).
//
// ITERATION (order v; v = 2 is Newton-Schulz):
//   X_0 = I / lambda,   lambda >= lambda_max(At) (power iteration, times 1.02 for safety;
//                       the paper's ||At||_inf is a cruder bound of the same quantity),
//   X_{p+1} = X_p q_p(At X_p),   q_p of degree v - 1,
// START ("Start"): "Scaled identity" is the X_0 above.  "Block Jacobi" runs the same
// iteration on B = D^{-1/2} At D^{-1/2} instead, D = diag(D_t) the diagonal blocks of At on the
// leaves (scale K_tt + sigma I; an eigenvalue <= 0 is an error naming the leaf), from
// X'_0 = I / lambda_max(B), and returns X = D^{-1/2} X' D^{-1/2} (exact in the H^2 format: the
// leaf bases and dense blocks are multiplied by the block-diagonal D_t^{-1/2}, nothing else
// changes).  At X = D^{1/2} (B X') D^{-1/2} has the spectrum of B X', and every residual, tolerance
// and estimate below is that of B and X' (||B X' - I||_2 is ||At X - I|| in the norm of D^{-1}:
// in the Euclidean norm At X - I is not symmetric and its norm is up to sqrt(cond D) larger).
// B is better conditioned than At, so fewer of the first iterations only rescale (the
// residual stays ~1 - lambda_min(B X'_0) until the smallest eigenvalue has grown to ~1).
// with the residual polynomial r_p(mu) = 1 - mu q_p(mu) (R_{p+1} = r_p(At X_p) in exact
// arithmetic) one of
//   Hyperpower (the paper's, the default):  r_p(mu) = (1 - mu)^v,  q_p = I + R_p + ... + R_p^{v-1};
//   Chebyshev:   r_p(mu) = T_v((b + a - 2 mu)/(b - a)) / T_v((b + a)/(b - a)),
//                the degree-v polynomial with r(0) = 1 smallest on [a, b].
// Chebyshev: At X_p is similar to the SPD X_p^{1/2} At X_p^{1/2}, so its spectrum lies
// in an interval [a, b] that is known: [sigma / lambda, 1] for X_0 (sigma bounds the
// spectrum of At = -A + sigma I from below), then [1 - r, 1 + r] with r the larger of the
// previous bound and the measured ||At X_p - I||_2 (x 1.05).  On [a, b] with a << b the
// hyperpower residual is (1 - a)^v, Chebyshev's ~ 2 exp(-2 v sqrt(a / b)): the first
// iterations of the paper's method only rescale, these shrink the condition number by ~v^2
// each.  Same cost per iteration (v - 1 products with At and v with X_p per sampled column,
// by the Chebyshev semi-iteration's three-term recurrence instead of Horner).  Every iterate
// is a polynomial in At, hence symmetric.  Its dense residual equals the predicted bound
// (core_hyperpower checks it).  But why it is not the default: on the ill-conditioned Case 2
// operator its second iterate needs several times Hyperpower's rank at the top coupling level
// (benchmarks/inverse.md) -- the oscillation of r_p over the spectrum is long-range structure
// in space -- the sampling hits its batch limit and the iteration diverges.  Hyperpower's iterates are smooth (monotone) functions of At, hence data-sparse.
// X_{p+1} is built from products by sampleH2 (adaptive bases found from Gaussian sketches,
// FracH2_H2Sampling.hpp) to iterate_eps and recompressed to iterate_eps (the last one to
// final_eps).  Fixed bases (those of K) do not carry the inverse: they leave the dense
// inverse's error at a floor whatever their rank (benchmarks/inverse.md), and the iteration
// then stalls.
// STOP when the power-iteration estimate of ||At X_p - I||_2 is below `tolerance`, after
// max_iterations, or when it stalls (the previous estimate below 0.9, the new one neither 10%
// below it nor within 2x of what exact products give, prev^v: the floor that iterate_eps
// sets; HyperpowerStats::stalled; the best iterate is returned).  ERRORS: an At that is not positive definite (a negative Rayleigh quotient
// of At or of lambda I - At, which is what a negative sigma or a wrong sign of scale gives)
// and a diverging iteration (the estimate above 1.5, or growing twice in a row above 1:
// the sampled iterates are too inaccurate) stop the iteration: with "On divergence" = "Best
// iterate" (default) the earlier iterate with the smallest estimate is returned if that is
// < 1 (then At X is similar to an SPD matrix with spectrum in [1 - r, 1 + r]: a valid
// preconditioner), with a warning; otherwise, or with "Error", std::runtime_error naming
// sigma and the tolerances.
// GRADED TOLERANCES: lambda ||X_p|| <= kappa_p = min(v_1 ... v_p, lambda / sigma) (X_0 = I / lambda;
// X_p is the hyperpower sum of v_1 ... v_p terms, each <= 1 / lambda; and ||At^{-1}|| <= 1 / sigma;
// Block Jacobi: the same for B, whose inverse is <= lambda_max(D) / sigma),
// so a relative error eps in iterate p moves At X_p by <= eps kappa_p.  While the residual stays
// near 1 (exact products would leave prev^v > 1/2), such an error is squared away by the later
// iterations (R_{p+1} = R_p^v: an error c < 1 in R_p becomes c^v), so iterate p is built to
// min(loosest_iterate_eps, max(iterate_eps, 0.1 / kappa_p)): fewer sampled columns, smaller
// products for the next iteration.  Once the residual falls (prev^v <= 1/2), and for the last
// allowed iteration, every iterate is built to iterate_eps, which sets the final residual.
// The same residuals and CG iterations in less time (benchmarks/inverse.md).
// TIME TO SOLUTION (HyperpowerParams::solves = n >= 1): after an iterate with residual r < 1
// (not the last allowed), the next one is predicted to give r^v (exact products: optimistic, so
// the rule errs on the side of going on; v = Order) and to cost this one's seconds x its growth
// over the previous one (in [1, 2]; 1.5 after the first iteration); CG's iterations with an iterate of residual r are bounded by
// I(r) = sqrt((1 + r) / (1 - r)) / 2 ln(2 / cg_tolerance) (cond(At X) <= (1 + r) / (1 - r)).  The
// iteration stops when n (I(r) - I(r^v)) x cg_iteration_seconds, the CG time the next iterate
// would save, is below its cost: for one solve the first usable iterate, for many the full
// iteration.  It adds to Residual tolerance (which still stops it), not replaces it.
// FINAL RECOMPRESSION: every iterate is compressed to its tolerance; the returned one is then
// recompressed to final_eps and its residual estimated again.  If that pushes the estimate
// past max(0.1, 1.5 x the iterate's) (or to 1), the iterate is kept (a warning): the error a
// recompression adds to At X is ~ kappa(At) x final_eps, of order 1 for Table 4's operators
// at final_eps = 1e-5 (benchmarks/inverse.md): the recompression saves memory only where it
// keeps the preconditioner's quality.
#ifndef FRACH2_HYPERPOWER_HPP
#define FRACH2_HYPERPOWER_HPP

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstdio>
#include <iomanip>
#include <limits>
#include <memory>
#include <ostream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_H2Sampling.hpp"
#include "FracH2_H2Slice.hpp"
#include "FracH2_PartExchange.hpp"
#include "FracH2_HyperpowerStats.hpp"
#include "FracH2_LeafBlockScaling.hpp"

namespace frach2 {

namespace detail {

inline void checkHyperpowerParams(const HyperpowerParams& p) {
  auto bad = [](const std::string& what) { throw std::invalid_argument("Approximate inverse: " + what); };
  if (p.order < 2) bad("\"Order\" = " + std::to_string(p.order) + " must be >= 2 (2 = Newton-Schulz)");
  if (p.first_order != 0 && p.first_order < 2)
    bad("\"First order\" = " + std::to_string(p.first_order) + " must be 0 (= Order) or >= 2");
  if (!(p.sigma >= 0) || !std::isfinite(p.sigma))
    bad("\"Regularization\" = " + std::to_string(p.sigma) + " must be a finite number >= 0");
  if (p.max_iterations < 1) bad("\"Iterations\" = " + std::to_string(p.max_iterations) + " must be >= 1");
  if (!(p.tolerance >= 0 && p.tolerance < 1))
    bad("\"Residual tolerance\" = " + std::to_string(p.tolerance) + " must be in [0, 1) (0: run all iterations)");
  auto unit = [&](double v, const char* name) {
    if (!(v > 0 && v < 1)) {
      std::ostringstream os;
      os << "\"" << name << "\" = " << v << " must be in (0, 1)";
      bad(os.str());
    }
  };
  unit(p.iterate_eps, "Iterate tolerance");
  unit(p.loosest_iterate_eps, "Loosest iterate tolerance");
  unit(p.final_eps, "Final tolerance");
  if (p.block_size < 1) bad("\"Sample block size\" = " + std::to_string(p.block_size) + " must be >= 1");
  if (p.power_iterations < 2) bad("\"Power iterations\" = " + std::to_string(p.power_iterations) + " must be >= 2");
  if (p.solves < 0) bad("\"Time-to-solution solves\" = " + std::to_string(p.solves) + " must be >= 0 (0: off)");
  if (p.solves > 0) unit(p.cg_tolerance, "CG tolerance");
  if (!(p.cg_iteration_seconds >= 0) || !std::isfinite(p.cg_iteration_seconds))
    bad("\"CG iteration seconds\" must be a finite number >= 0 (0: measured)");
}

/// CG's iteration bound for cond <= (1 + r) / (1 - r) to the relative residual tol (TIME TO
/// SOLUTION; continuous, for differences).
inline double cgIterationsForResidual(double r, double tol) {
  if (!(r < 1)) return std::numeric_limits<double>::infinity();
  return 0.5 * std::sqrt((1 + r) / (1 - r)) * std::log(2.0 / tol);
}

/// The constants of the graded iterate tolerances (GRADED TOLERANCES above): eps_p = c / kappa_p
/// moves At X by <= c in norm; used while exact products would leave a residual above
/// kGradedResidual after the iteration (later iterations square that error away).
constexpr double kGradedTolerance = 0.1;
constexpr double kGradedResidual = 0.5;
/// The final recompression is accepted while the residual estimate stays below
/// max(this, 1.5 x the iterate's) (FINAL RECOMPRESSION above).
constexpr double kFinalResidualFloor = 0.1;

inline double hpClock() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace detail

template <class Device>
H2Matrix<Device> hyperpowerInverse(const H2Matrix<Device>& K, double scale, const HyperpowerParams& params,
                                   HyperpowerStats* stats = nullptr) {
  using namespace detail;
  using MV = typename H2Matrix<Device>::multivector_type;
  using CMV = typename H2Matrix<Device>::const_multivector_type;
  using exec = typename Device::execution_space;
  using i64 = std::int64_t;
  checkHyperpowerParams(params);
  if (K.numRows() == 0) throw std::invalid_argument("Approximate inverse: the operator is empty");
  if (!K.isSymmetric())
    throw std::invalid_argument("Approximate inverse: the operator's H2 matrix is not symmetric (hyperpower "
                                "iterations need a symmetric positive definite operator)");
  if (!(scale != 0) || !std::isfinite(scale))
    throw std::invalid_argument("Approximate inverse: the operator scale must be finite and nonzero");
  const double t_start = hpClock();
  const i64 N = K.numRows();
  // DISTRIBUTED: K is one part (K.share()); every part runs the same iterations, each on its
  // rows (full-length vectors in cluster order, the part's rows meaningful), products through
  // PartApply, dots summed over the parts in part order (so every part takes the same
  // decisions, bit for bit), the iterates sampled and compressed as parts (sampleH2,
  // compressPart).  The result is this part of the inverse.
  const bool part = !K.share().whole();
  PartExchange* ex = part ? params.exchange : nullptr;
  if (part && (!params.partition || !ex))
    throw std::invalid_argument("Approximate inverse: a part of a distributed operator needs its partition and exchange");
  const i64 rb = part ? K.share().point_begin : 0, re = part ? K.share().point_end : N;
  const PartApply<Device> KA(K, params.partition, ex);
  // a measured time agreed over the parts (the largest): params.agree, or the exchange
  auto agree = [&](double v) {
    if (params.agree) return params.agree(v);
    if (!part) return v;
    std::vector<double> a = {v};
    ex->maxAll(a);
    return a[0];
  };
  const double sigma = params.sigma;
  HyperpowerStats st;
  auto say = [&](const std::string& s) {
    if (params.log) *params.log << s << std::flush;
  };

  // At Z = scale K Z + sigma Z (cluster order).
  auto applyAt = [&](const CMV& Z, const MV& Y) {
    const int nv = static_cast<int>(Z.extent(1));
    if (!part) {
      K.applyClusterOrder(Z, Y, scale, 0.0);
      Kokkos::parallel_for(
          "frach2::hyperpower::shift", Kokkos::RangePolicy<exec>(0, N), KOKKOS_LAMBDA(const i64 i) {
            for (int v = 0; v < nv; ++v) Y(i, v) += sigma * Z(i, v);
          });
      return;
    }
    KA.apply(Z, Y);
    Kokkos::parallel_for(
        "frach2::hyperpower::scale_shift", Kokkos::RangePolicy<exec>(rb, re), KOKKOS_LAMBDA(const i64 i) {
          for (int v = 0; v < nv; ++v) Y(i, v) = scale * Y(i, v) + sigma * Z(i, v);
        });
  };
  auto dot = [&](const MV& a, const MV& b) {
    double r = 0;
    Kokkos::parallel_reduce(
        "frach2::hyperpower::dot", Kokkos::RangePolicy<exec>(rb, re),
        KOKKOS_LAMBDA(const i64 i, double& acc) { acc += a(i, 0) * b(i, 0); }, r);
    return part ? ex->sumAll(r) : r;
  };
  auto randomVector = [&](unsigned seed) {
    MV v("frach2::hyperpower::v", N, 1);
    auto h = Kokkos::create_mirror_view(v);
    std::mt19937_64 g(seed);
    std::normal_distribution<double> nd;
    for (i64 i = 0; i < N; ++i) h(i, 0) = nd(g);
    Kokkos::deep_copy(v, h);
    return v;
  };
  auto scaleTo = [&](const MV& v, double s) {
    Kokkos::parallel_for(
        "frach2::hyperpower::scale", Kokkos::RangePolicy<exec>(0, N), KOKKOS_LAMBDA(const i64 i) { v(i, 0) *= s; });
  };
  // Power iteration for the dominant eigenvalue of op (symmetric): Rayleigh quotient.
  auto powerIteration = [&](const std::function<void(const CMV&, const MV&)>& op, unsigned seed) {
    MV v = randomVector(seed), w("frach2::hyperpower::w", N, 1);
    scaleTo(v, 1.0 / std::sqrt(dot(v, v)));
    double rq = 0;
    for (int k = 0; k < params.power_iterations; ++k) {
      op(v, w);
      rq = dot(v, w);
      const double nw = std::sqrt(dot(w, w));
      if (!(nw > 0) || !std::isfinite(nw)) return std::make_pair(rq, nw);
      Kokkos::deep_copy(v, w);
      scaleTo(v, 1.0 / nw);
    }
    op(v, w);
    return std::make_pair(dot(v, w), std::sqrt(dot(w, w)));
  };

  // lambda_max(At), and positive definiteness: lambda_max(lambda I - At) < lambda (on At itself
  // whatever the start).
  const auto pmax = powerIteration(applyAt, params.seed);
  st.lambda_max = pmax.first;
  std::ostringstream sig;
  sig << "Regularization sigma = " << sigma;
  if (!(st.lambda_max > 0) || !std::isfinite(st.lambda_max)) {
    std::ostringstream os;
    os << "Approximate inverse: the operator is not positive definite (Rayleigh quotient " << st.lambda_max
       << " of scale*K + sigma I; " << sig.str() << ", scale = " << scale << ": a symmetric positive definite "
       << "operator is needed, -A for the fractional Laplacian)";
    throw std::runtime_error(os.str());
  }
  const double lam = 1.02 * std::max(st.lambda_max, pmax.second);
  {
    MV tmp("frach2::hyperpower::tmp", N, 1);
    const auto pm = powerIteration(
        [&](const CMV& Z, const MV& Y) {
          applyAt(Z, tmp);
          const double l = lam;
          Kokkos::parallel_for(
              "frach2::hyperpower::shifted", Kokkos::RangePolicy<exec>(0, N),
              KOKKOS_LAMBDA(const i64 i) { Y(i, 0) = l * Z(i, 0) - tmp(i, 0); });
        },
        params.seed + 1);
    st.lambda_min_bound = lam - pm.first;
    if (st.lambda_min_bound < -1e-8 * lam) {
      std::ostringstream os;
      os << "Approximate inverse: the operator is indefinite (an eigenvalue near " << st.lambda_min_bound
         << " < 0 against lambda_max " << st.lambda_max << "; " << sig.str()
         << "): raise sigma or use a more accurate operator (its compression error can make -A indefinite)";
      throw std::runtime_error(os.str());
    }
  }
  // START (see the top of the file).  Block Jacobi: per leaf t, D_t^{-1/2} from the
  // eigendecomposition of D_t = scale K_tt + sigma I (FracH2_LeafBlockScaling.hpp).
  const bool jacobi = params.start == InverseStart::BlockJacobi;
  std::unique_ptr<LeafBlockScaling<Device>> jac;
  double d_max = 1.0;  // lambda_max(D) (the scaled identity: D = I)
  std::ostringstream jac_info;
  if (jacobi) {
    jac = std::make_unique<LeafBlockScaling<Device>>(K, scale, sigma, "Approximate inverse: Start = \"Block Jacobi\"",
                                                     params.partition, ex);
    d_max = jac->lambdaMax();
    jac_info << std::setprecision(4) << "block Jacobi B = D^{-1/2} At D^{-1/2} (" << jac->numBlocks()
             << " leaf blocks, eigenvalues in [" << jac->lambdaMin() << ", " << d_max << "]), ";
  }
  // The operator the iteration inverts: At, or B = D^{-1/2} At D^{-1/2} (Block Jacobi).
  MV jt1, jt2;
  auto applyOp = [&](const CMV& Z, const MV& Y) {
    if (!jacobi) return applyAt(Z, Y);
    const int nv = static_cast<int>(Z.extent(1));
    if (static_cast<int>(jt1.extent(1)) < nv) {
      jt1 = MV("frach2::hyperpower::jt1", N, nv);
      jt2 = MV("frach2::hyperpower::jt2", N, nv);
    }
    auto t1 = Kokkos::subview(jt1, Kokkos::ALL(), std::make_pair(0, nv));
    auto t2 = Kokkos::subview(jt2, Kokkos::ALL(), std::make_pair(0, nv));
    jac->apply(Z, t1);
    applyAt(t1, t2);
    jac->apply(t2, Y);
  };
  double op_lam = lam;  // >= lambda_max of the iterated operator; X_0 = I / op_lam
  if (jacobi) {
    const auto pj = powerIteration(applyOp, params.seed + 3);
    if (!(pj.first > 0) || !std::isfinite(pj.first))
      throw std::runtime_error("Approximate inverse: Start = \"Block Jacobi\": D^{-1/2} At D^{-1/2} is not positive "
                               "definite (" + sig.str() + ")");
    op_lam = 1.02 * std::max(pj.first, pj.second);
  }
  // A lower bound of its spectrum: lambda_min(At) >= sigma; lambda_min(B) >= lambda_min(At) / lambda_max(D).
  // Without sigma, the Rayleigh-quotient estimate of lambda_min (an upper bound: a smaller one
  // only slows the Chebyshev iteration down).
  const double op_low = (sigma > 0 ? sigma : std::max(st.lambda_min_bound, 1e-12 * lam)) / d_max;
  st.x0_scale = 1.0 / op_lam;
  {
    std::ostringstream os;
    os << std::setprecision(4) << "approximate inverse: lambda_max(At) ~ " << st.lambda_max << ", lambda_min >~ "
       << std::max(0.0, st.lambda_min_bound) << ", " << jac_info.str()
       << (jacobi ? "X'_0 = I / " : "X_0 = I / ") << op_lam << ", "
       << (params.polynomial == InversePolynomial::Chebyshev ? "Chebyshev" : "hyperpower") << " order "
       << params.order;
    if (params.first_order > 0 && params.first_order != params.order) os << " (first " << params.first_order << ")";
    os << ", "
       << sig.str() << "\n";
    say(os.str());
  }

  H2Matrix<Device> X;       // current iterate (empty: X_0 = x0_scale I)
  bool haveX = false;
  std::unique_ptr<PartApply<Device>> XA;  // X's apply (a part: with its exchanges)
  auto setX = [&](H2Matrix<Device> M) {
    X = std::move(M);
    haveX = true;
    XA = std::make_unique<PartApply<Device>>(X, params.partition, ex);  // (collective)
  };
  const double x0 = st.x0_scale;
  const int bs = params.block_size;
  MV T1("frach2::hyperpower::T1", N, bs), T2("frach2::hyperpower::T2", N, bs), W("frach2::hyperpower::W", N, bs);
  auto applyX = [&](const CMV& Z, const MV& Y) {
    if (haveX) {
      XA->apply(Z, Y);
    } else {
      const int nv = static_cast<int>(Z.extent(1));
      Kokkos::parallel_for(
          "frach2::hyperpower::x0", Kokkos::RangePolicy<exec>(0, N), KOKKOS_LAMBDA(const i64 i) {
            for (int v = 0; v < nv; ++v) Y(i, v) = x0 * Z(i, v);
          });
    }
  };
  int v_cur = params.order;             // degree of the current iteration's residual polynomial
  double cheb_a = 0, cheb_b = 0;        // Chebyshev: the interval of the current iteration
  const bool chebyshev = params.polynomial == InversePolynomial::Chebyshev;
  double prev = 1.0;  // the last residual estimate (X_0: ~1)
  // The Chebyshev recurrence's two extra blocks (d, z): allocated only when it runs.
  MV T3v, T4v;
  if (chebyshev) {
    T3v = MV("frach2::hyperpower::T3", N, bs);
    T4v = MV("frach2::hyperpower::T4", N, bs);
  }
  // Hyperpower: Y = X_p sum_{i<v} R_p^i Omega by Horner.
  auto hornerPolynomial = [&](const CMV& Om, const MV& Y) {
    const int nv = static_cast<int>(Om.extent(1));
    auto t1 = Kokkos::subview(T1, Kokkos::ALL(), std::make_pair(0, nv));
    auto t2 = Kokkos::subview(T2, Kokkos::ALL(), std::make_pair(0, nv));
    auto w = Kokkos::subview(W, Kokkos::ALL(), std::make_pair(0, nv));
    Kokkos::deep_copy(w, Om);
    for (int i = 1; i < v_cur; ++i) {
      applyX(w, t1);
      applyOp(t1, t2);
      Kokkos::parallel_for(
          "frach2::hyperpower::horner", Kokkos::RangePolicy<exec>(0, N), KOKKOS_LAMBDA(const i64 r) {
            for (int v = 0; v < nv; ++v) w(r, v) = Om(r, v) + w(r, v) - t2(r, v);
          });
    }
    applyX(w, Y);
  };
  // Chebyshev: Y = X_p z, z = q(B) Omega after v steps of the Chebyshev semi-iteration for
  // B z = Omega, B = At X_p, on [a, b] (Saad, Iterative Methods for Sparse Linear Systems,
  // Alg. 12.1): z_0 = 0, r_0 = Omega, d_0 = r_0 / theta; z_{k+1} = z_k + d_k,
  // r_{k+1} = r_k - B d_k, rho_{k+1} = 1 / (2 s1 - rho_k), d_{k+1} = rho_{k+1} rho_k d_k +
  // (2 rho_{k+1} / delta) r_{k+1}, theta = (b + a)/2, delta = (b - a)/2, s1 = theta/delta.
  auto chebyshevPolynomial = [&](const CMV& Om, const MV& Y) {
    const int nv = static_cast<int>(Om.extent(1));
    auto t1 = Kokkos::subview(T1, Kokkos::ALL(), std::make_pair(0, nv));
    auto t2 = Kokkos::subview(T2, Kokkos::ALL(), std::make_pair(0, nv));
    auto r = Kokkos::subview(W, Kokkos::ALL(), std::make_pair(0, nv));
    auto d = Kokkos::subview(T3v, Kokkos::ALL(), std::make_pair(0, nv));
    auto z = Kokkos::subview(T4v, Kokkos::ALL(), std::make_pair(0, nv));
    const double theta = 0.5 * (cheb_b + cheb_a), delta = 0.5 * (cheb_b - cheb_a), s1 = theta / delta;
    double rho = 1.0 / s1;
    Kokkos::parallel_for(
        "frach2::chebyshev::start", Kokkos::RangePolicy<exec>(0, N), KOKKOS_LAMBDA(const i64 i) {
          for (int v = 0; v < nv; ++v) {
            r(i, v) = Om(i, v);
            d(i, v) = Om(i, v) / theta;
            z(i, v) = d(i, v);  // z_1
          }
        });
    for (int k = 1; k < v_cur; ++k) {
      applyX(d, t1);
      applyOp(t1, t2);
      const double rho1 = 1.0 / (2.0 * s1 - rho);
      const double c1 = rho1 * rho, c2 = 2.0 * rho1 / delta;
      Kokkos::parallel_for(
          "frach2::chebyshev::step", Kokkos::RangePolicy<exec>(0, N), KOKKOS_LAMBDA(const i64 i) {
            for (int v = 0; v < nv; ++v) {
              r(i, v) -= t2(i, v);
              d(i, v) = c1 * d(i, v) + c2 * r(i, v);
              z(i, v) += d(i, v);  // z_{k+1}
            }
          });
      rho = rho1;
    }
    applyX(z, Y);
  };
  auto polynomial = [&](const CMV& Om, const MV& Y) {
    if (chebyshev)
      chebyshevPolynomial(Om, Y);
    else
      hornerPolynomial(Om, Y);
  };
  // max |r(mu)| on [a, b] of the Chebyshev residual polynomial of degree v: 1 / T_v(s1).
  auto chebyshevBound = [](int v, double a, double b) {
    const double s1 = (b + a) / (b - a);
    const double x = v * std::acosh(s1);
    return x > 700 ? 0.0 : 1.0 / std::cosh(x);
  };
  // ||At X - I||_2 estimate: power iteration on E^T E, E = I - At X, E^T = I - X At (X and At
  // symmetric).  (On E itself it underestimates once the residual is at the level of the
  // iterate's compression error: E is then not symmetric.)
  auto residualEstimate = [&]() {
    MV t("frach2::hyperpower::t", N, 1), u("frach2::hyperpower::u", N, 1);
    auto EtE = [&](const CMV& Z, const MV& Y) {
      applyX(Z, t);
      applyOp(t, u);  // u = At X z
      Kokkos::parallel_for(
          "frach2::hyperpower::residual", Kokkos::RangePolicy<exec>(0, N),
          KOKKOS_LAMBDA(const i64 i) { u(i, 0) = Z(i, 0) - u(i, 0); });  // u = E z
      applyOp(u, t);
      applyX(t, Y);  // Y = X At E z
      Kokkos::parallel_for(
          "frach2::hyperpower::residual_t", Kokkos::RangePolicy<exec>(0, N),
          KOKKOS_LAMBDA(const i64 i) { Y(i, 0) = u(i, 0) - Y(i, 0); });  // Y = E^T E z
    };
    const auto r = powerIteration(EtE, params.seed + 7);
    return std::sqrt(std::max(0.0, r.first));
  };

  SamplingParams sp;
  sp.block_size = bs;
  sp.symmetric = true;
  sp.seed = params.seed + 11;
  sp.partition = params.partition;
  sp.exchange = ex;
  int grew = 0;
  H2Matrix<Device> best;  // the iterate with the smallest residual estimate so far
  double best_residual = std::numeric_limits<double>::infinity();
  int best_iteration = 0;
  double best_eps = params.iterate_eps;
  // Chebyshev, first interval: the spectrum of At X_0 = At / lambda lies in
  // [lambda_min(At), lambda_max(At)] / lambda, lambda_min(At) >= sigma (-A is SPD) and
  // lambda_max(At) <= lambda / 1.02: [sigma / lambda, 1].  Without sigma, the Rayleigh-quotient
  // estimate of lambda_min (an upper bound: a smaller one only slows the iteration down).
  // Block Jacobi: the same for B (op_low above).
  cheb_a = op_low / op_lam;
  cheb_b = 1.0;
  // GRADED TOLERANCES (see the top of the file).
  double degree = 1;  // v_1 ... v_p: the exact-product bound of lambda ||X_p||
  for (int p = 0; p < params.max_iterations; ++p) {
    HyperpowerIterationInfo it;
    it.iteration = p + 1;
    v_cur = (p == 0 && params.first_order > 0) ? params.first_order : params.order;
    // LAST ORDER: with a Residual tolerance, an iteration whose exact-product residual prev^v
    // would land far below it gets the lowest order v that still lands below half of it (an
    // iteration of order v costs v - 1 products with At and v with X_p per sampled column, and
    // a full-order last iteration overshoots the tolerance by far: benchmarks/NOTES.md).  If the
    // estimate then misses the tolerance, the next iteration runs.
    if (!chebyshev && params.tolerance > 0 && p > 0 && prev < 1)
      for (int v = 2; v < v_cur; ++v)
        if (std::pow(prev, v) <= 0.5 * params.tolerance) {
          v_cur = v;
          break;
        }
    it.order = v_cur;
    degree *= v_cur;
    it.eps = params.iterate_eps;
    // (Hyperpower only: the bound of ||X_p|| is the hyperpower sum's; Chebyshev iterates
    // oscillate and did worse with loose early iterates.)
    if (!chebyshev && p + 1 < params.max_iterations && std::pow(prev, v_cur) > kGradedResidual) {
      const double kappa = sigma > 0 ? std::min(degree, op_lam / op_low) : degree;
      it.eps = std::max(params.iterate_eps, std::min(params.loosest_iterate_eps, kGradedTolerance / kappa));
    }
    if (chebyshev) {
      it.interval_low = cheb_a;
      it.interval_high = cheb_b;
      it.predicted = chebyshevBound(v_cur, cheb_a, cheb_b);
    } else {
      // (1 - mu)^v on [a, 1]: a from the previous residual (X_0: sigma / lambda as above)
      it.predicted = std::pow(1.0 - std::min(1.0, cheb_a), v_cur);
    }
    const double ti = hpClock();
    SamplingStats ss;
    sp.eps = it.eps;
    H2Matrix<Device> Xs = sampleH2<Device>(K.clusterTreePtr(), K.blockTreePtr(), polynomial, sp, &ss);
    it.sampling_seconds = ss.t_products + ss.t_other;
    it.sampling_error = ss.estimated_error;
    it.product_columns = ss.product_columns;
    const double tc = hpClock();
    CompressionParams cp;
    cp.eps = it.eps;
    setX(compressPart(Xs, cp, params.partition, ex));
    it.compress_seconds = hpClock() - tc;
    it.residual = residualEstimate();
    it.seconds = hpClock() - ti;
    it.bytes = X.memoryStats().totalBytes();
    it.max_rank_per_level = X.structure().max_rank_per_level;
    st.iterations.push_back(it);
    {
      std::ostringstream os;
      os << std::setprecision(3) << "approximate inverse: iteration " << it.iteration << " (order " << v_cur
         << "): ||At X - I||_2 ~ " << it.residual << " (exact products: " << it.predicted << "), " << std::fixed << std::setprecision(1) << it.seconds << " s (products "
         << ss.t_products << " s, " << it.product_columns << " columns; compression " << it.compress_seconds
         << " s), " << it.bytes / 1e6 << " MB" << std::defaultfloat << std::setprecision(2)
         << ", built to " << it.eps << ", sampled-iterate error ~ " << it.sampling_error << "\n";
      if (!ss.capped_levels.empty()) {
        os << "approximate inverse: warning: iteration " << it.iteration << ": the sampling of level(s)";
        for (int l : ss.capped_levels) os << " " << l;
        os << " stopped at its batch limit with ranks still growing (the iterate is not compressible to "
           << "Iterate tolerance there";
        if (chebyshev) os << "; Polynomial = Chebyshev makes oscillating, high-rank iterates: try Hyperpower";
        os << ")\n";
      }
      // FRACH2_DEBUG_SAMPLING set in the environment (diagnosis, README "Environment
      // variables"): per-level batches and ranks of the sampled iterate
      if (std::getenv("FRACH2_DEBUG_SAMPLING")) {
        os << "   batches/level:";
        for (int b : ss.batches_per_level) os << " " << b;
        os << "; max rank/level:";
        for (int b : ss.max_rank_per_level) os << " " << b;
        os << "; dense columns " << ss.dense_columns << "\n";
      }
      say(os.str());
    }
    if (!std::isfinite(it.residual) || it.residual > 1.5 || (it.residual > 1.0 && it.residual > prev && ++grew >= 2)) {
      std::ostringstream os;
      os << std::setprecision(3) << "the hyperpower iteration diverges (||At X - I||_2 ~ " << it.residual
         << " after iteration " << it.iteration << "; " << sig.str() << ", Iterate tolerance = "
         << params.iterate_eps << "): raise sigma or tighten the tolerances";
      if (params.error_on_divergence || !(best_residual < 1.0))
        throw std::runtime_error("Approximate inverse: " + os.str());
      os << "; returning iterate " << best_iteration << " (||At X - I||_2 ~ " << best_residual << ")";
      say("approximate inverse: warning: " + os.str() + "\n");
      setX(best);
      st.diverged = true;
      break;
    }
    if (it.residual < best_residual) {
      best = X;
      best_residual = it.residual;
      best_iteration = it.iteration;
      best_eps = it.eps;
    }
    if (it.residual <= prev) grew = 0;
    // Stalled at the iterates' accuracy floor (the residual is in the regime where exact
    // products would take it to prev^v, yet it barely moves): further iterations cost time and
    // change nothing (benchmarks/inverse.md, order 4 x 10 at N = 6,561).  The
    // second bound keeps a low order (Newton-Schulz near 0.9: 0.89 -> 0.79) from stopping early.
    if (prev < 0.9 && it.residual > std::max(0.9 * prev, 2.0 * std::pow(prev, v_cur))) {
      st.stalled = true;
      std::ostringstream os;
      os << std::setprecision(3) << "approximate inverse: stalled at ||At X - I||_2 ~ " << it.residual
         << " (the accuracy floor of Iterate tolerance = " << params.iterate_eps << "); stopping with iterate "
         << best_iteration << " (" << best_residual << ")\n";
      say(os.str());
      break;
    }
    prev = it.residual;
    {
      // The next interval: the spectrum of At X_{p+1} lies in [1 - r, 1 + r], r = ||At X - I||_2
      // (the measured estimate, from below, or the exact-product bound, whichever is larger).
      const double r = 1.05 * std::max(it.residual, it.predicted);
      const double a_next = r < 1 ? 1 - r : 0.5 * (1 - std::min(it.predicted, 1.0));
      cheb_a = std::max(a_next, cheb_a);
      cheb_b = 1 + r;
    }
    if (params.tolerance > 0 && it.residual < params.tolerance) {
      st.converged = true;
      break;
    }
    // TIME TO SOLUTION (see the top of the file).  With `agree` (several ranks running these
    // iterations), each timing and the decision itself are agreed on every iteration, whatever
    // this rank's residual: the collective calls are the same on every rank.
    if (params.solves > 0 && p + 1 < params.max_iterations) {
      double tcg = params.cg_iteration_seconds;
      if (!(tcg > 0)) {
        MV x1("frach2::hyperpower::x1", N, 1), y1("frach2::hyperpower::y1", N, 1);
        Kokkos::deep_copy(x1, 1.0);
        double best_t = std::numeric_limits<double>::infinity();
        for (int k = 0; k < 3; ++k) {
          const double t0 = hpClock();
          applyX(x1, y1);
          Kokkos::fence();
          best_t = std::min(best_t, hpClock() - t0);
        }
        tcg = 2.0 * best_t;
      }
      // the next iteration's cost: this one's x its growth over the previous one, in [1, 2]
      // (after the first, with no growth to go by: 1.5)
      const double growth =
          p > 0 ? std::clamp(it.seconds / std::max(1e-9, st.iterations[p - 1].seconds), 1.0, 2.0) : 1.5;
      double cost = it.seconds * growth;
      cost = agree(cost);
      tcg = agree(tcg);
      const double i_now = cgIterationsForResidual(it.residual, params.cg_tolerance);
      const double i_next = cgIterationsForResidual(std::pow(it.residual, params.order), params.cg_tolerance);
      const double saved = params.solves * (i_now - i_next) * tcg;
      bool stop = it.residual < 1 && saved < cost;  // (r >= 1: not a usable preconditioner yet)
      stop = agree(stop ? 1.0 : 0.0) > 0.5;
      if (it.residual < 1) st.iterations.back().cg_iterations = i_now;
      if (stop) {
        st.stopped_for_time = true;
        std::ostringstream os;
        os << std::setprecision(3) << "approximate inverse: stopping for time to solution: iteration "
           << it.iteration + 1 << " would cost ~" << cost << " s and save ~" << saved << " s of CG over "
           << params.solves << " solve(s) (" << i_now << " -> " << i_next << " iterations x " << tcg * 1e3
           << " ms)\n";
        say(os.str());
        break;
      }
    }
  }
  // The returned iterate: the one with the smallest residual estimate (the last, unless the
  // iteration diverged or stalled above an earlier one), recompressed to final_eps unless
  // that spoils it (see FINAL RECOMPRESSION above).
  if (!st.diverged && best_iteration > 0 && best_iteration < static_cast<int>(st.iterations.size()))
    setX(best);
  st.returned_iteration = best_iteration > 0 ? best_iteration : static_cast<int>(st.iterations.size());
  st.final_residual = best_iteration > 0 ? best_residual : st.iterations.back().residual;
  best = H2Matrix<Device>();  // (its memory: X shares it, or it is no longer needed)
  if (params.final_eps > best_eps) {
    const double tf = hpClock();
    CompressionParams fp;
    fp.eps = params.final_eps;
    H2Matrix<Device> kept = X;
    setX(compressPart(kept, fp, params.partition, ex));
    const double r = residualEstimate();
    st.iterations.back().compress_seconds += hpClock() - tf;
    if (std::isfinite(r) && r < 1.0 && r <= std::max(kFinalResidualFloor, 1.5 * st.final_residual)) {
      st.final_residual = r;
    } else {
      std::ostringstream os;
      os << std::setprecision(3) << "approximate inverse: warning: the recompression to Final tolerance = "
         << params.final_eps << " gives ||At X - I||_2 ~ " << r << " (before: " << st.final_residual
         << "); keeping the iterate at its tolerance " << best_eps
         << " (the error a recompression adds is ~ cond(At) x its tolerance)\n";
      say(os.str());
      setX(kept);
      st.final_tolerance_rejected = true;
    }
  }
  // Block Jacobi: X = D^{-1/2} X' D^{-1/2}, exactly in X's H^2 format.
  if (jacobi) jac->scaleInPlace(X);
  {
    std::ostringstream os;
    os << std::setprecision(3) << "approximate inverse: done, ||At X - I||_2 ~ " << st.final_residual << " ("
       << st.iterations.size() << " iterations, " << std::fixed << std::setprecision(1) << hpClock() - t_start
       << " s, " << X.memoryStats().totalBytes() / 1e6 << " MB)\n";
    say(os.str());
  }
  st.memory = X.memoryStats();
  st.total_seconds = hpClock() - t_start;
  if (stats) *stats = st;
  return X;
}

}  // namespace frach2

#endif
