// The frach2 problems end to end against the dense references of the paper's cases
// (test/reference/case1_dense_reference.csv, case2_dense_summary.csv), and the dense
// Tpetra operator against a direct sum, on whatever number of MPI ranks runs it.
#include "FracH2_AppParameters.hpp"
#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_FundamentalSolution.hpp"
#include "FracH2_ParticleSet.hpp"
#include "FracH2_Problems.hpp"
#include "test_run_frach2.hpp"
#include "test_reference.hpp"

#include <algorithm>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>
#include <Tpetra_Vector.hpp>
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cmath>
#include <limits>
#include <random>
#include <sstream>

namespace {
using namespace frach2;

using frach2test::runFrach2;

double refNumber(const std::map<std::string, std::string>& row, const std::string& key) {
  return std::stod(row.at(key));
}

TEST(Case2Steady41, ReproducesDenseReferenceOrigin) {
  int checked = 0;
  for (const auto& row : frach2test::readCsv("case2_dense_summary.csv")) {
    if (row.at("grid") != "nodal" || row.at("Nx") != "41") continue;
    ++checked;
    const std::string alpha = row.at("alpha");
    const auto out = runFrach2({"Discretization/Alpha=" + alpha, "Discretization/Nx=41",
                                "Case 2 steady/Belos/Convergence Tolerance=1e-13"});
    const double u0 = out.summary.number("u_origin"), ref = refNumber(row, "u_origin");
    EXPECT_NEAR(u0, ref, 1e-8 * std::abs(ref)) << "alpha = " << alpha;
    EXPECT_LT(out.summary.number("final_relative_residual"), 1e-12);
    EXPECT_EQ(out.summary.number("N"), 41 * 41);
  }
  EXPECT_EQ(checked, 3) << "reference rows for alpha 1.1, 1.5, 1.9";
}

TEST(Case2Steady81, ReproducesDenseReferenceOrigin) {
  int checked = 0;
  for (const auto& row : frach2test::readCsv("case2_dense_summary.csv")) {
    if (row.at("grid") != "nodal" || row.at("Nx") != "81" || row.at("alpha") == "1.5") continue;  // 1.5: cli_default_problem
    ++checked;
    const std::string alpha = row.at("alpha");
    const auto out = runFrach2({"Discretization/Alpha=" + alpha, "Discretization/Nx=81",
                                "Case 2 steady/Block size=1024", "Case 2 steady/Belos/Convergence Tolerance=1e-13"});
    const double u0 = out.summary.number("u_origin"), ref = refNumber(row, "u_origin");
    EXPECT_NEAR(u0, ref, 1e-8 * std::abs(ref)) << "alpha = " << alpha;
  }
  EXPECT_EQ(checked, 2) << "reference rows for alpha 1.1, 1.9";
}

// The H2 operator with frach2's steady defaults (m = 14, compressed to 1e-10: the accuracy
// rule) gives u(0) within 1e-4 of the dense discrete solution without any tuning.
TEST(Case2SteadyH2, DefaultsReproduceTheDenseSolutionTo1e4) {
  int checked = 0;
  for (const auto& row : frach2test::readCsv("case2_dense_summary.csv")) {
    if (row.at("grid") != "nodal") continue;
    if (row.at("Nx") == "81" && row.at("alpha") != "1.1") continue;  // 81: the hardest alpha only (time)
    ++checked;
    const std::string alpha = row.at("alpha"), nx = row.at("Nx");
    const auto out = runFrach2({"Discretization/Alpha=" + alpha, "Discretization/Nx=" + nx, "Operator/Type=H2",
                                "Case 2 steady/Block size=1024"});
    const double u0 = out.summary.number("u_origin"), ref = refNumber(row, "u_origin");
    std::printf("  alpha %s Nx %s: u(0) %.12f vs dense %.12f: %.2e\n", alpha.c_str(), nx.c_str(), u0, ref,
                std::abs(u0 / ref - 1));
    EXPECT_NEAR(u0, ref, 1e-4 * std::abs(ref)) << "alpha = " << alpha << ", Nx = " << nx;
    EXPECT_LT(out.summary.number("supported_relative_accuracy_of_u"), 2e-4);
  }
  EXPECT_EQ(checked, 4);
}

// The approximate inverse in frach2: the same u(0) as block Jacobi (same operator), fewer
// CG iterations than block Jacobi.
TEST(Case2SteadyH2, ApproximateInversePreconditioner) {
  std::vector<double> u, its;
  for (const std::string prec : {"Block Jacobi", "Approximate inverse"}) {
    const auto out = runFrach2({"Discretization/Nx=41", "Operator/Type=H2", "Case 2 steady/Preconditioner=" + prec,
                                "Case 2 steady/Approximate inverse/Order=8", "Case 2 steady/Approximate inverse/Iterations=5",
                                "Case 2 steady/Approximate inverse/Residual tolerance=0.1",
                                "Case 2 steady/Approximate inverse/Regularization=1e-3",
                                "Case 2 steady/Belos/Convergence Tolerance=1e-12"});
    u.push_back(out.summary.number("u_origin"));
    its.push_back(out.summary.number("iterations"));
  }
  std::printf("  CG iterations: block Jacobi %.0f, approximate inverse %.0f\n", its[0], its[1]);
  EXPECT_NEAR(u[1], u[0], 1e-9 * std::abs(u[0]));
  // (Block Jacobi's leaf blocks profit from grid leaves that are whole rectangles of grid
  // points; sigma = 1e-3 limits the inverse here; the test prints both counts.)  The Residual
  // tolerance is pinned to 0.1: the default 0.7 stops one iteration earlier, with fewer CG
  // iterations than block Jacobi's but not 1.5x fewer.
  EXPECT_LT(1.5 * its[1], its[0]);
}

// Preconditioner = Ifpack2 / MueLu on the near field (FracH2_NearFieldPreconditioners.hpp), from
// frach2's parameters: the dense solution's u(0) (reference/case2_dense_summary.csv, Nx = 41), the
// summary's near-field numbers, and a pass-through Ifpack2 parameter (--set) that takes effect.
TEST(Case2SteadyH2, Ifpack2AndMueLuOnTheNearField) {
  double ref = 0;
  for (const auto& row : frach2test::readCsv("case2_dense_summary.csv"))
    if (row.at("grid") == "nodal" && row.at("Nx") == "41" && row.at("alpha") == "1.5") ref = refNumber(row, "u_origin");
  ASSERT_NE(ref, 0.0);
  std::vector<double> its;
  for (const std::vector<std::string> extra :
       {std::vector<std::string>{"Case 2 steady/Preconditioner=Ifpack2"},
        {"Case 2 steady/Preconditioner=Ifpack2", "Case 2 steady/Ifpack2 type=RELAXATION",
         "Case 2 steady/Ifpack2/relaxation: type=Symmetric Gauss-Seidel", "Case 2 steady/Ifpack2/relaxation: sweeps=2"},
        {"Case 2 steady/Preconditioner=MueLu"}, {"Case 2 steady/Preconditioner=Diagonal"}}) {
    std::vector<std::string> args = {"Discretization/Nx=41", "Operator/Type=H2"};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto out = runFrach2(args);
    const double u0 = out.summary.number("u_origin");
    its.push_back(out.summary.number("iterations"));
    std::printf("  %s: CG %.0f iterations, u(0) %.12f vs dense %.12f\n", extra.back().c_str(), its.back(), u0, ref);
    EXPECT_NEAR(u0, ref, 1e-4 * std::abs(ref)) << extra.back();
    if (extra.back() != "Case 2 steady/Preconditioner=Diagonal") {
      EXPECT_GT(out.summary.number("near_field/entries"), 9 * 41 * 41);
      EXPECT_GT(out.summary.number("near_field/setup_seconds"), 0.0);
    }
  }
  for (int k = 0; k < 3; ++k) EXPECT_LT(its[k], its[3]) << "case " << k << " against point Jacobi";
}

// Preconditioner = Automatic (the default), without the skeleton factorization: for one solve the
// circulant on a grid and Block Jacobi on a disk (no grid), the approximate inverse when its
// construction is spread over enough solves; with it (the default) the 10^6 solves on the grid get
// the skeleton factorization (far fewer CG iterations per solve than the circulant's, at a
// construction of a fraction of the operator's build);
// the model's iteration counts against the iterations CG then takes (the times are measured, so
// only the counts are asserted), and the grid's choices give the same u(0) (the same operator).
TEST(Case2SteadyH2, AutomaticChoosesByPredictedTimeToSolution) {
  std::vector<double> u, its, predicted;
  std::vector<std::string> chosen;
  bool skeletonConsidered = false;
  double skeletonTotal = 0, othersTotal = 0;  // (the last run's predictions)
  // one solve on the grid, one on a disk (no grid: no circulant), 10^6 solves on the grid
  const std::string off = "Case 2 steady/Consider skeleton factorization=false";
  const std::vector<std::vector<std::string>> runs = {
      {"Discretization/Nx=41", "Operator/Type=H2", off, "Case 2 steady/Number of solves=1"},
      {"Discretization/Particles=Disk", "Discretization/Nx=41", "Operator/Type=H2", off,
       "Case 2 steady/Number of solves=1"},
      {"Discretization/Nx=41", "Operator/Type=H2", off, "Case 2 steady/Number of solves=1000000"},
      {"Discretization/Nx=41", "Operator/Type=H2", "Case 2 steady/Number of solves=1000000"}};
  for (const auto& args : runs) {
    const auto out = runFrach2(args);
    chosen.push_back(out.summary.encoded("preconditioner"));
    EXPECT_EQ(chosen.back(), out.summary.encoded("preconditioner_choice/choice"));
    u.push_back(out.summary.number("u_origin"));
    its.push_back(out.summary.number("iterations"));
    const std::string c = chosen.back();
    predicted.push_back(out.summary.number(c == "\"Approximate inverse\"" ? "preconditioner_choice/inverse_predicted_iterations"
                                           : c == "\"Circulant\""         ? "preconditioner_choice/circulant_predicted_iterations"
                                           : c == "\"Skeleton factorization\""
                                               ? "preconditioner_choice/skeleton_predicted_iterations"
                                               : "preconditioner_choice/block_jacobi_predicted_iterations"));
    if (&args == &runs.back()) {
      skeletonConsidered = out.summary.encoded("preconditioner_choice/skeleton_considered") == "true";
      if (skeletonConsidered) skeletonTotal = out.summary.number("preconditioner_choice/skeleton_predicted_seconds");
      othersTotal = std::min({out.summary.number("preconditioner_choice/block_jacobi_predicted_seconds"),
                              out.summary.number("preconditioner_choice/circulant_predicted_seconds"),
                              out.summary.number("preconditioner_choice/inverse_predicted_seconds")});
    }
    if (c == "\"Skeleton factorization\"") continue;  // (the break-even is the hyperpower inverse's)
    const double be = out.summary.number("preconditioner_choice/break_even_solves");
    std::printf("  %s %s: %s, CG %.0f iterations (predicted %.0f), break-even %.1f solves\n", args[0].c_str(),
                args.back().c_str(), c.c_str(), its.back(), predicted.back(), be);
    EXPECT_GT(be, 1.0) << "one solve: the construction must cost more than the others save";
    EXPECT_LT(be, 1e6);
  }
  EXPECT_EQ(chosen[0], "\"Circulant\"");
  EXPECT_EQ(chosen[1], "\"Block Jacobi\"");
  EXPECT_EQ(chosen[2], "\"Approximate inverse\"");
  // With it, the same 10^6 solves: it is considered and chosen exactly where its predicted total is
  // below the best of the other three (at this size the two are within ~2x of each other, timed on
  // a loaded machine: either may win), and the answer is the same.
  EXPECT_TRUE(skeletonConsidered) << "the default considers the skeleton factorization";
  EXPECT_EQ(chosen[3] == "\"Skeleton factorization\"", skeletonTotal < othersTotal)
      << chosen[3] << ": " << skeletonTotal << " s against " << othersTotal << " s";
  if (chosen[3] == "\"Skeleton factorization\"")
    EXPECT_LT(its[3], its[0]) << "the skeleton factorization saves CG iterations against the circulant";
  EXPECT_NEAR(u[3], u[0], 1e-6 * std::abs(u[0]));
  // (the inverse must save CG iterations to be worth choosing; at this size its iterations are
  // sigma-limited, close to the circulant's, and the model predicts fewer: the bounds below)
  EXPECT_LT(its[2], its[0]) << "the inverse must save CG iterations to be worth choosing";
  // The model's CG iterations: the circulant's and Block Jacobi's from their probes' condition
  // estimates within 3x; the inverse's from its residual, a bound that leaves out the eigenvalues
  // of -A below sigma, so never far above what CG takes (sigma-limited at this size; the model
  // against the measurements at larger sizes: benchmarks/inverse.md).
  for (int k = 0; k < 2; ++k) {
    EXPECT_GT(predicted[k], its[k] / 3.0) << k;
    EXPECT_LT(predicted[k], 3.0 * its[k]) << k;
  }
  EXPECT_GT(predicted[2], its[2] / 4.0);
  EXPECT_LT(predicted[2], 1.5 * its[2]);
  EXPECT_NEAR(u[2], u[0], 1e-6 * std::abs(u[0]));  // (CG to 1e-10; cond(-A) ~ 1e5)
}

// Non-uniform volumes: -A is not symmetric; CG is refused (cli_cg_nonuniform_volumes),
// GMRES solves it to its tolerance.
TEST(Case2SteadyFile, NonUniformVolumesSolveWithGmres) {
  const std::string csv = std::string(FRACH2_SOURCE_DIR) + "/test/bad-input/nonuniform-volumes.csv";
  const auto out = runFrach2({"Discretization/Particles=File", "Discretization/Particle file=" + csv,
                              "Case 2 steady/Solver=GMRES", "Case 2 steady/Preconditioner=None"});
  EXPECT_LT(out.summary.number("final_relative_residual"), 1e-9);
  EXPECT_THROW(runFrach2({"Discretization/Particles=File", "Discretization/Particle file=" + csv}), std::invalid_argument);
}

// Preconditioner = Circulant (Strang's, T. Chan's) with every operator type, on 1 and 2 ranks
// (app_mpi_np*: *Mpi*): the dense reference's u(0) at Nx = 41 to 1e-8 with the exact operators
// (Dense, FFT; H2: to 1e-6, its own error), Strang's in under half Block Jacobi's CG iterations,
// T. Chan's in fewer (it is weak on coarse grids, benchmarks/circulant.md).
TEST(CirculantMpi, FewerIterationsThanBlockJacobiAndTheDenseAnswer) {
  double ref = 0;
  for (const auto& row : frach2test::readCsv("case2_dense_summary.csv"))
    if (row.at("grid") == "nodal" && row.at("Nx") == "41" && row.at("alpha") == "1.5") ref = refNumber(row, "u_origin");
  ASSERT_NE(ref, 0.0);
  auto run = [](const std::string& type, const std::string& prec, const std::string& circType) {
    return runFrach2({"Discretization/Alpha=1.5", "Discretization/Nx=41", "Operator/Type=" + type,
                      "Case 2 steady/Preconditioner=" + prec, "Case 2 steady/Circulant type=" + circType,
                      "Case 2 steady/Belos/Convergence Tolerance=1e-13"});
  };
  const double bj = run("Dense", "Block Jacobi", "Strang").summary.number("iterations");
  for (const std::string type : {"Dense", "FFT", "H2"})
    for (const std::string circType : {"Strang", "T. Chan"}) {
      if (type == "H2" && circType == "T. Chan") continue;  // (the H2 build is the slow part)
      const auto out = run(type, "Circulant", circType);
      const double u0 = out.summary.number("u_origin"), it = out.summary.number("iterations");
      EXPECT_NEAR(u0, ref, (type == "H2" ? 1e-6 : 1e-8) * std::abs(ref)) << type << " " << circType;
      EXPECT_LT(it, (circType == "Strang" ? 0.5 : 1.0) * bj)
          << type << " " << circType << ": " << it << " vs Block Jacobi's " << bj;
      EXPECT_LT(out.summary.number("final_relative_residual"), 1e-12) << type << " " << circType;
    }
}

TEST(Case2Steady41, PreconditionersGiveTheSameSolution) {
  std::vector<double> u;
  std::vector<double> iterations;
  for (const std::string prec : {"None", "Diagonal", "Block Jacobi"}) {
    const auto out = runFrach2({"Discretization/Nx=41", "Case 2 steady/Preconditioner=" + prec,
                                "Case 2 steady/Block size=256", "Case 2 steady/Belos/Convergence Tolerance=1e-12"});
    u.push_back(out.summary.number("u_origin"));
    iterations.push_back(out.summary.number("iterations"));
  }
  EXPECT_NEAR(u[1], u[0], 1e-9 * std::abs(u[0]));
  EXPECT_NEAR(u[2], u[0], 1e-9 * std::abs(u[0]));
  EXPECT_LT(iterations[2], 0.5 * iterations[0]) << "block Jacobi should at least halve the CG iterations";
}

TEST(Case2Steady41, CellGridReproducesDenseReference) {
  int checked = 0;
  for (const auto& row : frach2test::readCsv("case2_dense_summary.csv")) {
    if (row.at("grid") != "cell" || row.at("Nx") != "41" || row.at("alpha") != "1.5") continue;
    ++checked;
    const auto out = runFrach2({"Discretization/Alpha=1.5", "Discretization/Nx=41", "Discretization/Grid=Cell",
                                "Case 2 steady/Belos/Convergence Tolerance=1e-13"});
    const double u0 = out.summary.number("u_origin"), ref = refNumber(row, "u_origin");
    // Nx = 41 cells: the central cell's centre is the origin.
    EXPECT_NEAR(u0, ref, 1e-8 * std::abs(ref));
  }
  EXPECT_EQ(checked, 1) << "the reference row: cell grid, Nx = 41, alpha = 1.5";
}

void checkCase1(const std::string& nx) {
  int checked = 0;
  for (const auto& row : frach2test::readCsv("case1_dense_reference.csv")) {
    if (row.at("Nx") != nx || row.at("method") != "expm_eigh") continue;
    ++checked;
    const std::string alpha = row.at("alpha");
    const auto out = runFrach2({"Problem=Case 1 transient", "Discretization/Alpha=" + alpha,
                                "Discretization/Nx=" + nx, "Case 1/Time step=0.01"});
    const double eps = out.summary.number("l1_error"), ref = refNumber(row, "eps");
    EXPECT_NEAR(eps, ref, 1e-6 * ref) << "alpha = " << alpha << ", Nx = " << nx;
    EXPECT_NEAR(out.summary.number("domain_half_width"), refNumber(row, "Dom"), 1e-9 * refNumber(row, "Dom"));
    EXPECT_NEAR(out.summary.number("u_origin"), refNumber(row, "u_center_tf"),
                1e-8 * std::abs(refNumber(row, "u_center_tf")));
  }
  EXPECT_EQ(checked, 3) << "reference rows (expm_eigh) for alpha 1.1, 1.5, 1.9 at Nx = " << nx;
}
TEST(Case1, ReproducesDenseReferenceNx41) { checkCase1("41"); }
TEST(Case1, ReproducesDenseReferenceNx81) { checkCase1("81"); }

/// The dense matrix A = K diag(V) of the DD kernel on the particles, from the kernel alone
/// (no FracH2 operator), and the source q of Case 2: an independent reference's inputs.
void denseCase2System(const ParticleSet& ps, double alpha, double s, Eigen::MatrixXd& A, Eigen::VectorXd& q,
                      std::int64_t& origin) {
  const std::int64_t n = ps.size();
  const DDKernel<> k(ps.dim, alpha, s);
  A.resize(n, n);
  q.resize(n);
  double best = std::numeric_limits<double>::infinity();
  for (std::int64_t i = 0; i < n; ++i) {
    for (std::int64_t j = 0; j < n; ++j) A(i, j) = k(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
    const double r = std::hypot(ps.coords[2 * i], ps.coords[2 * i + 1]);
    q(i) = case2Source(2, r);
    if (r < best) { best = r; origin = i; }
  }
}

// xml-params/disk-steady.xml's problem (Nx = 31) against a dense direct solve of A U = q by LU:
// no Krylov solver, no preconditioner, no compression.  frach2's CG with the dense operator
// gives u(0) to the solve's tolerance, the H2 operator to the 1e-4 its steady accuracy rule
// promises (xml_run_disk-steady checks the same digits).
TEST(DiskSteady, MatchesADenseDirectSolve) {
  const ParticleSet ps = makeDiskGrid(2, 4.0, 31);
  Eigen::MatrixXd A;
  Eigen::VectorXd q;
  std::int64_t origin = 0;
  denseCase2System(ps, 1.5, 2 * ps.spacing, A, q, origin);
  const Eigen::VectorXd U = A.partialPivLu().solve(q);
  std::printf("  disk Nx = 31, N = %lld: u(0) by LU %.12f\n", static_cast<long long>(ps.size()), U(origin));
  for (const std::string type : {"Dense", "H2"}) {
    const auto out = runFrach2({"Discretization/Particles=Disk", "Discretization/Nx=31", "Discretization/Alpha=1.5",
                                "Operator/Type=" + type, "Case 2 steady/Belos/Convergence Tolerance=1e-13"});
    EXPECT_EQ(out.summary.number("N"), ps.size());
    const double u0 = out.summary.number("u_origin");
    std::printf("  %s: u(0) %.12f (%.2e)\n", type.c_str(), u0, std::abs(u0 / U(origin) - 1));
    EXPECT_NEAR(u0, U(origin), (type == "Dense" ? 1e-9 : 1e-4) * std::abs(U(origin))) << type;
  }
}

// Case 2's pseudo-transient (du/dt = A u - q, u(0) = 0; xml-params/case2-transient.xml) at
// Nx = 21 to t = 1 against the exact solution u(t) = A^-1 (e^(A t) - I)(-q) from A's
// eigendecomposition: frach2's Explicit Euler converges to it at first order.
TEST(Case2Transient, ExplicitEulerConvergesToTheExactSolution) {
  const ParticleSet ps = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {21, 21, 1});
  Eigen::MatrixXd A;
  Eigen::VectorXd q;
  std::int64_t origin = 0;
  denseCase2System(ps, 1.5, 2 * ps.spacing, A, q, origin);
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (A + A.transpose()));  // (uniform volumes: symmetric)
  const double T = 1;
  Eigen::VectorXd phi(eig.eigenvalues().size());
  for (Eigen::Index i = 0; i < phi.size(); ++i) {
    const double l = eig.eigenvalues()(i);
    phi(i) = std::abs(l * T) < 1e-8 ? T : std::expm1(l * T) / l;
  }
  const Eigen::VectorXd exact = eig.eigenvectors() * (phi.asDiagonal() * (eig.eigenvectors().transpose() * (-q)));
  std::vector<double> err;
  for (const char* dt : {"0.0025", "0.00125"}) {
    const auto out = runFrach2({"Problem=Case 2 transient", "Discretization/Nx=21", "Discretization/Alpha=1.5",
                                "Case 2 transient/Final time=1", std::string("Case 2 transient/Time step=") + dt});
    err.push_back(std::abs(out.summary.number("u_origin") - exact(origin)));
    std::printf("  dt %s: u(0, 1) %.12f, exact %.12f, error %.3e\n", dt, out.summary.number("u_origin"),
                exact(origin), err.back());
  }
  EXPECT_LT(err[0], 1e-3 * std::abs(exact(origin)));
  EXPECT_GT(err[0] / err[1], 1.8);  // first order: the error halves with the step
  EXPECT_LT(err[0] / err[1], 2.2);
}

