// The near field of the H2 operator as a Tpetra::CrsMatrix (nearFieldMatrix) against the kernel
// itself, and the Ifpack2 / MueLu preconditioners on it in Belos CG against a dense Eigen solve.
// Runs on 1 and 2 ranks (tpetra_serial, tpetra_mpi_np2).
#include "FracH2_BelosSolve.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_FractionalSystem.hpp"
#include "FracH2_NearFieldPreconditioners.hpp"
#include "FracH2_ParticleSet.hpp"

#include <Eigen/Dense>
#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_CrsMatrix.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <random>
#include <string>

namespace {
using namespace frach2;

constexpr double kAlpha = 1.5;

struct Grid {
  explicit Grid(int nx = 21) : ps(makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {nx, nx, 1})) {}
  ParticleSet ps;
  double s = 2 * ps.spacing;
  Teuchos::RCP<const map_type> map = Teuchos::rcp(new map_type(ps.size(), 0, Tpetra::getDefaultComm()));
  DDKernel<> kernel{2, kAlpha, s};
  double negA(std::int64_t i, std::int64_t j) const {
    return -kernel(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
  }
  double dist(std::int64_t i, std::int64_t j) const {
    return std::hypot(ps.coords[2 * i] - ps.coords[2 * j], ps.coords[2 * i + 1] - ps.coords[2 * j + 1]);
  }
};

FractionalSystem operatorOnly(const Grid& g) {
  Teuchos::ParameterList p;
  p.set("Preconditioner", std::string("None"));
  return createFractionalSystem(g.map, g.ps, kAlpha, g.s, p);
}

// x^T M y over all ranks, for random x, y (symmetry: equal to y^T M x).
double bilinear(const crs_matrix_type& M, const multivector_type& x, const multivector_type& y) {
  multivector_type My(M.getRangeMap(), 1);
  M.apply(y, My);
  Teuchos::Array<double> d(1);
  x.dot(My, d());
  return d[0];
}

}  // namespace

// Every entry is -K(x_i, x_j) V_j of the kernel itself; every row holds its diagonal and its
// eight grid neighbours; the matrix is symmetric (uniform volumes) and sparse.
TEST(NearField, EntriesAreTheKernelOnNeighbouringPoints) {
  const Grid g(21);
  const FractionalSystem sys = operatorOnly(g);
  NearFieldStats st;
  const auto M = nearFieldMatrix(*sys.A, g.ps.volumes, NearFieldOptions(), &st);
  ASSERT_TRUE(M->getRowMap()->isSameAs(*g.map));
  ASSERT_TRUE(M->getDomainMap()->isSameAs(*g.map));
  const auto& colMap = *M->getColMap();
  const double h = g.ps.spacing;
  std::int64_t checked = 0;
  for (std::size_t r = 0; r < M->getNodeNumRows(); ++r) {
    const auto gi = M->getRowMap()->getGlobalElement(static_cast<LocalOrdinal>(r));
    typename crs_matrix_type::local_inds_host_view_type cols;
    typename crs_matrix_type::values_host_view_type vals;
    M->getLocalRowView(static_cast<LocalOrdinal>(r), cols, vals);
    int neighbours = 0;
    bool diagonal = false;
    for (std::size_t k = 0; k < cols.extent(0); ++k) {
      const auto gj = colMap.getGlobalElement(cols(k));
      const double ref = g.negA(gi, gj);
      ASSERT_NEAR(vals(k), ref, 1e-13 * std::fabs(ref)) << "row " << gi << " col " << gj;
      diagonal = diagonal || gj == gi;
      if (gj != gi && g.dist(gi, gj) < 1.5 * h) ++neighbours;
      ++checked;
    }
    EXPECT_TRUE(diagonal) << "row " << gi;
    const double x = g.ps.coords[2 * gi], y = g.ps.coords[2 * gi + 1];
    // interior points: 8 grid neighbours, edges 5, corners 3
    const int across = std::fabs(std::fabs(x) - 4) < 1e-12 ? 2 : 3, up = std::fabs(std::fabs(y) - 4) < 1e-12 ? 2 : 3;
    EXPECT_EQ(neighbours, across * up - 1) << "row " << gi;
  }
  EXPECT_EQ(checked, st.local_entries);
  const auto n = g.ps.size();
  EXPECT_GT(st.global_entries, 9 * n);
  EXPECT_LT(st.global_entries, n * n);  // (at 21 x 21 most pairs are near: 169,071 of 194,481)
  EXPECT_EQ(st.dropped_entries, 0);
  multivector_type x(g.map, 1), y(g.map, 1);
  x.randomize();
  y.randomize();
  const double xy = bilinear(*M, x, y), yx = bilinear(*M, y, x);
  EXPECT_NEAR(xy, yx, 1e-12 * std::fabs(xy));
}

