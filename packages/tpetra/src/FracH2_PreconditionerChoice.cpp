// "Preconditioner = Automatic" (FracH2_PreconditionerChoice.hpp: the model and its constants).
#include "FracH2_PreconditionerChoice.hpp"

#include "FracH2_H2Sampling.hpp"

#include <Eigen/Dense>
#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_MultiVector.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace frach2 {

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

/// The same pseudo-random entries for a global index on any number of ranks (splitmix64 of
/// the seed, the index and the column: cheap, unlike seeding a generator per entry).
void fillRandom(multivector_type& X, unsigned seed) {
  const auto map = X.getMap();
  for (std::size_t j = 0; j < X.getNumVectors(); ++j) {
    auto d = X.getDataNonConst(j);
    for (std::size_t i = 0; i < X.getLocalLength(); ++i) {
      std::uint64_t z = (static_cast<std::uint64_t>(map->getGlobalElement(static_cast<LocalOrdinal>(i))) * 64 + j) ^
                        (static_cast<std::uint64_t>(seed) << 40);
      z += 0x9e3779b97f4a7c15ULL;
      z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
      z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
      z ^= z >> 31;
      d[i] = 2.0 * static_cast<double>(z >> 11) / 9007199254740992.0 - 1.0;
    }
  }
}

/// Best of `reps` timings of f (seconds).
template <class F>
double bestTime(int reps, F&& f) {
  double best = std::numeric_limits<double>::infinity();
  for (int k = 0; k < reps; ++k) {
    const double t0 = now();
    f();
    best = std::min(best, now() - t0);
  }
  return best;
}

double maxOverRanks(const Teuchos::Comm<int>& comm, double v) {
  double r = v;
  Teuchos::reduceAll(comm, Teuchos::REDUCE_MAX, 1, &v, &r);
  return r;
}

int cgIterationBound(double kappa, double tol) {
  const double its = std::ceil(0.5 * std::sqrt(std::max(1.0, kappa)) * std::log(2.0 / tol));
  return std::isfinite(its) ? static_cast<int>(std::min(its, 1e9)) : 1000000000;  // (kappa ~ inf: r rounded to 1)
}

/// CG's iterations to `tol` for a spectrum with a few large outliers: the Ritz values (ascending)
/// of a short Lanczos run resolve the extreme eigenvalues first (a converged one recurs as a
/// "ghost" copy: merged here), and CG removes an isolated eigenvalue in about one iteration, so the
/// count is the outliers (from the top, groups of values within kOutlierGroup of the group's
/// largest whose smallest is more than kOutlierGap x the next lower value: one iteration per
/// distinct value) plus the CG bound on the rest, [ritz(0), the largest value left].  A circulant
/// preconditioner leaves such a spectrum (a bulk of eigenvalues and a few large outliers from
/// the grid's boundary), where the bound on the whole interval counts far too many
/// (benchmarks/circulant.md, "Automatic with the circulant").
int cgIterationsAboveOutliers(const Eigen::VectorXd& ritz, double tol) {
  constexpr double kOutlierGroup = 1.3, kOutlierGap = 1.5;
  std::vector<double> d;
  for (int k = 0; k < ritz.size(); ++k)
    if (d.empty() || std::fabs(ritz(k) - d.back()) > 1e-6 * std::fabs(ritz(k))) d.push_back(ritz(k));
  int top = static_cast<int>(d.size()) - 1, outliers = 0;
  for (;;) {
    int low = top;  // the group: d[low .. top]
    while (low > 0 && d[low - 1] * kOutlierGroup >= d[top]) --low;
    if (low < 2 || !(d[low] > kOutlierGap * d[low - 1])) break;
    outliers += top - low + 1;
    top = low - 1;
  }
  return outliers + cgIterationBound(d[top] / d[0], tol);
}

}  // namespace