// Case 1's default operator accuracy (Operator/Transient accuracy) holds the L1 error (21) to the
// exact discrete solution's, the FFT operator's: alpha = 1.9, Nx = 321 is where the former
// default (2.5e-4) missed (benchmarks/paper/case1-default-accuracy.md).
TEST(Case1, DefaultAccuracyHoldsTheExactL1Error) {
  const std::vector<std::string> sets = {"Problem=Case 1 transient", "Discretization/Alpha=1.9",
                                         "Discretization/Nx=321", "Output/VTK file=", "Output/PNG file="};
  auto with = [&](const std::string& type) {
    auto s = sets;
    s.push_back("Operator/Type=" + type);
    return runFrach2(s);
  };
  const double exact = with("FFT").summary.number("l1_error"), h2 = with("H2").summary.number("l1_error");
  std::printf("  L1 error: H2 %.10g, FFT (exact operator) %.10g: %.3e relative\n", h2, exact, std::abs(h2 / exact - 1));
  EXPECT_NEAR(h2, exact, 3e-3 * exact);
}

TEST(Case1, AutomaticTimeStepIsStableAndAccurate) {
  const auto out = runFrach2({"Problem=Case 1 transient", "Discretization/Alpha=1.9", "Discretization/Nx=41"});
  EXPECT_LE(out.summary.number("time_step"), 0.9 * out.summary.number("stability_limit") * (1 + 1e-12));
  EXPECT_NEAR(out.summary.number("l1_error"), 0.0460652201522, 1e-6 * 0.046);
}

