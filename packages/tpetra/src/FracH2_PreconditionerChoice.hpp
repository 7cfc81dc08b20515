// FracH2_PreconditionerChoice.hpp -- "Preconditioner = Automatic": Block Jacobi, the circulant (on
// a uniform grid of equal volumes) or the approximate inverse, whichever is predicted to reach the
// answers of "Number of solves" CG solves with one matrix soonest.
//
//   PreconditionerChoice c = choosePreconditioner(negA, blockJacobi, bjSetupSeconds, h2Operator,
//                                                 h2Matrix, inverseParams, numberOfSolves, cgTolerance,
//                                                 sourceSeconds, probe, circulant);
//   c.choice   // "Block Jacobi", "Circulant" or "Approximate inverse"; c.reason says why, with the numbers
//
// THE MODEL (every input measured on this problem, on this machine, before either is used;
// its constants are measured ratios, benchmarks/inverse.md "Automatic"):
//   Block Jacobi, n solves:   n x I_BJ x t_BJ   (its setup, already done, in neither total)
//     t_BJ  seconds per CG iteration, measured: a probe of `probe` (30) CG iterations with Block
//           Jacobi on a random right-hand side (the operator, the preconditioner and CG's
//           vector work, as Belos does them).
//     I_BJ  iterations to the tolerance: the probe's CG coefficients are a Lanczos process, so
//           its tridiagonal's extreme eigenvalues (Ritz values) estimate cond(M^{-1}(-A)) = kappa;
//           I_BJ = ceil(sqrt(kappa)/2 ln(2/tol)) (the CG bound) x kBlockJacobiIterationFactor
//           (after a short probe the smallest Ritz value is too large, so kappa is
//           underestimated; the factor is the measured ratio).
//   Circulant, n solves (when one is given, i.e. the points are a uniform grid): n x I_C x t_C,
//     measured as Block Jacobi's, by the same probe with the circulant; I_C = kCirculantIterationFactor
//     x (its probe's outliers at the top of its Ritz values + the CG bound on the rest of its Ritz
//     interval): the circulant leaves a bulk of eigenvalues and a few large outliers, which CG
//     removes in about one iteration each, where the bound on the whole interval counts far too
//     many (benchmarks/circulant.md).  Its setup (an FFT) is in neither total.
//   Approximate inverse, n solves:   T_build + n x I_X x t_X
//     T_build = P x T_iter,  T_iter = S x (2v - 1) x kProductCost x t_col / kProductShare
//       t_col  seconds per column of a many-vector product with the H2 matrix the inverse's
//              products use (measured: one 64-column apply of h2Operator, the slowest rank's;
//              x the split's imbalance where the inverse is built distributed, x the number of
//              ranks where it is built whole on every rank: createApproximateInverse),
//       S      sampled columns per iteration: the dense pass's (colours of the near field x the
//              largest leaf, from the block tree) x (1 + kColumnsPerDenseColumnPerLevel x the
//              levels with coupling blocks: each is sampled with its own colours; measured ratio),
//       P      hyperpower iterations: per iterate p the residual r_p = 1 - mu_p from the scalar
//              recursion mu <- 1 - (1 - mu)^v of the smallest eigenvalue of B X', mu_0 = 1 / kappa
//              (the Block Jacobi start's B is conditioned like the probe's M^{-1}(-A)), the first
//              kExtraIterations only rescaling (measured); P is the p with the smallest total
//              p x T_iter + n x I(r_p) x t_X (the library's TIME TO SOLUTION rule, which Automatic
//              turns on, stops there), at most the p where r_p < "Residual tolerance",
//       2v - 1 products per column (v - 1 with the operator's copy at "Operator tolerance", v with
//              the iterate), kProductCost: their cost against 2v - 1 of the operator's own,
//       kProductShare   the products' share of a construction (a measured ratio).
//     I_X  = I(r_P) = ceil(sqrt((1 + r) / (1 - r))/2 ln(2/tol)) (CG's bound for cond(B X') <= (1+r)/(1-r)),
//     t_X  = t_BJ - (Block Jacobi's apply) + kInverseApplyRatio x (one apply of h2Operator).
//   EARLY STOPS (what the choice costs: two probes and a 64-column product, about one circulant solve
//   at Nx = 513 before these): the probes run side by side, one iteration each in turn; Block
//   Jacobi's kappa estimate only grows with its iterations (the extreme Ritz values move
//   outwards), so its prediction so far, and the inverse's at that kappa with its products at
//   their fastest (one-vector apply / kManyVectorSpeedupBound), are lower bounds; once both exceed
//   kDecisiveMargin x the circulant's prediction, Block Jacobi's probe stops (it cannot win) and
//   its numbers are reported as lower bounds; the circulant's then stops once its own prediction has
//   settled (kSettledWindow iterations within kSettledSpread).  The 64-column product is measured only where the
//   inverse, with that fastest product, would beat the cheaper of the other two.
//   Break-even: the number of solves from which the inverse's total is smaller than the cheaper
//   of the other two.  Both totals
//   count from the choice on: Block Jacobi is set up by then (the probe needs it) whichever is
//   chosen, so its setup is in neither (the inverse's construction includes its own start).  The plan is a prediction: the library's
//   TIME TO SOLUTION rule then decides from the measured iterations, so the iterate built can
//   differ from the one predicted (FracH2_Hyperpower.hpp).
// NOT JUDGED (std::invalid_argument naming the parameter): an inverse with Start = "Scaled
// identity" or Polynomial = "Chebyshev", whose first iterates the model does not describe.
// The choice is the smaller predicted total for numberOfSolves; on several ranks every input is
// the maximum over the ranks, so every rank makes the same choice.
//
// ERRORS (std::invalid_argument naming the input): numberOfSolves < 1, a cgTolerance outside
// (0, 1), null operators; std::runtime_error when the problem cannot be judged: the probe finds
// M^{-1}(-A) not positive definite (a non-positive CG curvature, r.z or Ritz value: CG, hence
// both predictions, would not apply).
#pragma once