void considerSkeletonFactorization(PreconditionerChoice& c, const Teuchos::Comm<int>& comm, double operatorBuildSeconds,
                                   std::int64_t numPoints, double cgTolerance) {
  if (!std::isfinite(operatorBuildSeconds) || numPoints < 1 || !(cgTolerance > 0 && cgTolerance < 1))
    throw std::invalid_argument("considerSkeletonFactorization: expected a finite build time, numPoints >= 1 and a "
                                "CG tolerance in (0, 1)");
  const double build = maxOverRanks(comm, operatorBuildSeconds);
  if (!(build > 0)) {
    c.reason += "; skeleton factorization left out (the operator's build time is not known)";
    return;
  }
  const int ranks = comm.getSize();
  const double growth = static_cast<double>(numPoints) / kSkeletonReferencePoints;
  c.skeleton_considered = true;
  c.skeleton_construction_seconds =
      (kSkeletonConstructionRatio * std::pow(growth, kSkeletonConstructionExponent) + (ranks > 1 ? 1.0 : 0.0)) *
      build * ranks;
  c.skeleton_iterations = static_cast<int>(std::ceil(kSkeletonIterations * std::pow(growth, kSkeletonIterationsExponent) *
                                                     std::log(2.0 / cgTolerance) / std::log(2.0 / 1e-10)));
  c.skeleton_iteration_seconds = kSkeletonIterationRatio * ranks * c.bj_iteration_seconds;
  const double best = c.choice == "Circulant"             ? c.circulantTotal()
                      : c.choice == "Approximate inverse" ? c.inverseTotal()
                                                          : c.blockJacobiTotal();
  std::ostringstream os;
  os << "skeleton factorization " << c.skeletonTotal() << " s (construction ~" << c.skeleton_construction_seconds
     << " s from the operator's build" << (ranks > 1 ? ", the whole matrix again on every rank" : "") << ", "
     << c.skeleton_iterations << " CG iterations x " << c.skeleton_iteration_seconds * 1e3 << " ms)";
  if (c.skeletonTotal() < best) {
    c.reason = os.str() + " against " + c.choice + "'s " + std::to_string(best) + " s; " + c.reason;
    c.choice = "Skeleton factorization";
  } else {
    c.reason += "; " + os.str();
  }
}