/// frach2 with the settings `common`, then `extra`.
frach2::app::RunOutput runFrach2With(const std::vector<std::string>& common, std::vector<std::string> extra) {
  extra.insert(extra.begin(), common.begin(), common.end());
  return runFrach2(extra);
}

// RKC (second-order Runge-Kutta-Chebyshev): against the exact-in-time dense reference
// (matrix exponential), the error at the origin falls 4x when dt halves, and large steps stay
// stable through more stages.
double case1RkcOriginError(const std::map<std::string, std::string>& row, const std::string& nx, double dt,
                           frach2::app::RunOutput* keep = nullptr) {
  std::ostringstream d;
  d << dt;
  auto out = runFrach2({"Problem=Case 1 transient", "Discretization/Alpha=" + row.at("alpha"),
                        "Discretization/Nx=" + nx, "Case 1/Integrator=RKC", "Case 1/Time step=" + d.str()});
  EXPECT_LE(out.summary.number("time_step"), out.summary.number("stability_limit") * (1 + 1e-12));
  EXPECT_GE(out.summary.number("stages"), 2);
  const double err = std::abs(out.summary.number("u_origin") - refNumber(row, "u_center_tf"));
  if (keep) *keep = std::move(out);
  return err;
}

TEST(Case1, RkcIsSecondOrderAgainstTheExactTimeReference) {
  int checked = 0;
  for (const auto& row : frach2test::readCsv("case1_dense_reference.csv")) {
    if (row.at("Nx") != "41" || row.at("method") != "expm_eigh" || row.at("alpha") == "1.1") continue;
    const double e1 = case1RkcOriginError(row, "41", 0.02), e2 = case1RkcOriginError(row, "41", 0.01);
    std::printf("  alpha = %s: |u(0) - exact| = %.3e (dt 0.02), %.3e (dt 0.01)\n", row.at("alpha").c_str(), e1, e2);
    EXPECT_GT(e1 / e2, 3.0) << "alpha = " << row.at("alpha");
    EXPECT_LT(e1 / e2, 5.0) << "alpha = " << row.at("alpha");
    // the default step (0.005): the L1 error (21) within 0.1 % of the exact-in-time one
    frach2::app::RunOutput out;
    const auto def = runFrach2({"Problem=Case 1 transient", "Discretization/Alpha=" + row.at("alpha"),
                                "Discretization/Nx=41", "Case 1/Integrator=RKC"});
    EXPECT_DOUBLE_EQ(def.summary.number("time_step"), 0.005);
    EXPECT_NEAR(def.summary.number("l1_error"), refNumber(row, "eps"), 1e-3 * refNumber(row, "eps"));
    ++checked;
  }
  EXPECT_EQ(checked, 2);
}