#include "FracH2_H2Matrix.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_TpetraTypes.hpp"

#include <Teuchos_Comm.hpp>
#include <Teuchos_ParameterList.hpp>
#include <Teuchos_RCP.hpp>

#include <cstdint>
#include <string>

namespace frach2 {

struct PreconditionerChoice {
  std::string choice;          ///< "Block Jacobi", "Circulant", "Approximate inverse" or "Skeleton factorization"
  std::string reason;          ///< one line: the prediction that decided, with its numbers
  int number_of_solves = 1;
  double probe_seconds = 0;    ///< the measurements behind the prediction (probe CG, applies)
  // Block Jacobi
  double bj_setup_seconds = 0;       ///< measured (given)
  double bj_iteration_seconds = 0;   ///< measured: one CG iteration with Block Jacobi
  double condition_estimate = 0;     ///< kappa(M^{-1}(-A)) from the probe's Ritz values
  int bj_iterations = 0;             ///< predicted CG iterations per solve
  int bj_probe_iterations = 0;       ///< CG iterations its probe ran
  bool bj_probe_stopped = false;     ///< its probe stopped early: its predictions are lower bounds
  // Approximate inverse (predicted)
  double column_seconds = 0;         ///< measured: per column of a 64-column product
  bool column_seconds_measured = true;  ///< false: the lower bound (one-vector apply / kManyVectorSpeedupBound),
                                        ///< the inverse losing already with it; its predictions are then lower bounds
  std::int64_t dense_columns = 0;    ///< the dense sampling pass's columns (colours x leaf)
  int coupling_levels = 0;           ///< levels of the block tree with coupling blocks
  std::int64_t columns_per_iteration = 0;
  int hyperpower_iterations = 0;     ///< the iterate with the smallest predicted total
  double inverse_residual = 0;       ///< its predicted ||B X' - I||
  double inverse_construction_seconds = 0;
  double inverse_iteration_seconds = 0;
  int inverse_iterations = 0;
  double break_even_solves = 0;      ///< solves from which the inverse wins (inf: never; a lower bound
                                     ///< where !column_seconds_measured)
  double source_seconds = 0;         ///< building the H2 operator the inverse would use (a dense A's; else 0)
  /// The predicted seconds from the choice on (Block Jacobi is set up by then either way: its
  /// setup is in neither total; the inverse's construction includes its own Block Jacobi start).
  double blockJacobiTotal() const {
    return static_cast<double>(number_of_solves) * bj_iterations * bj_iteration_seconds;
  }
  // Circulant (on a uniform grid of equal volumes: measured like Block Jacobi, by its own probe)
  bool circulant_considered = false;       ///< a circulant was given and its probe found it positive definite
  std::string circulant_note;              ///< why a given circulant was left out ("" otherwise)
  double circulant_iteration_seconds = 0;  ///< measured: one CG iteration with the circulant
  double circulant_condition_estimate = 0; ///< kappa(C^{-1}(-A)) from its probe
  int circulant_iterations = 0;            ///< predicted CG iterations per solve
  int circulant_probe_iterations = 0;      ///< CG iterations its probe ran
  bool circulant_probe_stopped = false;    ///< its probe stopped early (decided, its prediction settled)
  double circulantTotal() const {
    return static_cast<double>(number_of_solves) * circulant_iterations * circulant_iteration_seconds;
  }
  double inverseTotal() const {
    return inverse_construction_seconds +
           static_cast<double>(number_of_solves) * inverse_iterations * inverse_iteration_seconds;
  }
  // Skeleton factorization (considerSkeletonFactorization: predicted from measured ratios, built
  // only where chosen)
  bool skeleton_considered = false;
  double skeleton_construction_seconds = 0;  ///< predicted, with the whole matrix it needs on several ranks
  int skeleton_iterations = 0;               ///< predicted CG iterations per solve
  double skeleton_iteration_seconds = 0;     ///< predicted: one CG iteration with it
  double skeletonTotal() const {
    return skeleton_construction_seconds +
           static_cast<double>(number_of_solves) * skeleton_iterations * skeleton_iteration_seconds;
  }
};

/// Measured ratios of the model: their calibration is in benchmarks/inverse.md, "Automatic: the
/// model against the measurements".
constexpr double kBlockJacobiIterationFactor = 1.25;
constexpr double kCirculantIterationFactor = 0.8;
constexpr double kColumnsPerDenseColumnPerLevel = 0.445;
constexpr int kExtraIterations = 2;
constexpr double kProductCost = 0.65;
constexpr double kProductShare = 0.77;
constexpr double kInverseApplyRatio = 1.5;
/// The probes' early stop (not measured ratios: margins): no many-vector product runs more than
/// this many times as fast per vector as the one-vector apply (a safe multiple of the fastest
/// measured, benchmarks/inverse.md); Block Jacobi's probe stops once its lower bound (and the
/// inverse's) exceeds kDecisiveMargin x the circulant's predicted total, after at least
/// kMinimumProbe iterations.
constexpr double kManyVectorSpeedupBound = 16.0;
constexpr double kDecisiveMargin = 2.0;
constexpr int kMinimumProbe = 8;
/// The circulant's probe stops early only once Block Jacobi's has, and when its last
/// kSettledWindow predictions lie within kSettledSpread of each other, after at least
/// kMinimumCirculantProbe iterations (where it settled at the sizes measured: benchmarks/circulant.md,
/// "The probes' early stop").
constexpr int kMinimumCirculantProbe = 12;
/// The skeleton factorization's model (measured ratios at its default Tolerance; their calibration
/// is in benchmarks/inverse.md session 13), each at N = kSkeletonReferencePoints and growing as
/// (N / that)^exponent (the skeletons grow with the depth): its construction against the H2
/// operator's build, its CG iterations to 1e-10 (scaled by ln(2 / tol) for another tolerance), one
/// CG iteration with it against one with Block Jacobi.  On P ranks each rank builds
/// the whole matrix again (~P x the part's build) and the whole factorization, and applies all of
/// it (x P against Block Jacobi's share).
constexpr double kSkeletonReferencePoints = 25921;
constexpr double kSkeletonConstructionRatio = 0.5;
constexpr double kSkeletonConstructionExponent = 0.2;
constexpr int kSkeletonIterations = 15;
constexpr double kSkeletonIterationsExponent = 0.25;
constexpr double kSkeletonIterationRatio = 4.0;
constexpr int kSettledWindow = 5;
constexpr double kSettledSpread = 1.1;

/// Predicts both and chooses (collective over negA's ranks).  negA: what CG solves with;
/// blockJacobi: its Block Jacobi preconditioner (already set up, in bjSetupSeconds);
/// h2Operator: the H2 operator whose products the inverse's construction would use (A itself,
/// or for a dense A the H2 operator the inverse is built from) and h2Matrix its matrix (this
/// rank's part: the block tree's near field); inverseParams: the approximate inverse's
/// parameters (validated; Start, Polynomial, Order, Iterations and Residual tolerance are read);
/// sourceSeconds: what building h2Operator cost when it exists only for this (a dense A's), reported;
/// probe: CG iterations of the probe (>= 4).
PreconditionerChoice choosePreconditioner(const Teuchos::RCP<const operator_type>& negA,
                                          const Teuchos::RCP<const operator_type>& blockJacobi,
                                          double bjSetupSeconds, const Teuchos::RCP<const operator_type>& h2Operator,
                                          const H2Matrix<HostDevice>& h2Matrix,
                                          const Teuchos::ParameterList& inverseParams, int numberOfSolves,
                                          double cgTolerance, double sourceSeconds = 0, int probe = 30,
                                          const Teuchos::RCP<const operator_type>& circulant = Teuchos::null);

/// Adds the skeleton factorization to a choice made by choosePreconditioner (collective over comm):
/// its total predicted from operatorBuildSeconds (the H2 operator's build on this rank, the largest
/// over the ranks is used, so that every rank makes the same choice), the N points and the measured
/// Block Jacobi iteration, by the ratios above; it becomes the choice where its total is the
/// smallest, and the reason says so with its numbers either way.  operatorBuildSeconds <= 0 (not
/// known, e.g. a FractionalSystem filled by hand): left out, the reason says why.
void considerSkeletonFactorization(PreconditionerChoice& c, const Teuchos::Comm<int>& comm, double operatorBuildSeconds,
                                   std::int64_t numPoints, double cgTolerance);

}  // namespace frach2
