// The library's Tpetra API as a Trilinos application uses it: createFractionalSystem (one
// call from particles + ParameterList to -A and a preconditioner) in Belos CG against a
// dense Eigen solve of the same system; the Block Jacobi and diagonal preconditioners
// against their dense definitions; the factory's bad input.  Runs on 1 and 2 ranks.
#include "FracH2_BelosSolve.hpp"
#include "FracH2_BlockJacobi_decl.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_GridFFTOperator_decl.hpp"
#include "FracH2_FractionalSystem.hpp"
#include "FracH2_ParticleSet.hpp"

#include <Eigen/Dense>
#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <utility>

namespace {
using namespace frach2;

constexpr double kAlpha = 1.5;

struct Problem {
  explicit Problem(int nx = 21) : ps(makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {nx, nx, 1})) {}
  explicit Problem(ParticleSet points) : ps(std::move(points)) {}
  ParticleSet ps;
  double s = 2 * ps.spacing;
  Teuchos::RCP<const map_type> map = Teuchos::rcp(new map_type(ps.size(), 0, Tpetra::getDefaultComm()));
  /// The dense -A (the exact kernel; global indices).
  Eigen::MatrixXd negA() const {
    const DDKernel<> k(2, kAlpha, s);
    const auto n = ps.size();
    Eigen::MatrixXd M(n, n);
    for (std::int64_t i = 0; i < n; ++i)
      for (std::int64_t j = 0; j < n; ++j) M(i, j) = -k(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
    return M;
  }
  /// b = -q of the paper's Case 2 (q = exp(-|x|^2/2) / (2 pi)), global.
  Eigen::VectorXd rhs() const {
    Eigen::VectorXd b(ps.size());
    for (std::int64_t i = 0; i < ps.size(); ++i) {
      const double r2 = ps.coords[2 * i] * ps.coords[2 * i] + ps.coords[2 * i + 1] * ps.coords[2 * i + 1];
      b(i) = -std::exp(-0.5 * r2) / (2 * M_PI);
    }
    return b;
  }
  Teuchos::RCP<multivector_type> distributed(const Eigen::VectorXd& v) const {
    auto X = Teuchos::rcp(new multivector_type(map, 1));
    auto h = X->getLocalViewHost(Tpetra::Access::OverwriteAll);
    for (std::size_t i = 0; i < map->getNodeNumElements(); ++i) h(i, 0) = v(map->getGlobalElement(i));
    return X;
  }
  /// The whole vector on every rank.
  Eigen::VectorXd gathered(const multivector_type& X) const {
    Eigen::VectorXd local = Eigen::VectorXd::Zero(ps.size()), all(ps.size());
    auto h = X.getLocalViewHost(Tpetra::Access::ReadOnly);
    for (std::size_t i = 0; i < map->getNodeNumElements(); ++i) local(map->getGlobalElement(i)) = h(i, 0);
    Teuchos::reduceAll(*map->getComm(), Teuchos::REDUCE_SUM, static_cast<int>(ps.size()), local.data(), all.data());
    return all;
  }
};

Teuchos::ParameterList systemParams(const std::string& prec) {
  Teuchos::ParameterList p;
  p.set("Preconditioner", prec);
  return p;
}

SolveResult cg(const FractionalSystem& sys, const Problem& pb, Teuchos::RCP<multivector_type>& X) {
  auto B = pb.distributed(pb.rhs());
  X = Teuchos::rcp(new multivector_type(pb.map, 1));
  X->putScalar(0.0);
  Teuchos::ParameterList bp;
  bp.set("Convergence Tolerance", 1e-10);
  bp.set("Maximum Iterations", 5000);
  return solveWithBelos(sys.negA, sys.preconditioner, B, X, "CG", bp);
}

}  // namespace

