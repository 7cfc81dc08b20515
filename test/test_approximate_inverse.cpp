// The approximate-inverse preconditioner (Tpetra, Ifpack2 life cycle) in Belos CG on -A,
// on any number of ranks: fewer iterations than without, the same answer as the dense
// operator's solve, and its bad input.
#include "FracH2_ApproximateInverse_decl.hpp"
#include "FracH2_BelosSolve.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_FractionalSystem.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_H2Slice.hpp"
#include "FracH2_ParticleSet.hpp"
#include "FracH2_TreePartition.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

namespace {
using namespace frach2;
using H2Op = H2Operator<double, int, long long, Node>;
using Dense = DenseOperator<double, int, long long, Node>;
using Inverse = ApproximateInverse<double, int, long long, Node>;

struct Fixture {
  ParticleSet ps;
  Teuchos::RCP<const map_type> map;
  Teuchos::RCP<H2Op> h2;
  Teuchos::RCP<Dense> dense;
  std::shared_ptr<const H2Matrix<HostDevice>> K;
  explicit Fixture(ParticleSet p, Teuchos::RCP<const Teuchos::Comm<int>> comm = Tpetra::getDefaultComm(),
                   bool withDense = true)
      : ps(std::move(p)), map(Teuchos::rcp(new map_type(ps.size(), 0, comm))) {
    const DDKernel<> k(2, 1.5, 2 * ps.spacing);
    H2Params hp;
    hp.cheb_points = 10;
    hp.min_gap = 4 * 2 * ps.spacing;
    K = std::make_shared<const H2Matrix<HostDevice>>(buildH2Matrix<HostDevice>(ps.coords.data(), ps.size(), 2, k, hp));
    h2 = Teuchos::rcp(new H2Op(map, K, ps.volumes));
    if (!withDense) return;
    const int d = 2;
    dense = Teuchos::rcp(new Dense(map, [&](long long i, double* row) {
      for (long long j = 0; j < ps.size(); ++j) row[j] = k(&ps.coords[d * i], &ps.coords[d * j]) * ps.volumes[j];
    }));
  }
};

// max |P1 x - P2 x| and max |P2 x| over every rank for x_i = cos(0.37 i + c), c = 0, 1, 2 (P1
// on map1, P2 on map2: the same global indices, any two distributions).  Collective over map1's Comm.
std::pair<double, double> applyDifference(const Inverse& P1, const Teuchos::RCP<const map_type>& map1, const Inverse& P2,
                                          const Teuchos::RCP<const map_type>& map2) {
  multivector_type X(map1, 3), Y(map1, 3), Xs(map2, 3), Ys(map2, 3);
  auto fill = [](multivector_type& V) {
    auto v = V.getLocalViewHost(Tpetra::Access::OverwriteAll);
    for (std::size_t i = 0; i < V.getMap()->getNodeNumElements(); ++i)
      for (int c = 0; c < 3; ++c) v(i, c) = std::cos(0.37 * V.getMap()->getGlobalElement(i) + c);
  };
  fill(X);
  fill(Xs);
  P1.apply(X, Y);
  P2.apply(Xs, Ys);
  double diff = 0, scale = 0;
  {
    auto y = Y.getLocalViewHost(Tpetra::Access::ReadOnly);
    auto ys = Ys.getLocalViewHost(Tpetra::Access::ReadOnly);
    for (std::size_t i = 0; i < map1->getNodeNumElements(); ++i) {
      const auto j = map2->getLocalElement(map1->getGlobalElement(i));
      for (int c = 0; c < 3; ++c) diff = std::max(diff, std::abs(y(i, c) - ys(j, c)));
    }
    for (std::size_t j = 0; j < map2->getNodeNumElements(); ++j)
      for (int c = 0; c < 3; ++c) scale = std::max(scale, std::abs(ys(j, c)));
  }
  double worst = 0, top = 0;
  Teuchos::reduceAll(*map1->getComm(), Teuchos::REDUCE_MAX, diff, Teuchos::outArg(worst));
  Teuchos::reduceAll(*map1->getComm(), Teuchos::REDUCE_MAX, scale, Teuchos::outArg(top));
  return {worst, top};
}

// CG to 1e-10 on -A U = 1 (Case 2's operator on a 32 x 32 grid of [-4, 4]^2).
TEST(ApproximateInverseMpi, PreconditionsCGAndKeepsTheAnswer) {
  Fixture S(makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {32, 32, 1}));
  auto P = Teuchos::rcp(new Inverse(S.h2));
  Teuchos::ParameterList pl;
  pl.set("Order", 8).set("Regularization", 1e-3).set("Iterations", 5).set("Residual tolerance", 0.5);
  P->setParameters(pl);
  P->initialize();
  P->compute();
  EXPECT_LT(P->stats().final_residual, 0.5);
  auto B = Teuchos::rcp(new multivector_type(S.map, 1));
  B->putScalar(1.0);
  Teuchos::ParameterList belos;
  belos.set("Convergence Tolerance", 1e-10).set("Maximum Iterations", 20000);
  auto solve = [&](const Teuchos::RCP<const operator_type>& A, const Teuchos::RCP<const operator_type>& M,
                   Teuchos::RCP<multivector_type>& X) {
    X = Teuchos::rcp(new multivector_type(S.map, 1));
    X->putScalar(0.0);
    return solveWithBelos(A, M, B, X, "CG", belos);
  };
  Teuchos::RCP<multivector_type> Xp, Xn, Xd;
  const SolveResult rp = solve(negatedOperator(S.h2), P, Xp);
  const SolveResult rn = solve(negatedOperator(S.h2), Teuchos::null, Xn);
  const SolveResult rd = solve(negatedOperator(S.dense), P, Xd);  // the dense operator, same preconditioner
  std::printf("  CG iterations: none %d, approximate inverse %d (dense operator %d)\n", rn.iterations, rp.iterations,
              rd.iterations);
  EXPECT_TRUE(rp.converged && rn.converged && rd.converged);
  EXPECT_LT(5 * rp.iterations, rn.iterations);
  // the preconditioner does not move the answer: H2 solve vs dense solve (the operators
  // differ by ~1e-8, amplified by the condition number ~1e6)
  Teuchos::Array<double> nd(1), ne(1);
  Xd->norm2(nd());
  Xp->update(-1.0, *Xd, 1.0);
  Xp->norm2(ne());
  EXPECT_LT(ne[0] / nd[0], 2e-3);
  Xn->update(-1.0, *Xd, 1.0);
  Xn->norm2(ne());
  EXPECT_LT(ne[0] / nd[0], 2e-3);
}