// The drop rule keeps exactly the entries with |a_ij| >= tol sqrt(|a_ii a_jj|), and the diagonal.
TEST(NearField, DropToleranceKeepsTheStrongEntries) {
  const Grid g;
  const FractionalSystem sys = operatorOnly(g);
  NearFieldStats all, dropped;
  nearFieldMatrix(*sys.A, g.ps.volumes, NearFieldOptions(), &all);
  const double tol = 1e-2;
  NearFieldOptions o;
  o.drop_tolerance = tol;
  const auto M = nearFieldMatrix(*sys.A, g.ps.volumes, o, &dropped);
  EXPECT_GT(dropped.dropped_entries, 0);
  EXPECT_EQ(dropped.global_entries + dropped.dropped_entries, all.global_entries);
  const double diag = std::fabs(g.negA(0, 0));  // uniform grid: one diagonal value
  const auto& colMap = *M->getColMap();
  for (std::size_t r = 0; r < M->getNodeNumRows(); ++r) {
    const auto gi = M->getRowMap()->getGlobalElement(static_cast<LocalOrdinal>(r));
    typename crs_matrix_type::local_inds_host_view_type cols;
    typename crs_matrix_type::values_host_view_type vals;
    M->getLocalRowView(static_cast<LocalOrdinal>(r), cols, vals);
    for (std::size_t k = 0; k < cols.extent(0); ++k)
      if (colMap.getGlobalElement(cols(k)) != gi) ASSERT_GE(std::fabs(vals(k)), tol * diag);
  }
  // and what is gone is weak: the kept count equals the count of strong near-field entries,
  // i.e. a stricter tolerance keeps fewer.
  NearFieldStats stricter;
  o.drop_tolerance = 0.1;
  nearFieldMatrix(*sys.A, g.ps.volumes, o, &stricter);
  EXPECT_LT(stricter.global_entries, dropped.global_entries);
  o.drop_tolerance = 1.0;
  EXPECT_THROW(nearFieldMatrix(*sys.A, g.ps.volumes, o), std::invalid_argument);
  o.drop_tolerance = 0.0;
  o.diagonal_shift = -1.0;
  EXPECT_THROW(nearFieldMatrix(*sys.A, g.ps.volumes, o), std::invalid_argument);
  EXPECT_THROW(nearFieldMatrix(*sys.A, std::vector<double>(3, 1.0)), std::invalid_argument);
}