// One call with the defaults (steady-solve accuracy, approximate inverse): the CG answer is
// the dense solve's to 1e-6 (the operator error 1e-10 x the amplification ~1e4 at this
// size), and the preconditioners order as they should: approximate inverse < Block Jacobi <
// diagonal in iterations, every one converging to the same u.
TEST(FractionalSystem, DefaultsSolveLikeTheDenseSystem) {
  const Problem pb;
  const Eigen::MatrixXd M = pb.negA();
  const Eigen::VectorXd uref = M.partialPivLu().solve(pb.rhs());
  int its[3] = {0, 0, 0};
  const char* names[3] = {"Approximate inverse", "Block Jacobi", "Diagonal"};
  for (int k = 0; k < 3; ++k) {
    Teuchos::ParameterList p = systemParams(names[k]);
    if (k == 0) p.sublist("Approximate inverse").set("Iterations", 8);  // = 4 of order 16
    const FractionalSystem sys = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, p);
    ASSERT_FALSE(sys.preconditioner.is_null()) << names[k];
    EXPECT_LT(sys.operatorSampledError, 1e-9) << names[k];
    EXPECT_EQ(k == 0, !sys.approximateInverse.is_null());
    Teuchos::RCP<multivector_type> X;
    const SolveResult r = cg(sys, pb, X);
    ASSERT_TRUE(r.converged) << names[k];
    its[k] = r.iterations;
    const Eigen::VectorXd u = pb.gathered(*X);
    const double err = (u - uref).norm() / uref.norm();
    if (pb.map->getComm()->getRank() == 0)
      std::printf("  %s: CG %d iterations, ||u - u_dense|| / ||u_dense|| = %.2e, operator %.2f s, "
                  "preconditioner %.2f s\n", names[k], r.iterations, err, sys.operatorSeconds, sys.preconditionerSeconds);
    EXPECT_LT(err, 1e-6) << names[k];
  }
  EXPECT_LT(its[0], its[1]);
  EXPECT_LT(its[1], its[2]);
  // "None": no preconditioner object.
  const FractionalSystem none = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, systemParams("None"));
  EXPECT_TRUE(none.preconditioner.is_null());
}

// The default, Automatic: one solve on a uniform grid gets the circulant (far fewer CG
// iterations than Block Jacobi at about the same cost per iteration, benchmarks/circulant.md), on a
// disk (no grid: no circulant) Block Jacobi; each says why; many solves get the approximate inverse.
TEST(FractionalSystem, AutomaticChoosesAndSaysWhy) {
  // (41 x 41: at 21 x 21 CG converges superlinearly, far below the CG bound the model uses, and
  // the choice for one solve is a toss-up; here the cheaper per-solve side wins by a clear margin)
  const Problem pb(41);
  Teuchos::ParameterList threeWay;  // (the skeleton factorization's part of the choice: below)
  threeWay.set("Consider skeleton factorization", false);
  const FractionalSystem one = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, threeWay);
  EXPECT_EQ(one.choice.choice, "Circulant") << one.choice.reason;
  EXPECT_TRUE(one.choice.circulant_considered);
  EXPECT_TRUE(one.approximateInverse.is_null());
  ASSERT_FALSE(one.preconditioner.is_null());
  EXPECT_NE(one.preconditioner->description().find("ircul"), std::string::npos) << one.preconditioner->description();
  EXPECT_LT(one.choice.circulantTotal(), one.choice.blockJacobiTotal()) << one.choice.reason;
  EXPECT_NE(one.choice.reason.find("break-even against the circulant"), std::string::npos) << one.choice.reason;
  EXPECT_GT(one.choice.break_even_solves, 1.0);
  EXPECT_TRUE(std::isfinite(one.choice.break_even_solves)) << "many solves must make the inverse pay";
  Teuchos::RCP<multivector_type> X1, X2, X3;
  const SolveResult r1 = cg(one, pb, X1);
  ASSERT_TRUE(r1.converged);
  // the circulant's predicted iterations (its probe's condition estimate) against CG's
  EXPECT_GT(one.choice.circulant_iterations, r1.iterations / 2.0) << one.choice.reason;
  EXPECT_LT(one.choice.circulant_iterations, 2.0 * r1.iterations) << one.choice.reason;
  EXPECT_LT(one.choice.circulant_iterations, one.choice.bj_iterations);
  // The early stops: Block Jacobi's probe stops once it cannot win (its numbers then lower bounds,
  // said so), the 64-column product is not measured for an inverse that loses already at the
  // fastest product, the circulant's probe stops once its prediction settles.
  EXPECT_TRUE(one.choice.bj_probe_stopped) << one.choice.reason;
  EXPECT_GE(one.choice.bj_probe_iterations, kMinimumProbe);
  EXPECT_LT(one.choice.bj_probe_iterations, 30);
  EXPECT_NE(one.choice.reason.find("Block Jacobi >= "), std::string::npos) << one.choice.reason;
  EXPECT_FALSE(one.choice.column_seconds_measured);
  EXPECT_NE(one.choice.reason.find("not measured"), std::string::npos) << one.choice.reason;
  EXPECT_GE(one.choice.circulant_probe_iterations, kMinimumCirculantProbe);
  EXPECT_LE(one.choice.circulant_probe_iterations, 30);
  EXPECT_LT(one.choice.bj_iterations, r1.iterations * 10) << "a lower bound, yet not absurd";

  const Problem disk(makeDiskGrid(2, 4.0, 41));
  const FractionalSystem onDisk = createFractionalSystem(disk.map, disk.ps, kAlpha, disk.s, threeWay);
  EXPECT_EQ(onDisk.choice.choice, "Block Jacobi") << onDisk.choice.reason;
  EXPECT_FALSE(onDisk.choice.circulant_considered);
  EXPECT_NE(onDisk.choice.circulant_note.find("uniform grid"), std::string::npos) << onDisk.choice.circulant_note;
  EXPECT_NE(onDisk.choice.reason.find("circulant left out"), std::string::npos) << onDisk.choice.reason;
  EXPECT_NE(onDisk.choice.reason.find("break-even against Block Jacobi"), std::string::npos) << onDisk.choice.reason;
  // (no circulant to lose against: Block Jacobi's probe runs in full)
  EXPECT_FALSE(onDisk.choice.bj_probe_stopped);
  EXPECT_EQ(onDisk.choice.bj_probe_iterations, 30);

  Teuchos::ParameterList many(threeWay);
  many.set("Number of solves", 1000000);
  const FractionalSystem lots = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, many);
  EXPECT_EQ(lots.choice.choice, "Approximate inverse") << lots.choice.reason;
  EXPECT_FALSE(lots.approximateInverse.is_null());
  // (the inverse may win: its products measured, Block Jacobi's kappa, which its model starts from, in full)
  EXPECT_TRUE(lots.choice.column_seconds_measured);
  EXPECT_FALSE(lots.choice.bj_probe_stopped);
  const SolveResult r2 = cg(lots, pb, X2);
  ASSERT_TRUE(r2.converged);
  EXPECT_LT(r2.iterations, r1.iterations);
  const Eigen::VectorXd u1 = pb.gathered(*X1), u2 = pb.gathered(*X2);
  EXPECT_LT((u1 - u2).norm() / u1.norm(), 1e-6);  // (two CG solves to 1e-10; cond(-A) ~ 1e4 here)
}

