// The H2 Tpetra operator against the dense reference operator, on any number of ranks:
// accuracy, multi-vector apply, alpha/beta semantics, map checks, and frach2 runs with
// Operator/Type = H2.
#include "FracH2_AppParameters.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_ParticleSet.hpp"
#include "FracH2_Problems.hpp"
#include "FracH2_TreeMap.hpp"
#include "test_run_frach2.hpp"

#include <Tpetra_Core.hpp>
#include <Tpetra_Import.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <sstream>

namespace {
using namespace frach2;
using Dense = DenseOperator<double, int, long long, Node>;
using H2Op = H2Operator<double, int, long long, Node>;

struct Pair {
  ParticleSet ps;
  DDKernel<> k;
  Teuchos::RCP<const map_type> map;
  Teuchos::RCP<Dense> dense;
  Teuchos::RCP<H2Op> h2;
  Pair(ParticleSet p, double alpha, int m)
      : ps(std::move(p)), k(ps.dim, alpha, 2 * ps.spacing),
        map(Teuchos::rcp(new map_type(ps.size(), 0, Tpetra::getDefaultComm()))) {
    const int d = ps.dim;
    dense = Teuchos::rcp(new Dense(map, [&](long long i, double* row) {
      for (long long j = 0; j < ps.size(); ++j) row[j] = k(&ps.coords[d * i], &ps.coords[d * j]) * ps.volumes[j];
    }));
    H2Params hp;
    hp.cheb_points = m;
    auto K = std::make_shared<const H2Matrix<HostDevice>>(buildH2Matrix<HostDevice>(ps.coords.data(), ps.size(), d, k, hp));
    h2 = Teuchos::rcp(new H2Op(map, K, ps.volumes));
  }
  void fill(multivector_type& X) const {
    auto v = X.getLocalViewHost(Tpetra::Access::OverwriteAll);
    for (std::size_t i = 0; i < map->getNodeNumElements(); ++i)
      for (std::size_t c = 0; c < X.getNumVectors(); ++c)
        v(i, c) = std::cos(0.11 * map->getGlobalElement(i) + 1.7 * c);
  }
  double relativeError(int nv) const {
    multivector_type X(map, nv), Yd(map, nv), Yh(map, nv);
    fill(X);
    dense->apply(X, Yd);
    h2->apply(X, Yh);
    Teuchos::Array<double> nd(nv), ne(nv);
    Yd.norm2(nd());
    Yh.update(-1.0, Yd, 1.0);
    Yh.norm2(ne());
    double worst = 0;
    for (int c = 0; c < nv; ++c) worst = std::max(worst, ne[c] / nd[c]);
    return worst;
  }
};

// The tree Map (whole subtrees per rank) gives the same products as the default contiguous Map,
// on any number of ranks: the same global rows, compared after an Import into one Map.
TEST(H2OperatorMpi, TreeMapGivesTheSameProduct) {
  const ParticleSet ps = makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {60, 60, 1});
  const DDKernel<> k(2, 1.5, 2 * ps.spacing);
  H2Params hp;
  auto K = std::make_shared<const H2Matrix<HostDevice>>(buildH2Matrix<HostDevice>(ps.coords.data(), ps.size(), 2, k, hp));
  const auto comm = Tpetra::getDefaultComm();
  TreePartition part;
  const auto treeMap = makeTreeMap<int, long long, Node>(K->clusterTree(), comm, &part);
  const auto plainMap = Teuchos::rcp(new map_type(ps.size(), 0, comm));
  EXPECT_EQ(treeMap->getGlobalNumElements(), static_cast<Tpetra::global_size_t>(ps.size()));
  EXPECT_EQ(static_cast<long long>(treeMap->getNodeNumElements()), part.numPoints(comm->getRank()));
  // this rank's points are whole subtrees: its rows are one cluster-order range
  for (std::size_t i = 0; i < treeMap->getNodeNumElements(); ++i)
    EXPECT_EQ(K->clusterTree().iperm()[treeMap->getGlobalElement(static_cast<int>(i))],
              part.point_begin[comm->getRank()] + static_cast<long long>(i));
  H2Op onTree(treeMap, K, ps.volumes), onPlain(plainMap, K, ps.volumes);
  const int nv = 3;
  auto fill = [](multivector_type& X) {
    auto v = X.getLocalViewHost(Tpetra::Access::OverwriteAll);
    for (std::size_t i = 0; i < X.getMap()->getNodeNumElements(); ++i)
      for (int c = 0; c < static_cast<int>(X.getNumVectors()); ++c)
        v(i, c) = std::cos(0.11 * X.getMap()->getGlobalElement(i) + 1.7 * c);
  };
  multivector_type Xt(treeMap, nv), Yt(treeMap, nv), Xp(plainMap, nv), Yp(plainMap, nv), Ytp(plainMap, nv);
  fill(Xt);
  fill(Xp);
  onTree.apply(Xt, Yt);
  onPlain.apply(Xp, Yp);
  Tpetra::Import<int, long long, Node> toPlain(treeMap, plainMap);
  Ytp.doImport(Yt, toPlain, Tpetra::INSERT);
  Teuchos::Array<double> n(nv), d(nv);
  Yp.norm2(n());
  Ytp.update(-1.0, Yp, 1.0);
  Ytp.norm2(d());
  for (int c = 0; c < nv; ++c) EXPECT_LT(d[c], 1e-14 * n[c]) << "column " << c;
}