// The inverse is applied distributed (each rank its part of X, halo exchanges only): its
// products on this run's ranks equal those of the same inverse on one rank (a communicator of
// each rank's own) to 1e-13, and each rank stores less than the whole inverse.
TEST(ApproximateInverseMpi, AppliesTheSameOnAnyNumberOfRanks) {
  const auto comm = Tpetra::getDefaultComm();
  const auto self = comm->split(comm->getRank(), 0);
  const ParticleSet grid = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {28, 28, 1});
  Fixture D(grid, comm, false), S(grid, self, false);
  Teuchos::ParameterList pl;
  pl.set("Order", 8).set("Regularization", 1e-3).set("Iterations", 3);
  Inverse Pd(D.map, D.K, D.ps.volumes), Ps(S.map, S.K, S.ps.volumes);
  for (Inverse* P : {&Pd, &Ps}) {
    P->setParameters(pl);
    P->compute();
  }
  EXPECT_EQ(Pd.stats().final_residual, Ps.stats().final_residual);  // the same iterations on every rank
  const auto [worst, scale] = applyDifference(Pd, D.map, Ps, S.map);
  const double allRanks = static_cast<double>(Pd.storedBytesAllRanks());  // (collective)
  const double oneRank = static_cast<double>(Ps.storedBytesAllRanks());
  if (comm->getRank() == 0)
    std::printf("  %d ranks vs one: max |difference| %.3g of max |X_inv x| %.3g; inverse stored %.3f MB in all, "
              "%.3f MB on one rank\n", comm->getSize(), worst, scale, allRanks / 1e6, oneRank / 1e6);
  EXPECT_LE(worst, 1e-13 * scale);
  EXPECT_GT(scale, 0);
  if (comm->getSize() > 1)
    EXPECT_LT(Pd.distributedInverse().exchangeStats().stored_bytes, oneRank);
  EXPECT_GE(allRanks, oneRank);  // (the parts overlap at their boundaries)
}