// Automatic with the skeleton factorization among its candidates (the default): on a disk (no
// circulant) of ~5,000 points three solves on one rank get it, predicted from the operator's build
// and Block Jacobi's iteration, the reason saying so against Block Jacobi's total; CG then
// converges in far fewer iterations than the probe predicted for Block Jacobi.  On several ranks
// (each builds the whole factorization and applies it replicated, x ranks in its model; Block
// Jacobi's iteration is the rank's share) the choice is whichever total is smaller, said either
// way.  Without it the same problem gets Block Jacobi (AutomaticChoosesAndSaysWhy).
TEST(FractionalSystem, AutomaticChoosesTheSkeletonFactorization) {
  // (81 x 81 on the disk, ~5,000 points, 3 solves: at this size one of Block Jacobi's solves costs
  // about the factorization's predicted construction, a toss-up; three solves make the margin ~2x)
  const Problem disk(makeDiskGrid(2, 4.0, 81));
  Teuchos::ParameterList three;
  three.set("Number of solves", 3);
  const FractionalSystem sys = createFractionalSystem(disk.map, disk.ps, kAlpha, disk.s, three);
  EXPECT_TRUE(sys.choice.skeleton_considered);
  EXPECT_NE(sys.choice.reason.find("skeleton factorization "), std::string::npos) << sys.choice.reason;
  const bool skeletonWins = sys.choice.skeletonTotal() < sys.choice.blockJacobiTotal();
  if (disk.map->getComm()->getSize() == 1) EXPECT_TRUE(skeletonWins) << sys.choice.reason;
  {  // every rank makes the same choice (its inputs are the largest over the ranks)
    const int mine = skeletonWins ? 1 : 0;
    int lo = 0, hi = 0;
    Teuchos::reduceAll(*disk.map->getComm(), Teuchos::REDUCE_MIN, mine, Teuchos::outArg(lo));
    Teuchos::reduceAll(*disk.map->getComm(), Teuchos::REDUCE_MAX, mine, Teuchos::outArg(hi));
    EXPECT_EQ(lo, hi) << sys.choice.reason;
  }
  EXPECT_EQ(sys.choice.choice, skeletonWins ? "Skeleton factorization" : "Block Jacobi") << sys.choice.reason;
  EXPECT_EQ(skeletonWins, sys.choice.reason.rfind("skeleton factorization ", 0) == 0) << sys.choice.reason;
  EXPECT_EQ(skeletonWins, !sys.skeletonFactorization.is_null());
  if (!skeletonWins) return;
  EXPECT_NE(sys.choice.reason.find("against Block Jacobi's"), std::string::npos) << sys.choice.reason;
  ASSERT_FALSE(sys.preconditioner.is_null());
  Teuchos::RCP<multivector_type> X;
  const SolveResult r = cg(sys, disk, X);
  ASSERT_TRUE(r.converged);
  EXPECT_LT(r.iterations, sys.choice.bj_iterations / 5) << sys.choice.reason;
}