TEST(Case1, RkcLargeStepsStayStableWithMoreStages) {
  // Nx = 161, alpha = 1.9 (rho(A) ~ 52, RK4's limit 0.053): RKC with dt = 0.1 (10 steps)
  // against RK4 at dt = 0.01 on the same H2 operator.  An unstable step would grow the
  // grid-scale modes by |R|^10 >> 1 (RK4 at this dt: |R(-5.2)| = 16.4, so by ~1e12).
  // Stable is not accurate: 10 steps leave a time error that is a sizeable part of the L1
  // error, so only u(0) within 1 % is asserted.
  const std::vector<std::string> common = {"Problem=Case 1 transient", "Discretization/Alpha=1.9",
                                           "Discretization/Nx=161", "Operator/Type=H2",
                                           "Operator/H2/Compression tolerance=1e-8"};
  auto with = [&](const std::vector<std::string>& extra) { return runFrach2With(common, extra); };
  const auto rk4 = with({"Case 1/Time step=0.01"});
  const auto rkc = with({"Case 1/Integrator=RKC", "Case 1/Time step=0.1"});
  const double stages = rkc.summary.number("stages"), rho = rkc.summary.number("spectral_radius");
  const double u4 = rk4.summary.number("u_origin"), uc = rkc.summary.number("u_origin");
  std::printf("  Nx = 161, alpha = 1.9, dt = 0.1: %g stages, rho %.4g, u(0) RKC %.10f, RK4 %.10f\n", stages, rho,
              uc, u4);
  EXPECT_GT(0.1, 1.8 * 2.78 / rho);  // 1.8x RK4's limit
  EXPECT_GE(stages, 4);
  EXPECT_LE(0.1, rkc.summary.number("stability_limit") * (1 + 1e-12));
  EXPECT_LT(std::abs(uc - u4), 1e-2 * std::abs(u4));
  EXPECT_LT(std::abs(rkc.summary.number("l1_error") - rk4.summary.number("l1_error")),
            0.25 * rk4.summary.number("l1_error"));
}