// Built distributed from this rank's part of K (each rank samples and compresses its part of
// every iterate, the products through the parts' applies and exchanges): the same iterations
// and residual estimates as the build from the whole K on one rank, products equal to the
// iterates' tolerance, and each rank holds less than the whole inverse.  (On one rank the part
// is the whole matrix: the same build.)
TEST(ApproximateInverseMpi, BuiltDistributedMatchesTheOneRankBuild) {
  const auto comm = Tpetra::getDefaultComm();
  const auto self = comm->split(comm->getRank(), 0);
  const ParticleSet grid = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {28, 28, 1});
  Fixture D(grid, comm, false), S(grid, self, false);
  const int P = comm->getSize();
  const TreePartition partition = partitionTree(D.K->clusterTree(), P);
  auto slice = [&](const TreePartition& tp) {
    return P == 1 ? D.K : std::make_shared<const H2Matrix<HostDevice>>(sliceH2Matrix(*D.K, tp, comm->getRank()));
  };
  std::shared_ptr<const H2Matrix<HostDevice>> part = slice(partition);
  Teuchos::ParameterList pl;
  pl.set("Order", 8).set("Regularization", 1e-3).set("Iterations", 3);
  if (P > 1) {
    ASSERT_FALSE(part->share().whole());
    // 2 and 4 ranks split this tree at or above its top coupling level; 3 ranks (a balanced
    // split lies deeper) are refused by name, on every rank alike ...
    const bool applies = distributedInverseApplies(*part);
    EXPECT_EQ(applies, P != 3);
    if (!applies) {
      Inverse Pr(D.map, part, D.ps.volumes);
      Pr.setParameters(pl);
      try {
        Pr.compute();
        ADD_FAILURE() << "compute() on a part split below the top coupling level did not throw";
      } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("split level"), std::string::npos) << e.what();
      }
      // ... and built from the parts of a coarser split at or above that level (what
      // createApproximateInverse does), applied from the operator's map by Import
      const BlockTree& B = D.K->blockTree();
      ASSERT_TRUE(splitsAtOrAboveTopCoupling(D.K->clusterTree(), B, P));
      const TreePartition coarse = partitionTree(D.K->clusterTree(), B, P, PartitionRule::AtOrAboveTopCoupling);
      EXPECT_LE(coarse.level, topCouplingLevel(B));
      EXPECT_LT(coarse.level, partition.level);
      part = slice(coarse);
      ASSERT_TRUE(distributedInverseApplies(*part));
    }
  }
  Inverse Pd(D.map, part, D.ps.volumes), Ps(S.map, S.K, S.ps.volumes);
  for (Inverse* P : {&Pd, &Ps}) {
    P->setParameters(pl);
    P->compute();
  }
  ASSERT_EQ(Pd.stats().iterations.size(), Ps.stats().iterations.size());
  for (std::size_t k = 0; k < Ps.stats().iterations.size(); ++k) {
    EXPECT_NEAR(Pd.stats().iterations[k].residual, Ps.stats().iterations[k].residual,
                1e-3 * Ps.stats().iterations[k].residual) << "iteration " << k + 1;
    EXPECT_EQ(Pd.stats().iterations[k].max_rank_per_level.size(), Ps.stats().iterations[k].max_rank_per_level.size());
  }
  EXPECT_LT(Ps.stats().final_residual, 1.0);
  const auto [worst, scale] = applyDifference(Pd, D.map, Ps, S.map);
  const double allRanks = static_cast<double>(Pd.storedBytesAllRanks());  // (collective)
  const double oneRank = static_cast<double>(Ps.storedBytesAllRanks());
  if (comm->getRank() == 0)
    std::printf("  built on %d ranks vs one: residual %.6g vs %.6g; max |difference| %.3g of max |X_inv x| %.3g; "
                "inverse stored %.3f MB in all, %.3f MB on one rank\n",
                comm->getSize(), Pd.stats().final_residual, Ps.stats().final_residual, worst, scale, allRanks / 1e6,
                oneRank / 1e6);
  EXPECT_GT(scale, 0);
  EXPECT_LE(worst, 1e-4 * scale);
  if (comm->getSize() > 1) EXPECT_LT(Pd.distributedInverse().exchangeStats().stored_bytes, oneRank);
}