// Block Jacobi and Diagonal against their definitions: y = blockdiag(B_tt)^{-1} x with the
// blocks the leaves of a k-d tree ("Block size" points at most), and y = x / diag(-A).
TEST(FractionalSystem, BlockJacobiAndDiagonalMatchTheirDenseDefinitions) {
  const Problem pb;
  const Eigen::MatrixXd M = pb.negA();
  const auto n = pb.ps.size();
  Eigen::VectorXd x(n);
  for (std::int64_t i = 0; i < n; ++i) x(i) = std::sin(0.7 * i) + 0.1;
  auto X = pb.distributed(x);
  // Diagonal
  {
    const FractionalSystem sys = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, systemParams("Diagonal"));
    multivector_type Y(pb.map, 1);
    sys.preconditioner->apply(*X, Y);
    const Eigen::VectorXd y = pb.gathered(Y);
    for (std::int64_t i = 0; i < n; ++i) EXPECT_NEAR(y(i), x(i) / M(i, i), 1e-13 * std::fabs(x(i) / M(i, i)));
  }
  // Block Jacobi with 64-point blocks: the blocks are the leaves of the k-d tree (input
  // order) cut to each rank's rows; their union is every row once, and on each y_t = B_tt^{-1} x_t.
  {
    Teuchos::ParameterList p = systemParams("Block Jacobi");
    p.set("Block size", 64);
    const FractionalSystem sys = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, p);
    multivector_type Y(pb.map, 1);
    sys.preconditioner->apply(*X, Y);
    const Eigen::VectorXd y = pb.gathered(Y);
    ClusterTreeParams tp;
    tp.leaf_size = 64;
    const ClusterTree tree(pb.ps.coords.data(), n, 2, tp);
    // (each rank: its own rows of each leaf -- a leaf cut by the ranks is one block per rank)
    std::int64_t covered = 0;
    for (auto t = ClusterTree::levelBegin(tree.leafLevel()); t < tree.numNodes(); ++t) {
      ASSERT_LE(tree.end(t) - tree.begin(t), 64);
      std::vector<std::int64_t> rows;
      for (auto k = tree.begin(t); k < tree.end(t); ++k)
        if (pb.map->isNodeGlobalElement(tree.perm()[k])) rows.push_back(tree.perm()[k]);
      const auto nt = static_cast<std::int64_t>(rows.size());
      if (nt == 0) continue;
      Eigen::MatrixXd Btt(nt, nt);
      Eigen::VectorXd xt(nt), yt(nt);
      for (std::int64_t a = 0; a < nt; ++a) {
        xt(a) = x(rows[a]);
        yt(a) = y(rows[a]);
        for (std::int64_t b = 0; b < nt; ++b) Btt(a, b) = M(rows[a], rows[b]);
      }
      const Eigen::VectorXd ref = Btt.partialPivLu().solve(xt);
      EXPECT_LT((yt - ref).norm(), 1e-12 * ref.norm()) << "block " << t;
      covered += nt;
    }
    long long mine = covered, all = 0;
    Teuchos::reduceAll(*pb.map->getComm(), Teuchos::REDUCE_SUM, 1, &mine, &all);
    EXPECT_EQ(all, n);
  }
}