// Bad input around the tree Map, on every rank alike (no rank left waiting in a collective):
// more ranks than leaves, and a Map whose global ids are not 0 .. N-1.
TEST(H2OperatorMpi, TreeMapBadInputIsAClearErrorOnEveryRank) {
  const auto comm = Tpetra::getDefaultComm();
  const ParticleSet ps = makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {6, 6, 1});  // 36 points: one leaf
  const DDKernel<> k(2, 1.5, 2 * ps.spacing);
  auto K = std::make_shared<const H2Matrix<HostDevice>>(buildH2Matrix<HostDevice>(ps.coords.data(), ps.size(), 2, k, {}));
  ASSERT_EQ(K->clusterTree().numLeaves(), 1);
  if (comm->getSize() > 1) {
    try {
      makeTreeMap<int, long long, Node>(K->clusterTree(), comm);
      ADD_FAILURE() << "a tree Map for more ranks than leaves";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("only 1 leaves"), std::string::npos) << e.what();
    }
  } else {
    const auto map = makeTreeMap<int, long long, Node>(K->clusterTree(), comm);
    EXPECT_EQ(map->getGlobalNumElements(), 36u);
  }
  // global ids 1 .. N instead of 0 .. N-1
  std::vector<long long> mine;
  for (long long g = comm->getRank(); g < ps.size(); g += comm->getSize()) mine.push_back(g + 1);
  const auto shifted = Teuchos::rcp(new map_type(ps.size(), Teuchos::ArrayView<const long long>(mine.data(), mine.size()), 0, comm));
  try {
    H2Op bad(shifted, K, ps.volumes);
    ADD_FAILURE() << "a Map with global ids 1 .. N accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("0 .. N-1"), std::string::npos) << e.what();
  }
}

TEST(H2OperatorMpi, MatchesDenseOperatorOnAGrid) {
  Pair P(makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {48, 48, 1}), 1.5, 8);
  EXPECT_LT(P.relativeError(1), 1e-6);
  EXPECT_LT(P.relativeError(3), 1e-6);
}

TEST(H2OperatorMpi, MatchesDenseOperatorOnADiskWithVolumes) {
  // ~1,960 points: half-full leaves (33-64 points), where m = 10 interpolation of the DD
  // kernel gives ~1e-5 (see benchmarks/NOTES.md); m = 12 here.
  Pair P(makeDiskGrid(2, 1.0, 50), 1.1, 12);
  EXPECT_LT(P.relativeError(2), 1e-5);
}

