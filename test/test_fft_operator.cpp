// The FFT Tpetra operator (Operator/Type = FFT) against the dense reference operator on any
// number of ranks (the plain map and the H2 tree map, alpha/beta), and frach2 runs with it
// against Dense runs and the independent dense references of test/reference.
#include "FracH2_DDKernel.hpp"
#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_GridFFTOperator_decl.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_ParticleSet.hpp"
#include "FracH2_TreeMap.hpp"
#include "test_reference.hpp"
#include "test_run_frach2.hpp"

#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace {
using namespace frach2;
using frach2test::runFrach2;
using Dense = DenseOperator<double, int, long long, Node>;
using FFT = FFTOperator<double, int, long long, Node>;

double refNumber(const std::map<std::string, std::string>& row, const std::string& key) {
  return std::stod(row.at(key));
}

void fill(multivector_type& X) {
  auto v = X.getLocalViewHost(Tpetra::Access::OverwriteAll);
  for (std::size_t i = 0; i < X.getMap()->getNodeNumElements(); ++i)
    for (std::size_t c = 0; c < X.getNumVectors(); ++c)
      v(i, c) = std::cos(0.37 * X.getMap()->getGlobalElement(i) + 1.7 * c) + 0.1 * c;
}

// max over columns of ||Y - Yref|| / ||Yref||
double relativeDifference(const multivector_type& Y, const multivector_type& Yref) {
  const std::size_t nv = Y.getNumVectors();
  Teuchos::Array<double> nr(nv), nd(nv);
  Yref.norm2(nr());
  multivector_type D(Y, Teuchos::Copy);
  D.update(-1.0, Yref, 1.0);
  D.norm2(nd());
  double worst = 0;
  for (std::size_t c = 0; c < nv; ++c) worst = std::max(worst, nd[c] / nr[c]);
  return worst;
}

void checkAgainstDense(const ParticleSet& ps, double alpha, const Teuchos::RCP<const map_type>& map) {
  const int d = ps.dim;
  const DDKernel<> k(d, alpha, 2 * ps.spacing);
  Dense dense(map, [&](long long i, double* row) {
    for (long long j = 0; j < ps.size(); ++j) row[j] = k(&ps.coords[d * i], &ps.coords[d * j]) * ps.volumes[j];
  });
  auto engine = std::make_shared<const ToeplitzGridOperator>(ps.coords.data(), ps.volumes.data(), ps.size(), d, k);
  FFT fft(map, engine);
  for (int nv : {1, 4}) {
    multivector_type X(map, nv), Yd(map, nv), Yf(map, nv);
    fill(X);
    dense.apply(X, Yd);
    fft.apply(X, Yf);
    EXPECT_LT(relativeDifference(Yf, Yd), 1e-13) << ps.description << ", " << nv << " vectors";
    // Y = beta Y + alpha A X, and beta = 0 overwrites NaN
    multivector_type Y2(map, nv), Yd2(map, nv);
    fill(Y2);
    fill(Yd2);
    fft.apply(X, Y2, Teuchos::NO_TRANS, -0.5, 2.0);
    dense.apply(X, Yd2, Teuchos::NO_TRANS, -0.5, 2.0);
    EXPECT_LT(relativeDifference(Y2, Yd2), 1e-13);
    Y2.putScalar(std::nan(""));
    fft.apply(X, Y2, Teuchos::NO_TRANS, 1.0, 0.0);
    EXPECT_LT(relativeDifference(Y2, Yd), 1e-13);
  }
}

TEST(FFTOperatorMpi, MatchesDenseOperatorOnGrids) {
  const auto comm = Tpetra::getDefaultComm();
  const ParticleSet square = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {41, 41, 1});
  checkAgainstDense(square, 1.5, Teuchos::rcp(new map_type(square.size(), 0, comm)));
  // the tree map frach2 uses on several ranks (each rank's rows whole subtrees, not contiguous)
  ClusterTreeParams tp;
  const ClusterTree tree(square.coords.data(), square.size(), 2, tp);
  checkAgainstDense(square, 1.1, makeTreeMap<int, long long, Node>(tree, comm));
  const ParticleSet box = makeUniformGrid(2, {-4, -2, 0}, {4, 3, 0}, {21, 33, 1});
  checkAgainstDense(box, 1.9, Teuchos::rcp(new map_type(box.size(), 0, comm)));
  const ParticleSet cells = makeCellGrid(3, {-1, -1, -1}, {1, 1, 1}, {8, 9, 10});
  checkAgainstDense(cells, 1.5, Teuchos::rcp(new map_type(cells.size(), 0, comm)));
}

TEST(FFTOperatorMpi, SizeMismatchAndTransposeAreClearErrors) {
  const auto comm = Tpetra::getDefaultComm();
  const ParticleSet ps = makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {11, 11, 1});
  const DDKernel<> k(2, 1.5, 2 * ps.spacing);
  auto engine = std::make_shared<const ToeplitzGridOperator>(ps.coords.data(), ps.volumes.data(), ps.size(), 2, k);
  try {
    FFT bad(Teuchos::rcp(new map_type(100, 0, comm)), engine);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("FFT operator: the row map has 100 global entries but the FFT operator's grid "
                                         "has 121 points"),
              std::string::npos)
        << e.what();
  }
  const auto map = Teuchos::rcp(new map_type(ps.size(), 0, comm));
  FFT fft(map, engine);
  multivector_type X(map, 1), Y(map, 1);
  EXPECT_THROW(fft.apply(X, Y, Teuchos::TRANS), std::invalid_argument);
}