// Block Jacobi refuses blocks whose LU factors cannot fit, before allocating anything
// (one block of 60,000 points: 28.8 GB), naming "Block size".
TEST(FractionalSystem, BlockJacobiChecksMemoryFirst) {
  const long long n = 60000;
  auto map = Teuchos::rcp(new map_type(n, 0, Tpetra::getDefaultComm()));
  std::vector<std::vector<long long>> one(1);
  for (long long i = 0; i < n; ++i) one[0].push_back(i);
  bool called = false;
  try {
    BlockJacobiOperator<double, int, long long, Node> P(map, one, [&](long long, long long) {
      called = true;
      return 1.0;
    });
    ADD_FAILURE() << "a 60,000-point block was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("Block size"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("MemAvailable"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(called);
}

// Bad input: each an std::invalid_argument that names what is wrong (on every rank).
TEST(FractionalSystem, BadInputIsNamed) {
  const Problem pb;
  auto expectError = [&](const std::function<void()>& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "accepted; expected an error naming \"" << needle << "\"";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  Teuchos::ParameterList typo;
  typo.set("Preconditoner", std::string("None"));
  expectError([&] { createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, typo); }, "Preconditoner");
  Teuchos::ParameterList bad = systemParams("Jacobi");
  expectError([&] { createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, bad); }, "Jacobi");
  Teuchos::ParameterList eps = systemParams("None");
  eps.sublist("H2").set("Compression tolerance", 2.0);
  expectError([&] { createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, eps); }, "Compression tolerance");
  Teuchos::ParameterList order = systemParams("Approximate inverse");
  order.sublist("Approximate inverse").set("Order", 1);
  expectError([&] { createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, order); }, "Order");
  expectError([&] { createFractionalSystem(pb.map, pb.ps, 2.5, pb.s, systemParams("None")); }, "alpha");
  Teuchos::ParameterList cheb = systemParams("Automatic");
  cheb.sublist("Approximate inverse").set("Polynomial", std::string("Chebyshev"));
  expectError([&] { createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, cheb); }, "Polynomial");
  Teuchos::ParameterList solves = systemParams("Automatic");
  solves.set("Number of solves", 0);
  expectError([&] { createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, solves); }, "Number of solves");
  auto small = Teuchos::rcp(new map_type(pb.ps.size() - 1, 0, pb.map->getComm()));
  expectError([&] { createFractionalSystem(small, pb.ps, kAlpha, pb.s, systemParams("None")); }, "map");
  ParticleSet empty;
  empty.dim = 2;
  expectError([&] { createFractionalSystem(pb.map, empty, kAlpha, pb.s, systemParams("None")); }, "empty");
  ParticleSet nan = pb.ps;
  nan.coords[5] = std::numeric_limits<double>::quiet_NaN();
  expectError([&] { createFractionalSystem(pb.map, nan, kAlpha, pb.s, systemParams("None")); }, "finite");
}

// What nothing stops but the caller must know comes back in FractionalSystem::warnings, and what
// would be silently wrong is refused: an operator that misses its tolerance (m = 3 for 1e-12),
// non-uniform volumes (-A not symmetric: the CG-only choices refused by name, the others warn).
TEST(FractionalSystem, WarningsAndRefusalsReachTheCaller) {
  const Problem pb;
  auto has = [](const std::vector<std::string>& ws, const std::string& needle) {
    for (const auto& w : ws)
      if (w.find(needle) != std::string::npos) return true;
    return false;
  };
  {
    Teuchos::ParameterList p = systemParams("Diagonal");
    p.sublist("H2").set("Chebyshev points per dimension", 3);
    p.sublist("H2").set("Compression tolerance", 1e-12);
    const FractionalSystem sys = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, p);
    EXPECT_GT(sys.operatorSampledError, 2e-12);
    EXPECT_TRUE(has(sys.warnings, "Compression tolerance")) << (sys.warnings.empty() ? "" : sys.warnings[0]);
    const FractionalSystem good = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, systemParams("Diagonal"));
    EXPECT_TRUE(good.warnings.empty()) << good.warnings[0];
  }
  ParticleSet uneven = pb.ps;
  uneven.volumes[5] *= 1.5;
  for (const std::string pc : {"Automatic", "Approximate inverse"}) {
    try {
      createFractionalSystem(pb.map, uneven, kAlpha, pb.s, systemParams(pc));
      ADD_FAILURE() << pc << " accepted non-uniform volumes";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("not uniform"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(pc), std::string::npos) << e.what();
    }
  }
  const FractionalSystem bj = createFractionalSystem(pb.map, uneven, kAlpha, pb.s, systemParams("Block Jacobi"));
  EXPECT_TRUE(has(bj.warnings, "GMRES"));
}