PreconditionerChoice choosePreconditioner(const Teuchos::RCP<const operator_type>& negA,
                                          const Teuchos::RCP<const operator_type>& blockJacobi,
                                          double bjSetupSeconds, const Teuchos::RCP<const operator_type>& h2Operator,
                                          const H2Matrix<HostDevice>& h2Matrix,
                                          const Teuchos::ParameterList& inverseParams, int numberOfSolves,
                                          double cgTolerance, double sourceSeconds, int probe,
                                          const Teuchos::RCP<const operator_type>& circulant) {
  const std::string who = "Preconditioner = Automatic: ";
  if (numberOfSolves < 1)
    throw std::invalid_argument(who + "\"Number of solves\" = " + std::to_string(numberOfSolves) +
                                " must be >= 1 (the solves with one matrix the choice is made for)");
  if (!(cgTolerance > 0 && cgTolerance < 1))
    throw std::invalid_argument(who + "the CG solves' tolerance (\"Convergence tolerance\", frach2: Case 2 "
                                "steady/Belos/Convergence Tolerance) = " + std::to_string(cgTolerance) +
                                " must lie in (0, 1)");
  if (inverseParams.get<std::string>("Start") != "Block Jacobi" ||
      inverseParams.get<std::string>("Polynomial") != "Hyperpower")
    throw std::invalid_argument(who + "cannot judge an approximate inverse with Start = \"" +
                                inverseParams.get<std::string>("Start") + "\" and Polynomial = \"" +
                                inverseParams.get<std::string>("Polynomial") +
                                "\": its model describes Start = \"Block Jacobi\", Polynomial = \"Hyperpower\" "
                                "(the defaults); name the Preconditioner instead");
  if (negA.is_null() || blockJacobi.is_null() || h2Operator.is_null())
    throw std::invalid_argument(who + "null operator");
  if (probe < 4) throw std::invalid_argument(who + "probe iterations must be >= 4");
  const auto comm = negA->getRangeMap()->getComm();
  const double t_begin = now();
  PreconditionerChoice c;
  c.number_of_solves = numberOfSolves;
  c.source_seconds = maxOverRanks(*comm, sourceSeconds);
  c.bj_setup_seconds = maxOverRanks(*comm, bjSetupSeconds);
  const int v = inverseParams.get<int>("Order");
  const double rtol = inverseParams.get<double>("Residual tolerance");

  // 1. The probes: CG preconditioned by M on a random right-hand side (the Lanczos process of
  //    M^{-1}(-A)), timed: seconds per iteration and kappa from the Ritz values.  Block Jacobi's
  //    and the circulant's run side by side, one iteration each in turn, so that Block Jacobi's can
  //    stop as soon as it cannot win (below).
  const auto map = negA->getRangeMap();
  struct ProbeLane {
    const operator_type* M = nullptr;
    std::string name;
    Teuchos::RCP<multivector_type> r, z, p, q;
    std::vector<double> alphas, betas;
    double rz = 0, seconds = 0;
    bool running = false;
  };
  auto startLane = [&](ProbeLane& L, const operator_type& M, const std::string& name) {
    L.M = &M;
    L.name = name;
    L.r = Teuchos::rcp(new multivector_type(map, 1));
    L.z = Teuchos::rcp(new multivector_type(map, 1));
    L.p = Teuchos::rcp(new multivector_type(map, 1));
    L.q = Teuchos::rcp(new multivector_type(map, 1));
    fillRandom(*L.r, 12345);
    comm->barrier();
    const double t0 = now();
    M.apply(*L.r, *L.z);
    L.p->assign(*L.z);
    Teuchos::Array<double> d(1);
    L.r->dot(*L.z, d());
    L.rz = d[0];
    L.seconds += now() - t0;
    L.running = true;
  };
  // One CG iteration of the lane; false once it has converged to rounding (its Ritz values so far
  // are all there is).  std::runtime_error where M^{-1}(-A) is found not positive definite.
  auto stepLane = [&](ProbeLane& L) {
    const double t0 = now();
    Teuchos::Array<double> d1(1), d2(1);
    negA->apply(*L.p, *L.q);
    L.p->dot(*L.q, d2());
    if (!(d2[0] > 0) || !(L.rz > 0))
      throw std::runtime_error(who + "cannot judge this problem: -A preconditioned by " + L.name +
                               " is not positive definite (CG curvature p.(-A)p = " + std::to_string(d2[0]) +
                               ", r.z = " + std::to_string(L.rz) + " at probe iteration " +
                               std::to_string(L.alphas.size() + 1) + "); preconditioned CG does not apply");
    const double a = L.rz / d2[0];
    L.r->update(-a, *L.q, 1.0);
    L.M->apply(*L.r, *L.z);
    L.r->dot(*L.z, d1());
    if (d1[0] < 0 || !std::isfinite(d1[0]))
      throw std::runtime_error(who + "cannot judge this problem: " + L.name + " is not positive definite (r.z = " +
                               std::to_string(d1[0]) + " at probe iteration " + std::to_string(L.alphas.size() + 1) +
                               "); preconditioned CG does not apply");
    const double b = d1[0] / L.rz;
    L.p->update(1.0, *L.z, b);
    L.rz = d1[0];
    L.alphas.push_back(a);
    L.betas.push_back(b);
    L.seconds += now() - t0;
    if (L.rz == 0 || static_cast<int>(L.alphas.size()) >= probe) L.running = false;
  };
  // The lane's Ritz values (ascending), from the CG coefficients' Lanczos tridiagonal:
  // T_kk = 1/a_k + b_{k-1}/a_{k-1}, T_{k,k+1} = sqrt(b_k)/a_k.  (The same on every rank: the
  // coefficients are global dot products.)
  auto ritzOf = [&](const ProbeLane& L) {
    const int m = static_cast<int>(L.alphas.size());
    Eigen::MatrixXd T = Eigen::MatrixXd::Zero(m, m);
    for (int k = 0; k < m; ++k) {
      T(k, k) = 1.0 / L.alphas[k] + (k > 0 ? L.betas[k - 1] / L.alphas[k - 1] : 0.0);
      if (k + 1 < m) T(k, k + 1) = T(k + 1, k) = std::sqrt(L.betas[k]) / L.alphas[k];
    }
    const Eigen::VectorXd ritz = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(T, Eigen::EigenvaluesOnly).eigenvalues();
    if (!(ritz(0) > 0))
      throw std::runtime_error(who + "cannot judge this problem: a Ritz value " + std::to_string(ritz(0)) +
                               " <= 0 of -A preconditioned by " + L.name + " (not positive definite)");
    return ritz;
  };
  auto perIterationSeconds = [&](const ProbeLane& L) {
    return maxOverRanks(*comm, L.seconds / std::max<std::size_t>(1, L.alphas.size()));
  };
  auto bjIterationsAt = [&](double kappa) {
    return static_cast<int>(std::ceil(kBlockJacobiIterationFactor * cgIterationBound(kappa, cgTolerance)));
  };
  auto circulantIterationsAt = [&](const Eigen::VectorXd& ritz) {
    return static_cast<int>(std::ceil(kCirculantIterationFactor * cgIterationsAboveOutliers(ritz, cgTolerance)));
  };

  // The inverse's sampled columns per iteration (from the block tree alone).
  // (the part's block tree may be a rank's rows only: the largest over the ranks)
  c.dense_columns =
      static_cast<std::int64_t>(maxOverRanks(*comm, static_cast<double>(denseSamplingColumns(h2Matrix))));
  {  // the coupling pass samples every level with coupling blocks: its share grows with their number
    const BlockTree& B = h2Matrix.blockTree();
    int levels = 0;
    for (int l = 0; l < h2Matrix.clusterTree().numLevels(); ++l) levels += B.couplingCol(l).empty() ? 0 : 1;
    c.coupling_levels = static_cast<int>(maxOverRanks(*comm, static_cast<double>(levels)));
    c.columns_per_iteration = static_cast<std::int64_t>(
        std::llround(c.dense_columns * (1.0 + kColumnsPerDenseColumnPerLevel * c.coupling_levels)));
  }
  // The inverse's model for given kappa, seconds per product column and per CG iteration: per
  // iterate p its residual from the recursion, its construction so far, CG's iterations with it;
  // the inverse is built to the p with the smallest total for numberOfSolves solves, as the
  // library's TIME TO SOLUTION rule (which Automatic turns on) stops it, or to Residual tolerance.
  // Its total only grows with each input (a larger kappa: a worse residual at every p).
  struct InverseModelInputs {
    double kappa = 0, columnSeconds = 0, iterationSeconds = 0;
  };
  struct InverseModel {
    double total = std::numeric_limits<double>::infinity(), residual = 0, perIteration = 0;
    int iterations = 0, cgIterations = 0;
    std::vector<double> buildAt, itsAt;  // per candidate iterate
  };
  const int maxIt = inverseParams.get<int>("Iterations");
  auto inverseModel = [&](const InverseModelInputs& in) {
    InverseModel m;
    m.perIteration =
        static_cast<double>(c.columns_per_iteration) * (2 * v - 1) * kProductCost * in.columnSeconds / kProductShare;
    double mu = 1.0 / std::max(1.0, in.kappa);
    for (int p = 1; p <= maxIt; ++p) {
      // the first kExtraIterations only rescale (benchmarks/inverse.md), then mu <- 1 - (1 - mu)^v
      if (p > kExtraIterations) mu = 1.0 - std::pow(1.0 - mu, v);
      const double r = 1.0 - mu;
      const int its = cgIterationBound((1.0 + r) / (1.0 - r), cgTolerance);
      // (the rescaling iterates are no better than Block Jacobi: not candidates)
      if (p <= kExtraIterations && p < maxIt) continue;
      m.buildAt.push_back(p * m.perIteration);
      m.itsAt.push_back(its);
      const double total = p * m.perIteration + static_cast<double>(numberOfSolves) * its * in.iterationSeconds;
      if (total < m.total) {
        m.total = total;
        m.iterations = p;
        m.cgIterations = its;
        m.residual = r;
      }
      if (rtol > 0 && r < rtol) break;
    }
    return m;
  };

  // The H2 operator's one-vector apply: the inverse's lower bound during the probes needs it.
  const auto hmap = h2Operator->getDomainMap();
  multivector_type h1(hmap, 1), g1(h2Operator->getRangeMap(), 1);
  fillRandom(h1, 8);
  const double t_h2 = maxOverRanks(*comm, bestTime(3, [&] { h2Operator->apply(h1, g1); }));
  const int P = comm->getSize();
  // How createApproximateInverse would build it on P ranks: distributed where the tree splits
  // into P parts at or above its top coupling level (the slowest rank then does the largest
  // part's share of the products: t_h2 x the split's imbalance, t_h2 being the balanced
  // operator's apply), else whole on every rank (the whole product's work on each: t_h2 x P).
  double inverseWork = P;
  if (P > 1 && h2Matrix.isSymmetric() && splitsAtOrAboveTopCoupling(h2Matrix.clusterTree(), h2Matrix.blockTree(), P))
    inverseWork =
        partitionTree(h2Matrix.clusterTree(), h2Matrix.blockTree(), P, PartitionRule::AtOrAboveTopCoupling).imbalance();
  const double columnSecondsLowerBound = t_h2 / kManyVectorSpeedupBound * inverseWork;

  ProbeLane bjLane, cLane;
  startLane(bjLane, *blockJacobi, "Block Jacobi");
  if (!circulant.is_null()) {
    // (the circulant is built from the grid alone, deterministically: every rank has one or none;
    // a probe that finds it indefinite leaves it out, named in the reason)
    try {
      startLane(cLane, *circulant, "the circulant");
    } catch (const std::runtime_error& e) {
      c.circulant_note = e.what();
    }
  }
  std::vector<int> circulantPredictions;  // per iteration of its probe
  while (bjLane.running || cLane.running) {
    if (bjLane.running) stepLane(bjLane);
    if (cLane.running) {
      try {
        stepLane(cLane);
      } catch (const std::runtime_error& e) {
        c.circulant_note = e.what();
        cLane = ProbeLane();
      }
    }
    // Block Jacobi's probe stops once it cannot win: its kappa estimate only grows with the
    // iterations (the extreme Ritz values move outwards), so its predicted total so far is a lower
    // bound of the full probe's; where that bound, and the inverse's (at this kappa, with the
    // many-vector products at their fastest, kManyVectorSpeedupBound), are kDecisiveMargin x the
    // circulant's predicted total, the rest of its probe would change nothing.
    // The circulant's probe stops once the comparison is decided (Block Jacobi's stopped) and its
    // own prediction has settled: the last kSettledWindow predictions within kSettledSpread of each
    // other, after at least kMinimumCirculantProbe iterations (its outlier count flips now and then
    // while a Ritz value moves between groups: benchmarks/circulant.md, "early stop").
    if (cLane.running) {
      try {
        circulantPredictions.push_back(circulantIterationsAt(ritzOf(cLane)));
      } catch (const std::runtime_error&) {
        circulantPredictions.push_back(-1);
      }
      const int n = static_cast<int>(circulantPredictions.size());
      if (!bjLane.running && c.bj_probe_stopped && static_cast<int>(cLane.alphas.size()) >= kMinimumCirculantProbe &&
          n >= kSettledWindow) {
        const auto first = circulantPredictions.end() - kSettledWindow;
        const int lo = *std::min_element(first, circulantPredictions.end());
        const int hi = *std::max_element(first, circulantPredictions.end());
        if (lo > 0 && hi <= kSettledSpread * lo) {
          cLane.running = false;
          c.circulant_probe_stopped = true;
        }
      }
    }
    const int k = static_cast<int>(bjLane.alphas.size());
    if (bjLane.running && !cLane.alphas.empty() && k >= kMinimumProbe) {
      const double kappa = [&] {
        const Eigen::VectorXd ritz = ritzOf(bjLane);
        return ritz(ritz.size() - 1) / ritz(0);
      }();
      double circulantSoFar = std::numeric_limits<double>::infinity();
      try {  // (an indefinite circulant is left out after the probes, with the reason)
        circulantSoFar = static_cast<double>(numberOfSolves) * circulantIterationsAt(ritzOf(cLane));
      } catch (const std::runtime_error&) {
      }
      circulantSoFar *= perIterationSeconds(cLane);
      const double bjSoFar = static_cast<double>(numberOfSolves) * bjIterationsAt(kappa) * perIterationSeconds(bjLane);
      InverseModelInputs in;
      in.kappa = kappa;
      in.columnSeconds = columnSecondsLowerBound;
      in.iterationSeconds = kInverseApplyRatio * t_h2;  // (t_X without Block Jacobi's CG work: lower)
      if (bjSoFar > kDecisiveMargin * circulantSoFar &&
          inverseModel(in).total > kDecisiveMargin * circulantSoFar) {
        bjLane.running = false;
        c.bj_probe_stopped = true;
      }
    }
  }
  c.bj_probe_iterations = static_cast<int>(bjLane.alphas.size());
  c.circulant_probe_iterations = static_cast<int>(cLane.alphas.size());
  {
    const Eigen::VectorXd ritz = ritzOf(bjLane);
    c.bj_iteration_seconds = perIterationSeconds(bjLane);
    c.condition_estimate = maxOverRanks(*comm, ritz(ritz.size() - 1) / ritz(0));
  }
  if (!cLane.alphas.empty()) {
    try {
      const Eigen::VectorXd ritz = ritzOf(cLane);
      c.circulant_considered = true;
      c.circulant_iteration_seconds = perIterationSeconds(cLane);
      c.circulant_condition_estimate = maxOverRanks(*comm, ritz(ritz.size() - 1) / ritz(0));
      c.circulant_iterations =
          static_cast<int>(maxOverRanks(*comm, static_cast<double>(circulantIterationsAt(ritz))));
    } catch (const std::runtime_error& e) {
      c.circulant_note = e.what();
    }
  }
  c.bj_iterations = bjIterationsAt(c.condition_estimate);

  // 2. Applies: Block Jacobi's (one vector), and the H2 operator's 64-column product (the
  //    inverse's sampling runs 64 columns per product), measured only where the inverse could
  //    win: with the products at their fastest its total must be below the cheaper of the others.
  multivector_type x1(map, 1), y1(map, 1);
  fillRandom(x1, 7);
  const double t_bj1 = maxOverRanks(*comm, bestTime(3, [&] { blockJacobi->apply(x1, y1); }));
  const bool inverseMayWin =
      inverseModel({c.condition_estimate, columnSecondsLowerBound,
                    std::max(0.0, c.bj_iteration_seconds - t_bj1) + kInverseApplyRatio * t_h2})
          .total < std::min(c.blockJacobiTotal(),
                            c.circulant_considered ? c.circulantTotal() : std::numeric_limits<double>::infinity());
  if (inverseMayWin) {
    multivector_type h64(hmap, 64), g64(h2Operator->getRangeMap(), 64);
    fillRandom(h64, 9);
    c.column_seconds = maxOverRanks(*comm, bestTime(2, [&] { h2Operator->apply(h64, g64); })) / 64.0 * inverseWork;
  } else {
    c.column_seconds = columnSecondsLowerBound;
    c.column_seconds_measured = false;
  }

  // 3. The inverse's construction and its CG, at the final kappa.
  c.inverse_iteration_seconds = std::max(0.0, c.bj_iteration_seconds - t_bj1) + kInverseApplyRatio * t_h2;
  const InverseModel im = inverseModel({c.condition_estimate, c.column_seconds, c.inverse_iteration_seconds});
  c.hyperpower_iterations = im.iterations;
  c.inverse_iterations = im.cgIterations;
  c.inverse_residual = im.residual;
  const std::vector<double>& buildAt = im.buildAt;
  const std::vector<double>& itsAt = im.itsAt;
  const double perIteration = im.perIteration;
  c.inverse_construction_seconds = c.hyperpower_iterations * perIteration;
  // The cheaper of Block Jacobi and the circulant per solve (neither has a construction to pay
  // back: both are set up by now), then the inverse against it.
  const bool circulantFirst = c.circulant_considered && c.circulantTotal() < c.blockJacobiTotal();
  const double perSolve = circulantFirst ? c.circulant_iterations * c.circulant_iteration_seconds
                                         : c.bj_iterations * c.bj_iteration_seconds;
  // Break-even: the fewest solves for which some iterate's total is below that one's.
  c.break_even_solves = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < buildAt.size(); ++k) {
    const double saving = perSolve - itsAt[k] * c.inverse_iteration_seconds;
    if (saving > 0)
      c.break_even_solves = std::min(c.break_even_solves, buildAt[k] / saving);
  }
  const double bestOther = circulantFirst ? c.circulantTotal() : c.blockJacobiTotal();
  c.choice = c.inverseTotal() < bestOther ? "Approximate inverse" : circulantFirst ? "Circulant" : "Block Jacobi";
  c.probe_seconds = maxOverRanks(*comm, now() - t_begin);
  std::ostringstream os;
  os << std::setprecision(3) << c.choice << " for " << numberOfSolves << (numberOfSolves == 1 ? " solve" : " solves")
     << ": predicted Block Jacobi " << (c.bj_probe_stopped ? ">= " : "") << c.blockJacobiTotal() << " s ("
     << c.bj_iterations << " CG iterations x " << c.bj_iteration_seconds * 1e3 << " ms, kappa ~ "
     << c.condition_estimate;
  if (c.bj_probe_stopped)
    os << "; its probe stopped after " << c.bj_probe_iterations << " iterations, where this lower bound was "
       << kDecisiveMargin << "x the circulant's";
  os << "), approximate inverse " << (c.column_seconds_measured ? "" : ">= ") << c.inverseTotal()
     << " s (construction " << c.inverse_construction_seconds << " s: " << c.hyperpower_iterations
     << " iterations to a residual ~" << c.inverse_residual << " x " << c.columns_per_iteration << " columns x "
     << (2 * v - 1) << " products x " << c.column_seconds * 1e3 << " ms"
     << (c.column_seconds_measured ? "" : " (not measured: the one-vector apply / " +
                                              std::to_string(static_cast<int>(kManyVectorSpeedupBound)) +
                                              ", faster than any many-vector product, loses already)")
     << "; " << c.inverse_iterations << " CG iterations x " << c.inverse_iteration_seconds * 1e3 << " ms";
  if (c.source_seconds > 0) os << "; its H2 operator built for this in " << c.source_seconds << " s";
  os << ")";
  if (c.circulant_considered)
    os << ", circulant " << c.circulantTotal() << " s (" << c.circulant_iterations << " CG iterations x "
       << c.circulant_iteration_seconds * 1e3 << " ms, kappa ~ " << c.circulant_condition_estimate
       << (c.circulant_probe_stopped ? "; its probe stopped after " + std::to_string(c.circulant_probe_iterations) +
                                           " iterations, the prediction settled"
                                     : std::string())
       << ")";
  else if (!c.circulant_note.empty())
    os << ", circulant left out (" << c.circulant_note << ")";
  os << "; the inverse's break-even against " << (circulantFirst ? "the circulant" : "Block Jacobi") << " after ";
  if (std::isfinite(c.break_even_solves))
    os << (c.column_seconds_measured ? "" : ">= ") << std::max(1.0, std::ceil(c.break_even_solves))
       << " solves";  // (with the fastest product the construction is a lower bound, so is this)
  else
    os << "no number of solves";
  c.reason = os.str();
  return c;
}

}  // namespace frach2