// The transient accuracy rule: eps = min(1e-6, c / (rho(A) T)) with rho(A) the Fourier-symbol
// bound, unless Operator/H2/Compression tolerance is given.
TEST(TransientAccuracyRule, PicksTheToleranceFromRhoAndTime) {
  const std::vector<std::string> common = {"Problem=Case 2 transient", "Discretization/Nx=41",
                                           "Discretization/Alpha=1.9", "Operator/Type=H2",
                                           "Case 2 transient/Time step=0.01", "Case 2 transient/History file="};
  auto with = [&](const std::vector<std::string>& extra) { return runFrach2With(common, extra); };
  const auto longRun = with({"Case 2 transient/Final time=64"});
  const double rhoBound = longRun.summary.number("operator_tolerance_rho_bound");
  const double eps = longRun.summary.number("operator_tolerance");
  std::printf("  T = 64: rho bound %.6g, eps %.3e\n", rhoBound, eps);
  EXPECT_NEAR(eps, 3e-5 / (rhoBound * 64), 1e-12 * eps);  // (the default c)
  EXPECT_LT(eps, 1e-6);  // the rule is active here
  // the bound bounds rho(A), and not by much (the dense matrix's eigenvalues)
  {
    const auto ps = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {41, 41, 1});
    const DDKernel<> k(2, 1.9, 2 * ps.spacing);
    const long long n = ps.size();
    Eigen::MatrixXd A(n, n);
    for (long long i = 0; i < n; ++i)
      for (long long j = 0; j < n; ++j) A(i, j) = k(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
    const double rhoTrue = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(A, Eigen::EigenvaluesOnly)
                               .eigenvalues().cwiseAbs().maxCoeff();
    std::printf("  rho(A) = %.6g\n", rhoTrue);
    EXPECT_GE(rhoBound, rhoTrue);
    EXPECT_LT(rhoBound, 1.5 * rhoTrue);
  }
  // short runs get the cap; a custom constant scales it; a given tolerance wins
  EXPECT_DOUBLE_EQ(with({"Case 2 transient/Final time=1"}).summary.number("operator_tolerance"), 1e-6);
  const auto custom = with({"Case 2 transient/Final time=64", "Operator/Transient accuracy=1e-5"});
  EXPECT_NEAR(custom.summary.number("operator_tolerance"), 1e-5 / (rhoBound * 64), 1e-12 * eps);
  const auto given = with({"Case 2 transient/Final time=1", "Operator/H2/Compression tolerance=1e-4"});
  EXPECT_THROW(given.summary.number("operator_tolerance"), std::exception);
  EXPECT_NE(given.table.find("compressed to eps = 0.0001"), std::string::npos) << given.table;
}