// The time-to-solution rule reads timings, which differ between ranks; they are agreed, so
// every rank stops at the same iterate (else the parts would come from different iterates).
TEST(ApproximateInverseMpi, TimeToSolutionStopsAtTheSameIterateOnEveryRank) {
  const auto comm = Tpetra::getDefaultComm();
  Fixture D(makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {28, 28, 1}), comm, false);
  Teuchos::ParameterList pl;
  // (Residual tolerance 0: only the rule can stop it before Iterations)
  pl.set("Order", 4).set("Regularization", 1e-3).set("Iterations", 8).set("Residual tolerance", 0.0)
      .set("Time-to-solution solves", 20);
  Inverse P(D.map, D.K, D.ps.volumes);
  P.setParameters(pl);
  P.compute();
  const int mine = static_cast<int>(P.stats().iterations.size());
  int lo = 0, hi = 0;
  Teuchos::reduceAll(*comm, Teuchos::REDUCE_MIN, mine, Teuchos::outArg(lo));
  Teuchos::reduceAll(*comm, Teuchos::REDUCE_MAX, mine, Teuchos::outArg(hi));
  if (comm->getRank() == 0)
    std::printf("  %d ranks: %d iterations (stopped for time: %d), residual %.3f\n", comm->getSize(), mine,
                static_cast<int>(P.stats().stopped_for_time), P.stats().final_residual);
  EXPECT_EQ(lo, hi);
  int stopped = 0;
  Teuchos::reduceAll(*comm, Teuchos::REDUCE_MIN, static_cast<int>(P.stats().stopped_for_time), Teuchos::outArg(stopped));
  EXPECT_EQ(stopped, 1) << "every rank stopped for time to solution";
  EXPECT_LT(mine, 8);
  EXPECT_LT(P.stats().final_residual, 1.0);
}

TEST(ApproximateInverseMpi, BadInput) {
  Fixture S(makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {12, 12, 1}));
  auto expectError = [](const std::function<void()>& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "accepted; expected an error naming " << needle;
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  Inverse P(S.h2);
  Teuchos::ParameterList bad;
  bad.set("Ordr", 8);
  expectError([&] { P.setParameters(bad); }, "Ordr");
  Teuchos::ParameterList neg;
  neg.set("Regularization", -1e-3);
  expectError([&] { P.setParameters(neg); }, "Regularization");
  Teuchos::ParameterList order;
  order.set("Order", 1);
  expectError([&] { P.setParameters(order); }, "Order");
  Teuchos::ParameterList tol;
  tol.set("Iterate tolerance", 0.0);
  expectError([&] { P.setParameters(tol); }, "Iterate tolerance");
  Teuchos::ParameterList bs;
  bs.set("Sample block size", 0);
  expectError([&] { P.setParameters(bs); }, "Sample block size");
  multivector_type X(S.map, 1), Y(S.map, 1);
  expectError([&] { P.apply(X, Y); }, "before compute");
  // non-uniform volumes: -A is not symmetric
  ParticleSet ps = S.ps;
  ps.volumes[3] *= 2;
  const DDKernel<> k(2, 1.5, 2 * ps.spacing);
  auto K = std::make_shared<const H2Matrix<HostDevice>>(buildH2Matrix<HostDevice>(ps.coords.data(), ps.size(), 2, k, H2Params{}));
  auto h2 = Teuchos::rcp(new H2Op(S.map, K, ps.volumes));
  Inverse Q(h2);
  expectError([&] { Q.initialize(); }, "GMRES");
  // the whole matrix, the right sizes
  expectError([&] { Inverse R(S.map, nullptr, S.ps.volumes); }, "null");
  std::vector<double> shortV(S.ps.volumes.begin(), S.ps.volumes.end() - 1);
  expectError([&] { Inverse R(S.map, S.K, shortV); }, "volumes");
  const Teuchos::RCP<const H2Op> none;
  expectError([&] { Inverse R(none); }, "null");
}

}  // namespace