TEST(H2OperatorMpi, AlphaBetaAndNaN) {
  Pair P(makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {30, 30, 1}), 1.9, 6);
  multivector_type X(P.map, 2), AX(P.map, 2), Y(P.map, 2), Y2(P.map, 2);
  P.fill(X);
  P.h2->apply(X, AX);
  Y.putScalar(std::numeric_limits<double>::quiet_NaN());
  P.h2->apply(X, Y, Teuchos::NO_TRANS, -3.0, 0.0);
  Y2.putScalar(2.0);
  P.h2->apply(X, Y2, Teuchos::NO_TRANS, 0.5, -1.0);
  auto y = Y.getLocalViewHost(Tpetra::Access::ReadOnly);
  auto y2 = Y2.getLocalViewHost(Tpetra::Access::ReadOnly);
  auto ax = AX.getLocalViewHost(Tpetra::Access::ReadOnly);
  for (std::size_t i = 0; i < P.map->getNodeNumElements(); ++i)
    for (int c = 0; c < 2; ++c) {
      EXPECT_DOUBLE_EQ(y(i, c), -3.0 * ax(i, c));
      EXPECT_NEAR(y2(i, c), -2.0 + 0.5 * ax(i, c), 1e-13 * (2 + std::abs(ax(i, c))));
    }
}

TEST(H2OperatorMpi, MapMismatchIsAClearError) {
  Pair P(makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {20, 20, 1}), 1.5, 4);
  auto other = Teuchos::rcp(new map_type(400, 0, Tpetra::getDefaultComm(), Tpetra::LocallyReplicated));
  multivector_type X(other, 1), Y(P.map, 1);
  if (Tpetra::getDefaultComm()->getSize() == 1) {
    // One rank: a locally replicated map of the same size is the same distribution.
    EXPECT_NO_THROW(P.h2->apply(X, Y));
  } else {
    try {
      P.h2->apply(X, Y);
      FAIL() << "no error";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("H2 operator::apply: input X: map mismatch"), std::string::npos) << e.what();
    }
  }
  auto smaller = Teuchos::rcp(new map_type(399, 0, Tpetra::getDefaultComm()));
  multivector_type X2(smaller, 1);
  EXPECT_THROW(P.h2->apply(X2, Y), std::invalid_argument);
}

using frach2test::runFrach2;

TEST(H2OperatorMpi, OperatorCheckProblemReportsSmallError) {
  const auto out = runFrach2({"Problem=Operator check", "Operator/Type=H2", "Discretization/Nx=64"});
  EXPECT_LT(out.summary.number("relative_error"), 1e-6);
  EXPECT_GT(out.summary.number("operator_details/low_rank_bytes"), 0);
  EXPECT_GT(out.summary.number("operator_details/dense_bytes"), 0);
  EXPECT_EQ(out.summary.number("memory_bytes"),
            out.summary.number("operator_details/low_rank_bytes") + out.summary.number("operator_details/dense_bytes"));
}

TEST(H2OperatorMpi, CompressedOperatorMeetsItsToleranceWithLessMemory) {
  const auto plain = runFrach2({"Problem=Operator check", "Operator/Type=H2", "Discretization/Nx=64"});
  double lastBytes = 0;
  for (const std::string eps : {"1e-6", "1e-4"}) {
    const auto c = runFrach2({"Problem=Operator check", "Operator/Type=H2", "Discretization/Nx=64",
                              "Operator/H2/Compression tolerance=" + eps});
    EXPECT_LE(c.summary.number("relative_error"), 2 * std::stod(eps)) << "eps = " << eps;
    EXPECT_LT(c.summary.number("operator_details/low_rank_bytes"),
              0.5 * plain.summary.number("operator_details/low_rank_bytes"));
    // "before": the interpolation's bytes as one whole matrix holds them; the uncompressed
    // operator's on several ranks: its parts' added (the shared levels above the split and the
    // boundary blocks once per part, so more)
    const double before = c.summary.number("operator_details/compression/low_rank_bytes_before");
    if (Tpetra::getDefaultComm()->getSize() == 1) {
      EXPECT_EQ(before, plain.summary.number("operator_details/low_rank_bytes"));
    } else {
      EXPECT_LT(before, plain.summary.number("operator_details/low_rank_bytes"));
      EXPECT_GT(before, 0.6 * plain.summary.number("operator_details/low_rank_bytes"));
    }
    EXPECT_EQ(c.summary.number("operator_details/compression/tolerance_reached"), 1);
    if (lastBytes > 0) EXPECT_LT(c.summary.number("memory_bytes"), lastBytes);
    lastBytes = c.summary.number("memory_bytes");
  }
}