// Operator/Automatic m: a Compression tolerance the interpolation cannot reach with the given m
// is reached by rebuilding with m + 2 (checked by Operator check's own exact rows).
TEST(AutomaticM, RaisesMUntilTheToleranceIsMeasured) {
  const std::vector<std::string> common = {"Problem=Operator check", "Discretization/Nx=41", "Operator/Type=H2",
                                           "Operator/H2/Compression tolerance=1e-7"};
  auto with = [&](const std::vector<std::string>& extra) { return runFrach2With(common, extra); };
  const auto raised = with({"Operator/H2/Chebyshev points per dimension=6"});
  const auto kept = with({"Operator/H2/Chebyshev points per dimension=6", "Operator/Automatic m=false"});
  const auto plain = with({});
  std::printf("  m = 6: %.3e; automatic: %.3e; default m = 10: %.3e\n", kept.summary.number("relative_error"),
              raised.summary.number("relative_error"), plain.summary.number("relative_error"));
  EXPECT_GT(kept.summary.number("relative_error"), 1e-7);  // m = 6 cannot reach 1e-7 ...
  EXPECT_LE(raised.summary.number("relative_error"), 1e-7);  // ... the rebuilt operator does
  EXPECT_NE(raised.table.find("Chebyshev m = 10"), std::string::npos) << raised.table;
  EXPECT_NE(raised.table.find("automatic m"), std::string::npos);
  EXPECT_NE(kept.table.find("Chebyshev m = 6"), std::string::npos) << kept.table;
  EXPECT_EQ(kept.table.find("automatic m"), std::string::npos);
  EXPECT_EQ(plain.table.find("automatic m"), std::string::npos);  // reached at once: no rebuild
  EXPECT_LE(plain.summary.number("relative_error"), 1e-7);
}