// Preconditioner = Circulant through the library: the Tpetra adapter on a contiguous and on a
// cyclic map (any ranks) applies the engine's P^{-1} exactly (1 and 4 vectors, the gathered
// input), and createFractionalSystem's circulant-preconditioned CG gives the dense solve (Strang:
// in fewer iterations than Block Jacobi); its refusals are named.
TEST(FractionalSystem, CirculantPreconditionerOnAnyMap) {
  const Problem pb(25);
  const DDKernel<> k(2, kAlpha, pb.s);
  const CirculantPreconditioner engine(pb.ps.coords.data(), pb.ps.volumes.data(), pb.ps.size(), 2, k);
  const auto comm = Tpetra::getDefaultComm();
  const GlobalOrdinal n = pb.ps.size();
  std::vector<GlobalOrdinal> cyclic;
  for (GlobalOrdinal g = comm->getRank(); g < n; g += comm->getSize()) cyclic.push_back(g);
  const Teuchos::RCP<const map_type> maps[2] = {
      pb.map, Teuchos::rcp(new map_type(n, cyclic.data(), cyclic.size(), 0, comm))};
  for (const auto& map : maps)
    for (int nv : {1, 4}) {
      const auto P = createCirculantPreconditioner(map, pb.ps, kAlpha, pb.s);
      std::vector<double> X(static_cast<std::size_t>(n * nv)), Y(X.size());
      for (std::size_t i = 0; i < X.size(); ++i) X[i] = std::sin(0.37 * static_cast<double>(i) + 1.0);
      engine.apply(X.data(), n, Y.data(), n, nv);
      multivector_type x(map, nv), y(map, nv);
      {
        auto h = x.getLocalViewHost(Tpetra::Access::OverwriteAll);
        for (std::size_t i = 0; i < map->getNodeNumElements(); ++i)
          for (int c = 0; c < nv; ++c) h(i, c) = X[c * n + map->getGlobalElement(i)];
      }
      y.putScalar(1.0);
      P->apply(x, y, Teuchos::NO_TRANS, 2.0, 0.5);  // y = 0.5 y + 2 P^{-1} x
      double err = 0, ref = 0;
      auto h = y.getLocalViewHost(Tpetra::Access::ReadOnly);
      for (std::size_t i = 0; i < map->getNodeNumElements(); ++i)
        for (int c = 0; c < nv; ++c) {
          const double want = 0.5 + 2.0 * Y[c * n + map->getGlobalElement(i)];
          err = std::max(err, std::abs(h(i, c) - want));
          ref = std::max(ref, std::abs(want));
        }
      EXPECT_LE(err, 1e-13 * ref) << "nv " << nv << (map == pb.map ? " contiguous" : " cyclic");
    }
  // CG: the dense solve's u, fewer iterations than Block Jacobi, for Strang and T. Chan.
  const Eigen::VectorXd uDense = pb.negA().lu().solve(pb.rhs());
  int bjIterations = 0;
  for (const std::string prec : {"Block Jacobi", "Circulant", "Circulant T. Chan"}) {
    Teuchos::ParameterList p = systemParams(prec.rfind("Circulant", 0) == 0 ? "Circulant" : prec);
    if (prec == "Circulant T. Chan") p.set("Circulant type", std::string("T. Chan"));
    const FractionalSystem sys = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, p);
    ASSERT_FALSE(sys.preconditioner.is_null()) << prec;
    Teuchos::RCP<multivector_type> X;
    const SolveResult r = cg(sys, pb, X);
    EXPECT_TRUE(r.converged) << prec;
    const Eigen::VectorXd u = pb.gathered(*X);
    EXPECT_LE((u - uDense).norm(), 1e-6 * uDense.norm()) << prec;
    // (Nx = 25, 4 blocks of 256: Block Jacobi 96, Strang 70, T. Chan 155 -- T. Chan is weak on coarse
    // grids; the Nx = 41 comparison is test_app's CirculantMpi)
    if (prec == "Block Jacobi")
      bjIterations = r.iterations;
    else if (prec == "Circulant")
      EXPECT_LT(r.iterations, bjIterations) << prec << ": " << r.iterations << " vs Block Jacobi's " << bjIterations;
    else
      EXPECT_LT(r.iterations, 3 * bjIterations) << prec << ": " << r.iterations << " vs Block Jacobi's " << bjIterations;
  }
  // Refusals: a disk, unequal volumes, an unknown type.
  auto message = [&](const ParticleSet& ps, const Teuchos::ParameterList& p) {
    try {
      const Teuchos::RCP<const map_type> m = Teuchos::rcp(new map_type(ps.size(), 0, comm));
      createFractionalSystem(m, ps, kAlpha, pb.s, p);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  const ParticleSet disk = makeDiskGrid(2, 4.0, 15);
  std::string msg = message(disk, systemParams("Circulant"));
  EXPECT_NE(msg.find("Preconditioner = Circulant needs a uniform grid of equal volumes"), std::string::npos) << msg;
  ParticleSet uneven = pb.ps;
  uneven.volumes[3] *= 2;
  msg = message(uneven, systemParams("Circulant"));
  EXPECT_NE(msg.find("Preconditioner = Circulant needs a uniform grid of equal volumes"), std::string::npos) << msg;
  Teuchos::ParameterList bad = systemParams("Circulant");
  bad.set("Circulant type", std::string("Chan"));
  msg = message(pb.ps, bad);
  EXPECT_NE(msg.find("Circulant type"), std::string::npos) << msg;
}

// createPreconditioner for an operator that is not an H2 operator (a dense -A, as frach2's
// Operator/Type = Dense gives): Block Jacobi needs nothing more; the approximate inverse and the
// near field build an H2 operator of the kernel from the "H2" sublist themselves (and say how
// long it took); the preconditioned CG gives the dense solve.  Each preconditioner describes itself.
TEST(FractionalSystem, PreconditionersOfADenseOperator) {
  const Problem pb(17);
  const Eigen::MatrixXd M = pb.negA();
  const Eigen::VectorXd uref = M.partialPivLu().solve(pb.rhs());
  using Dense = DenseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  const Teuchos::RCP<const operator_type> negA = Teuchos::rcp(new Dense(pb.map, [&](GlobalOrdinal i, double* row) {
    for (std::int64_t j = 0; j < pb.ps.size(); ++j) row[j] = M(i, j);
  }));
  for (const std::string prec : {"Block Jacobi", "Approximate inverse", "Ifpack2", "Circulant"}) {
    FractionalSystem sys;
    sys.negA = negA;  // (sys.A stays null: no H2 operator given)
    Teuchos::ParameterList p = systemParams(prec);
    p.set("Block size", 64);
    p.set("Circulant type", std::string("T. Chan"));  // (Strang's is indefinite on so coarse a grid)
    createPreconditioner(sys, pb.ps, kAlpha, pb.s, p);
    ASSERT_FALSE(sys.preconditioner.is_null()) << prec;
    EXPECT_TRUE(sys.A.is_null()) << prec;
    const bool needsH2 = prec == "Approximate inverse" || prec == "Ifpack2";
    EXPECT_EQ(sys.preconditionerSourceSeconds > 0, needsH2) << prec;
    EXPECT_EQ(sys.preconditionerBlocks > 0, prec == "Block Jacobi") << prec;
    Teuchos::RCP<multivector_type> X;
    const SolveResult r = cg(sys, pb, X);
    ASSERT_TRUE(r.converged) << prec;
    const Eigen::VectorXd u = pb.gathered(*X);
    EXPECT_LT((u - uref).norm(), 1e-6 * uref.norm()) << prec;  // (CG to 1e-10 times cond(-A))
    const std::string d = sys.preconditioner->description();
    const std::string want = prec == "Block Jacobi"          ? "frach2::BlockJacobiOperator: N = 289"
                             : prec == "Approximate inverse" ? "N = 289"
                             : prec == "Circulant"           ? "frach2::CirculantOperator: N = 289"
                                                             : "Ifpack2";
    EXPECT_NE(d.find(want), std::string::npos) << prec << ": " << d;
  }
  // The FFT operator describes itself too.
  const DDKernel<> k(2, kAlpha, pb.s);
  const auto engine = std::make_shared<const ToeplitzGridOperator>(pb.ps.coords.data(), pb.ps.volumes.data(),
                                                                   pb.ps.size(), 2, k, "test");
  const FFTOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node> fft(pb.map, engine);
  const std::string d = fft.description();
  EXPECT_NE(d.find("frach2::FFTOperator: N = 289"), std::string::npos) << d;
  EXPECT_NE(d.find("17 x 17"), std::string::npos) << d;
  // Neither operator given: named.
  FractionalSystem empty;
  try {
    createPreconditioner(empty, pb.ps, kAlpha, pb.s, systemParams("Block Jacobi"));
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("the operator is null"), std::string::npos) << e.what();
  }
}