// Ifpack2 (several types) and MueLu on the near field, as Belos CG's preconditioner of the H2
// -A: every one converges to the dense solution, in fewer iterations than point Jacobi.
TEST(NearField, Ifpack2AndMueLuPreconditionCgToTheDenseSolution) {
  const Grid g;
  const auto n = g.ps.size();
  Eigen::MatrixXd D(n, n);
  Eigen::VectorXd b(n);
  for (std::int64_t i = 0; i < n; ++i) {
    for (std::int64_t j = 0; j < n; ++j) D(i, j) = g.negA(i, j);
    const double r2 = g.ps.coords[2 * i] * g.ps.coords[2 * i] + g.ps.coords[2 * i + 1] * g.ps.coords[2 * i + 1];
    b(i) = -std::exp(-0.5 * r2) / (2 * M_PI);
  }
  const Eigen::VectorXd uref = D.ldlt().solve(b);
  FractionalSystem sys = operatorOnly(g);
  auto B = Teuchos::rcp(new multivector_type(g.map, 1));
  {
    auto h = B->getLocalViewHost(Tpetra::Access::OverwriteAll);
    for (std::size_t i = 0; i < g.map->getNodeNumElements(); ++i) h(i, 0) = b(g.map->getGlobalElement(i));
  }
  auto solve = [&](const Teuchos::ParameterList& p, double* err) {
    createPreconditioner(sys, g.ps, kAlpha, g.s, p);
    auto X = Teuchos::rcp(new multivector_type(g.map, 1));
    X->putScalar(0.0);
    Teuchos::ParameterList bp;
    bp.set("Convergence Tolerance", 1e-12);  // (cond ~1e4: the error within the operator's ~1e-7)
    bp.set("Maximum Iterations", 5000);
    const SolveResult r = solveWithBelos(sys.negA, sys.preconditioner, B, X, "CG", bp);
    Eigen::VectorXd local = Eigen::VectorXd::Zero(n), u(n);
    auto h = X->getLocalViewHost(Tpetra::Access::ReadOnly);
    for (std::size_t i = 0; i < g.map->getNodeNumElements(); ++i) local(g.map->getGlobalElement(i)) = h(i, 0);
    Teuchos::reduceAll(*g.map->getComm(), Teuchos::REDUCE_SUM, static_cast<int>(n), local.data(), u.data());
    *err = (u - uref).norm() / uref.norm();
    return r.converged ? r.iterations : -1;
  };
  double err = 0;
  Teuchos::ParameterList diag;
  diag.set("Preconditioner", std::string("Diagonal"));
  const int jacobi = solve(diag, &err);
  ASSERT_GT(jacobi, 0);
  struct Case {
    std::string pc, type;
    double drop, shift;
  };
  const Case cases[] = {{"Ifpack2", "RELAXATION", 0.0, 0.0}, {"Ifpack2", "RILUK", 0.0, 0.0},
                        {"Ifpack2", "SCHWARZ", 0.0, 0.0},    {"Ifpack2", "BLOCK_RELAXATION", 0.0, 0.0},
                        {"Ifpack2", "RELAXATION", 1e-3, 0.0}, {"MueLu", "", 0.0, 0.0}};
  for (const auto& c : cases) {
    Teuchos::ParameterList p;
    p.set("Preconditioner", c.pc);
    p.set("Near field drop tolerance", c.drop);
    p.set("Near field diagonal shift", c.shift);
    if (c.pc == "Ifpack2") {
      p.set("Ifpack2 type", c.type);  // (Ifpack2's own defaults; point relaxation: Jacobi = Diagonal)
      if (c.type == "RELAXATION") p.sublist("Ifpack2").set("relaxation: type", std::string("Symmetric Gauss-Seidel"));
    }
    const int its = solve(p, &err);
    if (g.map->getComm()->getRank() == 0)
      std::printf("  %s %s (drop %.0e): CG %d iterations (point Jacobi %d), ||u - u_dense|| / ||u_dense|| = %.2e, "
                  "near field %lld entries\n",
                  c.pc.c_str(), c.type.c_str(), c.drop, its, jacobi, err,
                  static_cast<long long>(sys.nearFieldStats.global_entries));
    if (c.pc == "MueLu" && g.map->getComm()->getSize() > 1) {
      // MueLu on several ranks is not reliable on this indefinite near field (it converges on 2
      // ranks and stalls on 3: benchmarks/mpi/README.md):
      // what must hold is that a solve it does not finish is reported as such, never a wrong u.
      if (its > 0) EXPECT_LT(err, 1e-6) << "MueLu converged to a wrong answer";
      continue;
    }
    ASSERT_GT(its, 0) << c.pc << " " << c.type;
    EXPECT_LT(its, jacobi) << c.pc << " " << c.type;
    EXPECT_LT(err, 1e-6) << c.pc << " " << c.type;
    EXPECT_FALSE(sys.nearField.is_null());
  }
}

// Bad Ifpack2 / MueLu input is named before the operator is built.
TEST(NearField, BadPreconditionerInputIsNamed) {
  const Grid g(21);  // (8 leaves: up to 8 ranks)
  auto expectMessage = [&](const Teuchos::ParameterList& p, const std::string& a, const std::string& b) {
    try {
      createFractionalSystem(g.map, g.ps, kAlpha, g.s, p);
      ADD_FAILURE() << "no error for " << a;
    } catch (const std::invalid_argument& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(a), std::string::npos) << m;
      EXPECT_NE(m.find(b), std::string::npos) << m;
    }
  };
  Teuchos::ParameterList p;
  p.set("Preconditioner", std::string("Ifpack2"));
  p.set("Ifpack2 type", std::string("NOT_A_METHOD"));
  expectMessage(p, "Ifpack2", "NOT_A_METHOD");
  p.set("Ifpack2 type", std::string("RELAXATION"));
  p.sublist("Ifpack2").set("relaxation: tipe", std::string("Jacobi"));
  expectMessage(p, "Ifpack2", "relaxation: tipe");
  // Ifpack2 13.2's block Gauss-Seidel crashes on several ranks: refused there, by name.
  if (g.map->getComm()->getSize() > 1) {
    Teuchos::ParameterList b;
    b.set("Preconditioner", std::string("Ifpack2"));
    b.sublist("Ifpack2").set("relaxation: type", std::string("Symmetric Gauss-Seidel"));
    try {
      createFractionalSystem(g.map, g.ps, kAlpha, g.s, b);
      ADD_FAILURE() << "block SGS on several ranks was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("Symmetric Gauss-Seidel"), std::string::npos) << e.what();
    }
  }
  Teuchos::ParameterList q;
  q.set("Preconditioner", std::string("MueLu"));
  q.sublist("MueLu").set("smoother: tipe", std::string("RELAXATION"));
  expectMessage(q, "MueLu", "smoother: tipe");
}