// The steady solve amplifies operator errors by cond(A) ~ 3.6e6: at Nx = 81 the paper's
// admissibility (eta = 0.8, no minimum gap) with m = 8 gives an operator error far too large
// (frach2 warns; with m = 14, the steady default, 1e-10 since the leaves are point nodes); eta = 0.5
// reproduces the dense reference, and so does eta = 0.8 with a minimum gap of 12 s.
TEST(H2SteadySolve, AccurateOperatorReproducesDenseReferenceAndLooseOneWarns) {
  const double ref = -2.039187830651470e-01;  // case2_dense_summary.csv, nodal, alpha 1.5, Nx 81
  const auto good = runFrach2({"Operator/Type=H2", "Operator/H2/Eta=0.5"});
  EXPECT_NEAR(good.summary.number("u_origin"), ref, 2e-5 * std::abs(ref));
  EXPECT_LT(good.summary.number("operator_details/sampled_relative_error"), 1e-8);
  EXPECT_THROW(good.summary.encoded("warning"), std::out_of_range);
  const auto gap = runFrach2({"Operator/Type=H2", "Operator/H2/Minimum gap=12"});
  EXPECT_NEAR(gap.summary.number("u_origin"), ref, 2e-5 * std::abs(ref));
  EXPECT_THROW(gap.summary.encoded("warning"), std::out_of_range);
  const auto loose =
      runFrach2({"Operator/Type=H2", "Operator/H2/Minimum gap=0", "Operator/H2/Chebyshev points per dimension=8"});
  // (1.5e-7; m = 14: 5e-9 before the point nodes, 1e-10 with them; eta = 0.5: ~4e-10)
  EXPECT_GT(loose.summary.number("operator_details/sampled_relative_error"),
            10 * good.summary.number("operator_details/sampled_relative_error"));
  EXPECT_NE(loose.summary.encoded("warning").find("large for a steady solve"), std::string::npos);
}

TEST(H2OperatorMpi, Case1WithH2MatchesDense) {
  const auto dense = runFrach2({"Problem=Case 1 transient", "Discretization/Nx=41", "Case 1/Time step=0.05"});
  const auto h2 = runFrach2({"Problem=Case 1 transient", "Discretization/Nx=41", "Case 1/Time step=0.05",
                             "Operator/Type=H2"});
  EXPECT_NEAR(h2.summary.number("l1_error"), dense.summary.number("l1_error"), 1e-5 * dense.summary.number("l1_error"));
}

TEST(H2OperatorMpi, Case2SteadyWithH2MatchesDense) {
  // N = 1024: full leaves, operator error ~1e-8, far below lambda_min / lambda_max of -A
  // (an H2 error above that makes -A_H2 indefinite and CG meaningless).
  const auto dense = runFrach2({"Discretization/Nx=32"});
  const auto h2 = runFrach2({"Discretization/Nx=32", "Operator/Type=H2"});
  EXPECT_NEAR(h2.summary.number("u_origin"), dense.summary.number("u_origin"), 1e-5 * std::abs(dense.summary.number("u_origin")));
}

}  // namespace