// --- the dense Tpetra operator ------------------------------------------------------
struct SmallProblem {
  ParticleSet ps = makeDiskGrid(2, 1.0, 17);
  DDKernel<> k{2, 1.3, 2 * ps.spacing};
  Teuchos::RCP<const map_type> map = Teuchos::rcp(new map_type(ps.size(), 0, Tpetra::getDefaultComm()));
  using Dense = DenseOperator<double, int, long long, Node>;
  Dense A{map, [this](long long i, double* row) {
            for (long long j = 0; j < ps.size(); ++j) row[j] = entry(i, j);
          }};
  double entry(long long i, long long j) const {
    return k(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
  }
  double x(long long j, int col) const { return std::sin(0.37 * j + col) + 0.1 * col; }
  void fill(multivector_type& X) const {
    auto v = X.getLocalViewHost(Tpetra::Access::OverwriteAll);
    for (std::size_t i = 0; i < map->getNodeNumElements(); ++i)
      for (std::size_t c = 0; c < X.getNumVectors(); ++c) v(i, c) = x(map->getGlobalElement(i), int(c));
  }
};

TEST(DenseOperatorMpi, MatchesDirectSumOnAnyNumberOfRanks) {
  SmallProblem P;
  ASSERT_GT(P.ps.size(), 100);
  multivector_type X(P.map, 3), Y(P.map, 3);
  P.fill(X);
  P.A.apply(X, Y);
  auto y = Y.getLocalViewHost(Tpetra::Access::ReadOnly);
  for (std::size_t i = 0; i < P.map->getNodeNumElements(); ++i) {
    const long long g = P.map->getGlobalElement(i);
    for (int c = 0; c < 3; ++c) {
      double exact = 0, scale = 0;
      for (long long j = 0; j < P.ps.size(); ++j) {
        exact += P.entry(g, j) * P.x(j, c);
        scale += std::abs(P.entry(g, j) * P.x(j, c));
      }
      EXPECT_NEAR(y(i, c), exact, 1e-14 * scale) << "row " << g << " column " << c;
    }
  }
}

TEST(DenseOperatorMpi, AlphaBetaSemanticsAndNaNOverwrite) {
  SmallProblem P;
  multivector_type X(P.map, 2), Y(P.map, 2), AX(P.map, 2), Y0(P.map, 2);
  P.fill(X);
  P.A.apply(X, AX);
  Y.putScalar(std::numeric_limits<double>::quiet_NaN());
  P.A.apply(X, Y, Teuchos::NO_TRANS, 2.0, 0.0);  // beta = 0: NaNs must not survive
  Y0.putScalar(1.5);
  multivector_type Y1(Y0, Teuchos::Copy);
  P.A.apply(X, Y1, Teuchos::NO_TRANS, -0.5, 3.0);
  auto y = Y.getLocalViewHost(Tpetra::Access::ReadOnly);
  auto y1 = Y1.getLocalViewHost(Tpetra::Access::ReadOnly);
  auto ax = AX.getLocalViewHost(Tpetra::Access::ReadOnly);
  for (std::size_t i = 0; i < P.map->getNodeNumElements(); ++i)
    for (int c = 0; c < 2; ++c) {
      EXPECT_DOUBLE_EQ(y(i, c), 2.0 * ax(i, c));
      EXPECT_NEAR(y1(i, c), 3.0 * 1.5 - 0.5 * ax(i, c), 1e-13 * (1 + std::abs(ax(i, c))));
    }
}

TEST(DenseOperatorMpi, MultiVectorEqualsColumnByColumn) {
  SmallProblem P;
  multivector_type X(P.map, 4), Y(P.map, 4);
  P.fill(X);
  P.A.apply(X, Y);
  for (int c = 0; c < 4; ++c) {
    multivector_type xc(P.map, 1), yc(P.map, 1);
    xc.getVectorNonConst(0)->update(1.0, *X.getVector(c), 0.0);
    P.A.apply(xc, yc);
    auto a = Y.getLocalViewHost(Tpetra::Access::ReadOnly);
    auto b = yc.getLocalViewHost(Tpetra::Access::ReadOnly);
    for (std::size_t i = 0; i < P.map->getNodeNumElements(); ++i)
      EXPECT_NEAR(a(i, c), b(i, 0), 1e-14 * (1 + std::abs(b(i, 0))));
  }
}

TEST(DenseOperatorMpi, MapMismatchIsAClearError) {
  SmallProblem P;
  auto other = Teuchos::rcp(new map_type(P.ps.size() + 1, 0, Tpetra::getDefaultComm()));
  multivector_type X(other, 1), Y(P.map, 1);
  try {
    P.A.apply(X, Y);
    FAIL() << "apply with a mismatched map did not throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("input X: map mismatch"), std::string::npos) << e.what();
  }
  multivector_type X2(P.map, 2), Y2(P.map, 1);
  EXPECT_THROW(P.A.apply(X2, Y2), std::invalid_argument);
}

// --- Case 2 transient against explicit Euler written out here ------------------------
// On a disk the stability limit comes from a power iteration (from below) with a margin:
// the rho(A) frach2 uses must bound the true one (dense eigenvalues of the same matrix).
TEST(Case2Transient, DiskStabilityLimitIsSafe) {
  const auto out = runFrach2({"Problem=Case 2 transient", "Discretization/Particles=Disk", "Discretization/Nx=17",
                              "Case 2 transient/Final time=0.01", "Case 2 transient/Time step=0.0025"});
  const double rhoUsed = out.summary.number("spectral_radius");
  const auto ps = makeDiskGrid(2, 4.0, 17);
  const DDKernel<> k(2, 1.5, 2 * ps.spacing);
  const long long n = ps.size();
  Eigen::MatrixXd A(n, n);
  for (long long i = 0; i < n; ++i)
    for (long long j = 0; j < n; ++j) A(i, j) = k(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
  const double rhoTrue = A.eigenvalues().cwiseAbs().maxCoeff();
  std::printf("  disk N = %lld: rho used %.6f, true %.6f\n", n, rhoUsed, rhoTrue);
  EXPECT_GE(rhoUsed, rhoTrue);
  EXPECT_LT(rhoUsed, 1.2 * rhoTrue);
}

TEST(Case2TransientMpi, MatchesHandWrittenEuler) {
  const int nx = 13;
  const double dt = 0.0025, tf = 0.05;
  const auto out = runFrach2({"Problem=Case 2 transient", "Discretization/Nx=13", "Discretization/Alpha=1.5",
                              "Case 2 transient/Final time=0.05", "Case 2 transient/Time step=0.0025",
                              "Case 2 transient/History interval=5"});
  const auto ps = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {nx, nx, 1});
  const DDKernel<> k(2, 1.5, 2 * ps.spacing);
  const long long n = ps.size();
  std::vector<double> u(n, 0.0), q(n), du(n);
  for (long long i = 0; i < n; ++i) {
    const double r2 = ps.coords[2 * i] * ps.coords[2 * i] + ps.coords[2 * i + 1] * ps.coords[2 * i + 1];
    q[i] = std::exp(-0.5 * r2) / (2 * M_PI);
  }
  const int steps = static_cast<int>(std::lround(tf / dt));
  double uBefore = 0;
  const long long origin = (n - 1) / 2;
  for (int s = 0; s < steps; ++s) {
    uBefore = u[origin];
    for (long long i = 0; i < n; ++i) {
      double a = 0;
      for (long long j = 0; j < n; ++j) a += k(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j] * u[j];
      du[i] = a - q[i];
    }
    for (long long i = 0; i < n; ++i) u[i] += dt * du[i];
  }
  EXPECT_EQ(out.summary.number("steps"), steps);
  EXPECT_NEAR(out.summary.number("u_origin"), u[origin], 1e-13 * std::abs(u[origin]));
  EXPECT_NEAR(out.summary.number("final_delta_u"), u[origin] / uBefore - 1, 1e-10);
}

TEST(OperatorCheckDense, ExactAgainstItself) {
  const auto out = runFrach2({"Problem=Operator check", "Discretization/Nx=20", "Operator check/Sample fraction=0.2"});
  EXPECT_LT(out.summary.number("relative_error"), 1e-14);
  EXPECT_GT(out.summary.number("sampled_rows"), 50);
}

}  // namespace