// Case 2 steady, Nx = 41: u(0) with the FFT operator equals a Dense run's to 1e-9 and the
// independent dense reference (test/reference/case2_dense_summary.csv) to 1e-8.
TEST(FFTOperatorMpi, Case2SteadyMatchesDense) {
  int checked = 0;
  for (const auto& row : frach2test::readCsv("case2_dense_summary.csv")) {
    if (row.at("grid") != "nodal" || row.at("Nx") != "41") continue;
    const std::string alpha = row.at("alpha");
    // (the preconditioner named: Automatic's choice is timed and could differ between the runs)
    const std::vector<std::string> sets = {"Discretization/Alpha=" + alpha, "Discretization/Nx=41",
                                           "Case 2 steady/Preconditioner=Block Jacobi",
                                           "Case 2 steady/Belos/Convergence Tolerance=1e-13"};
    auto withFFT = sets;
    withFFT.push_back("Operator/Type=FFT");
    const auto fft = runFrach2(withFFT);
    const double u0 = fft.summary.number("u_origin"), ref = refNumber(row, "u_origin");
    EXPECT_NEAR(u0, ref, 1e-8 * std::abs(ref)) << "alpha = " << alpha;
    EXPECT_LT(fft.summary.number("final_relative_residual"), 1e-12);
    if (alpha == "1.5") {
      const auto dense = runFrach2(sets);
      // (both solves stop at a 1e-13 residual of a cond(-A) ~ 3e6 system)
      EXPECT_NEAR(u0, dense.summary.number("u_origin"), 1e-9 * std::abs(ref));
    }
    ++checked;
  }
  EXPECT_EQ(checked, 3) << "reference rows for alpha 1.1, 1.5, 1.9";
}

// Case 1 (RK4, Nx = 41): the L1 error and u(0) of the dense reference (exact in time; dt = 0.01
// as in test_app's checkCase1).
TEST(FFTOperatorMpi, Case1TransientMatchesDenseReference) {
  int checked = 0;
  for (const auto& row : frach2test::readCsv("case1_dense_reference.csv")) {
    if (row.at("Nx") != "41" || row.at("method") != "expm_eigh" || row.at("alpha") != "1.5") continue;
    const auto out = runFrach2({"Problem=Case 1 transient", "Discretization/Alpha=1.5", "Discretization/Nx=41",
                                "Case 1/Time step=0.01", "Operator/Type=FFT"});
    EXPECT_NEAR(out.summary.number("l1_error"), refNumber(row, "eps"), 1e-6 * refNumber(row, "eps"));
    EXPECT_NEAR(out.summary.number("u_origin"), refNumber(row, "u_center_tf"),
                1e-8 * std::abs(refNumber(row, "u_center_tf")));
    ++checked;
  }
  EXPECT_EQ(checked, 1);
}

// A particle file holding a uniform grid (any order) is a grid to the FFT operator: the same
// u(0) as the Grid particle set with the dense operator.
TEST(FFTOperatorMpi, ParticleFileOfAGridWorks) {
  ParticleSet ps = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {21, 21, 1});
  std::reverse(ps.volumes.begin(), ps.volumes.end());  // (all equal)
  for (std::int64_t i = 0, j = ps.size() - 1; i < j; ++i, --j)  // reversed order
    for (int k = 0; k < 2; ++k) std::swap(ps.coords[2 * i + k], ps.coords[2 * j + k]);
  const std::string path = ::testing::TempDir() + "frach2_fft_grid_rank" +
                           std::to_string(Tpetra::getDefaultComm()->getRank()) + ".csv";
  writeParticleCsv(path, ps);
  // (the preconditioner named: Automatic's choice is timed and could differ between the two runs)
  const auto fromFile = runFrach2({"Discretization/Particles=File", "Discretization/Particle file=" + path,
                                   "Operator/Type=FFT", "Case 2 steady/Preconditioner=Block Jacobi",
                                   "Case 2 steady/Belos/Convergence Tolerance=1e-13"});
  const auto dense = runFrach2({"Discretization/Nx=21", "Case 2 steady/Preconditioner=Block Jacobi",
                                "Case 2 steady/Belos/Convergence Tolerance=1e-13"});
  EXPECT_NEAR(fromFile.summary.number("u_origin"), dense.summary.number("u_origin"),
              1e-9 * std::abs(dense.summary.number("u_origin")));
}

// frach2's Operator check (exact kernel sums on sampled rows) with the FFT operator at Nx = 321
// (N = 103,041): exact to rounding where Dense would need 85 GB.
TEST(FFTOperatorMpi, OperatorCheckIsExactAtNx321) {
  const auto out = runFrach2({"Problem=Operator check", "Discretization/Nx=321", "Operator/Type=FFT",
                              "Operator check/Sample fraction=0.001"});
  EXPECT_GE(out.summary.number("sampled_rows"), 100);
  EXPECT_LT(out.summary.number("relative_error"), 1e-13);
  EXPECT_EQ(out.summary.number("N"), 321 * 321);
}

}  // namespace