// "Hierarchical factorization": on a 41 x 41 grid, CG reaches the dense solution (1e-6) in far
// fewer iterations than with Block Jacobi, the factorization is reported (stats, description),
// and bad input is named: a parameter out of range, non-uniform volumes.  On every rank alike
// (built whole; the apply keeps each rank's rows).
TEST(FractionalSystem, HierarchicalFactorizationPreconditions) {
  const Problem pb(41);
  const Eigen::MatrixXd M = pb.negA();
  const Eigen::VectorXd uref = M.partialPivLu().solve(pb.rhs());
  int its[2] = {0, 0};
  const char* names[2] = {"Hierarchical factorization", "Block Jacobi"};
  for (int k = 0; k < 2; ++k) {
    const FractionalSystem sys = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, systemParams(names[k]));
    ASSERT_FALSE(sys.preconditioner.is_null()) << names[k];
    EXPECT_EQ(k == 0, !sys.hierarchicalFactorization.is_null());
    Teuchos::RCP<multivector_type> X;
    const SolveResult r = cg(sys, pb, X);
    ASSERT_TRUE(r.converged) << names[k];
    its[k] = r.iterations;
    const Eigen::VectorXd u = pb.gathered(*X);
    const double err = (u - uref).norm() / uref.norm();
    if (pb.map->getComm()->getRank() == 0)
      std::printf("  %s: CG %d iterations, ||u - u_dense|| / ||u_dense|| = %.2e, preconditioner %.2f s%s%s\n", names[k],
                  r.iterations, err, sys.preconditionerSeconds, k == 0 ? ": " : "",
                  k == 0 ? sys.preconditioner->description().c_str() : "");
    EXPECT_LT(err, 1e-6) << names[k];
    if (k == 0) {
      const auto& st = sys.hierarchicalFactorization->stats();
      EXPECT_GT(st.product_columns, 0);
      EXPECT_GT(st.bytes, 0);
      EXPECT_EQ(st.capped_nodes, 0);
      EXPECT_NE(sys.preconditioner->description().find("Hierarchical factorization: max rank"), std::string::npos);
    }
  }
  EXPECT_LT(3 * its[0], its[1]);
  // bad input, named
  auto expectError = [&](const ParticleSet& ps, const Teuchos::ParameterList& p, const std::string& what) {
    const Problem q(ps);
    try {
      createFractionalSystem(q.map, q.ps, kAlpha, q.s, p);
      ADD_FAILURE() << "no error for " << what;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  Teuchos::ParameterList p = systemParams("Hierarchical factorization");
  p.sublist("Hierarchical factorization").set("Tolerance", 2.0);
  expectError(pb.ps, p, "Tolerance");
  Teuchos::ParameterList p2 = systemParams("Hierarchical factorization");
  p2.sublist("Hierarchical factorization").set("Maximum ranks", 10);
  expectError(pb.ps, p2, "Maximum ranks");
  ParticleSet uneven = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {21, 21, 1});
  uneven.volumes[3] *= 1.5;
  expectError(uneven, systemParams("Hierarchical factorization"), "volumes");
}

// "Skeleton factorization": on a 41 x 41 grid, CG reaches the dense solution (1e-6) in under a
// tenth of Block Jacobi's iterations, the factorization is reported (stats, description), and bad
// input is named: a parameter out of range, a misspelt one, non-uniform volumes.  On every rank
// alike (built whole; the apply keeps each rank's rows).
TEST(FractionalSystem, SkeletonFactorizationPreconditions) {
  const Problem pb(41);
  const Eigen::MatrixXd M = pb.negA();
  const Eigen::VectorXd uref = M.partialPivLu().solve(pb.rhs());
  int its[2] = {0, 0};
  const char* names[2] = {"Skeleton factorization", "Block Jacobi"};
  for (int k = 0; k < 2; ++k) {
    const FractionalSystem sys = createFractionalSystem(pb.map, pb.ps, kAlpha, pb.s, systemParams(names[k]));
    ASSERT_FALSE(sys.preconditioner.is_null()) << names[k];
    EXPECT_EQ(k == 0, !sys.skeletonFactorization.is_null());
    Teuchos::RCP<multivector_type> X;
    const SolveResult r = cg(sys, pb, X);
    ASSERT_TRUE(r.converged) << names[k];
    its[k] = r.iterations;
    const Eigen::VectorXd u = pb.gathered(*X);
    const double err = (u - uref).norm() / uref.norm();
    if (pb.map->getComm()->getRank() == 0)
      std::printf("  %s: CG %d iterations, ||u - u_dense|| / ||u_dense|| = %.2e, preconditioner %.2f s%s%s\n", names[k],
                  r.iterations, err, sys.preconditionerSeconds, k == 0 ? ": " : "",
                  k == 0 ? sys.preconditioner->description().c_str() : "");
    EXPECT_LT(err, 1e-6) << names[k];
    if (k == 0) {
      const auto& st = sys.skeletonFactorization->stats();
      EXPECT_GT(st.bytes, 0);
      EXPECT_EQ(st.repaired_pivots, 0);
      EXPECT_LT(st.root_unknowns, pb.ps.size() / 2);
      EXPECT_NE(sys.preconditioner->description().find("Skeleton factorization: largest skeleton"), std::string::npos);
    }
  }
  EXPECT_LT(10 * its[0], its[1]);
  auto expectError = [&](const ParticleSet& ps, const Teuchos::ParameterList& p, const std::string& what) {
    const Problem q(ps);
    try {
      createFractionalSystem(q.map, q.ps, kAlpha, q.s, p);
      ADD_FAILURE() << "no error for " << what;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  Teuchos::ParameterList p = systemParams("Skeleton factorization");
  p.sublist("Skeleton factorization").set("Tolerance", 2.0);
  expectError(pb.ps, p, "Tolerance");
  Teuchos::ParameterList p2 = systemParams("Skeleton factorization");
  p2.sublist("Skeleton factorization").set("Tolerances", 1e-4);
  expectError(pb.ps, p2, "Tolerances");
  ParticleSet uneven = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {21, 21, 1});
  uneven.volumes[3] *= 1.5;
  expectError(uneven, systemParams("Skeleton factorization"), "volumes");
}
