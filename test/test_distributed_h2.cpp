// The distributed H2 operator (each rank holds its part of the matrix, DistributedH2Operator)
// against the replicated one (H2Operator: the whole matrix and the whole input on every rank,
// kept only as this reference) and against one rank, on 1-4 ranks: products to rounding on the default Map and on the
// tree Map, many vectors, alpha/beta, CG iteration counts, memory per rank, bad input on every
// rank alike.
#include "FracH2_BelosSolve.hpp"
#include "FracH2_CommPartExchange.hpp"
#include "FracH2_H2Slice.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_ApproximateInverse_decl.hpp"
#include "FracH2_ParticleSet.hpp"
#include "FracH2_TreeMap.hpp"
#include "test_run_frach2.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

namespace {
using namespace frach2;
using H2Op = H2Operator<double, int, long long, Node>;
using DistH2Op = DistributedH2Operator<double, int, long long, Node>;

struct Operators {
  ParticleSet ps;
  std::shared_ptr<const H2Matrix<HostDevice>> K;
  Operators(ParticleSet p, double alpha, double eps) : ps(std::move(p)) {
    const DDKernel<> k(ps.dim, alpha, 2 * ps.spacing);
    H2Params hp;
    hp.min_gap = 4 * 2 * ps.spacing;
    auto A = buildH2Matrix<HostDevice>(ps.coords.data(), ps.size(), ps.dim, k, hp);
    K = std::make_shared<const H2Matrix<HostDevice>>(eps > 0 ? compress(A, eps) : std::move(A));
  }
};

void fill(multivector_type& X) {
  auto v = X.getLocalViewHost(Tpetra::Access::OverwriteAll);
  for (std::size_t i = 0; i < X.getMap()->getNodeNumElements(); ++i)
    for (int c = 0; c < static_cast<int>(X.getNumVectors()); ++c)
      v(i, c) = std::cos(0.11 * X.getMap()->getGlobalElement(i) + 1.7 * c);
}

// max over columns of ||a - b|| / ||b||
double relDiff(const multivector_type& a, const multivector_type& b) {
  const int nv = static_cast<int>(a.getNumVectors());
  multivector_type d(a, Teuchos::Copy);
  d.update(-1.0, b, 1.0);
  Teuchos::Array<double> nd(nv), nb(nv);
  d.norm2(nd());
  b.norm2(nb());
  double worst = 0;
  for (int c = 0; c < nv; ++c) worst = std::max(worst, nd[c] / nb[c]);
  return worst;
}

/// A deliberately non-symmetric smooth kernel (the compression's non-symmetric path).
struct SkewKernel {
  KOKKOS_INLINE_FUNCTION int dim() const { return 2; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    const double r2 = (x[0] - y[0]) * (x[0] - y[0]) + (x[1] - y[1]) * (x[1] - y[1]);
    return (1.0 + 0.3 * x[0] - 0.2 * y[0]) / (1.0 + 4.0 * r2);
  }
  static constexpr bool is_symmetric = false;
};

/// Max over this rank's rows (cluster order) of |part - whole| / max |whole| of A x for one
/// x (the same on every rank), the part applied with its exchange over `ex`.
template <class M>
double partProductDiff(const M& part, const M& whole, const TreePartition& partition, PartExchange& ex) {
  using MV = typename M::multivector_type;
  const std::int64_t n = whole.numRows();
  MV X("x", n, 2), Zp("zp", n, 2), Zw("zw", n, 2);
  for (std::int64_t i = 0; i < n; ++i)
    for (int v = 0; v < 2; ++v) X(i, v) = std::cos(0.37 * i + 1.3 * v);
  whole.multiplyClusterOrder(X, Zw);
  part.multiplyClusterOrder(X, Zp, partHatExchange(part, partition, ex));
  double worst = 0, scale = 0;
  for (std::int64_t c = 0; c < n; ++c) scale = std::max(scale, std::fabs(Zw(c, 0)));
  for (std::int64_t c = part.share().point_begin; c < part.share().point_end; ++c)
    for (int v = 0; v < 2; ++v) worst = std::max(worst, std::fabs(Zp(c, v) - Zw(c, v)));
  return worst / scale;
}

}  // namespace

// Each rank builds and compresses only its part (buildCompressedH2MatrixPart over the ranks'
// Comm): the same ranks per cluster, the same norm, threshold and error bound as the whole
// build, the part's storage that of the slice of the whole matrix, and products that equal the
// whole matrix's; then as a Tpetra operator against the replicated one.  A symmetric kernel on a
// grid (congruent blocks and bases shared, a refinement pass) and a non-symmetric one on an
// irregular cloud (no refinement pass), with 1 to 4 ranks.
TEST(DistributedH2OperatorMpi, PartsBuiltOnTheirRanksEqualTheWholeBuild) {
  const auto comm = Tpetra::getDefaultComm();
  CommPartExchange ex(comm);
  auto check = [&](const char* what, const ParticleSet& ps, const auto& kernel, const H2Params& hp,
                   const CompressionParams& cp) {
    SCOPED_TRACE(what);
    CompressionStats sw, sp;
    const auto whole = buildCompressedH2Matrix<HostDevice>(ps.coords.data(), ps.size(), ps.dim, kernel, hp, cp, &sw);
    TreePartition partition;
    const auto part = std::make_shared<const H2Matrix<HostDevice>>(buildCompressedH2MatrixPart<HostDevice>(
        ps.coords.data(), ps.size(), ps.dim, kernel, hp, cp, ex, &sp, &partition));
    EXPECT_EQ(part->share().part, comm->getRank());
    EXPECT_EQ(part->share().parts, comm->getSize());
    EXPECT_EQ(part->rankHost(), whole.rankHost());
    EXPECT_NEAR(sp.norm_fro, sw.norm_fro, 1e-12 * sw.norm_fro);
    EXPECT_NEAR(sp.threshold, sw.threshold, 1e-10 * sw.threshold);
    // QR weights: the same numbers to rounding.  Gram weights (the default from 1e-9 up): the
    // squaring amplifies the summation order's rounding in the singular values near tau, so the
    // bound agrees to 1e-3 and the products to 1e-2 eps (with a margin on 2-4 ranks).
    const bool exact = !cp.gramWeights();
    EXPECT_EQ(sp.gram_weights, cp.gramWeights());
    EXPECT_NEAR(sp.error_bound, sw.error_bound, (exact ? 1e-8 : 1e-3) * sw.error_bound + 1e-15);
    EXPECT_EQ(sp.refinement_passes, sw.refinement_passes);
    EXPECT_LE(sp.measured_error, 2 * cp.eps);
    if (comm->getSize() == 1) {
      EXPECT_DOUBLE_EQ(sp.measured_error, sw.measured_error);
      EXPECT_EQ(part->memoryStats().totalBytes(), whole.memoryStats().totalBytes());
    } else {
      // the part stores what the slice of the whole matrix stores, no more
      const auto slice = sliceH2Matrix(whole, partition, comm->getRank());
      const auto a = part->memoryStats(), b = slice.memoryStats();
      EXPECT_EQ(a.dense_bytes, b.dense_bytes);
      EXPECT_EQ(a.basis_bytes, b.basis_bytes);
      EXPECT_EQ(a.transfer_bytes, b.transfer_bytes);
      EXPECT_EQ(a.coupling_bytes, b.coupling_bytes);
      EXPECT_LT(a.totalBytes(), whole.memoryStats().totalBytes());
      EXPECT_NEAR(sp.measured_error, sw.measured_error, 0.05 * sw.measured_error);  // another summation order
    }
    const double diff = partProductDiff(*part, whole, partition, ex);
    if (comm->getRank() == 0)
      std::printf("  %s, %s weights: part vs whole product %.2e, bound %.6e vs %.6e\n", what, exact ? "QR" : "Gram",
                  diff, sp.error_bound, sw.error_bound);
    EXPECT_LE(diff, exact || comm->getSize() == 1 ? 1e-12 : 1e-2 * cp.eps);
    return part;
  };
  {
    const ParticleSet ps = makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {72, 72, 1});
    const DDKernel<> k(2, 1.5, 2 * ps.spacing);
    H2Params hp;
    hp.min_gap = 4 * 2 * ps.spacing;
    CompressionParams cp;
    cp.eps = 1e-7;
    cp.print_warning = false;
    const auto part = check("DD kernel, grid", ps, k, hp, cp);
    {
      // a translation-invariant kernel on a grid: a part too evaluates one coupling block per
      // class of translates among its own rows' blocks, not every block
      CompressionStats st;
      buildCompressedH2MatrixPart<HostDevice>(ps.coords.data(), ps.size(), ps.dim, k, hp, cp, ex, &st);
      EXPECT_GT(st.coupling_blocks_requested, 0);
      EXPECT_LT(st.coupling_blocks_evaluated, st.coupling_blocks_requested / 2);
      if (comm->getRank() == 0)
        std::printf("  DD kernel, grid, this part: %lld of %lld coupling blocks evaluated\n",
                    static_cast<long long>(st.coupling_blocks_evaluated),
                    static_cast<long long>(st.coupling_blocks_requested));
    }
    {
      CompressionParams qr = cp;
      qr.weights = CompressionParams::Weights::Qr;
      check("DD kernel, grid", ps, k, hp, qr);
    }
    // as a Tpetra operator: the products of the replicated operator on the whole build
    const auto whole = std::make_shared<const H2Matrix<HostDevice>>(
        buildCompressedH2Matrix<HostDevice>(ps.coords.data(), ps.size(), ps.dim, k, hp, cp));
    const auto plain = Teuchos::rcp(new map_type(ps.size(), 0, comm));
    H2Op ref(plain, whole, ps.volumes);
    DistH2Op A(plain, part, ps.volumes);
    multivector_type X(plain, 3), Y(plain, 3), Yr(plain, 3);
    fill(X);
    ref.apply(X, Yr);
    A.apply(X, Y);
    EXPECT_LE(relDiff(Y, Yr), 1e-12);
    EXPECT_EQ(A.exchangeStats().stored_bytes, part->memoryStats().totalBytes());
  }
  {
    ParticleSet ps = makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {50, 50, 1});
    for (std::int64_t i = 0; i < ps.size(); ++i) {  // an irregular cloud: the grid, squeezed
      ps.coords[2 * i] = std::copysign(ps.coords[2 * i] * ps.coords[2 * i], ps.coords[2 * i]);
      ps.coords[2 * i + 1] += 0.003 * std::sin(17.0 * i);
    }
    H2Params hp;
    CompressionParams cp;
    cp.eps = 1e-6;
    cp.max_refinement_passes = 0;
    cp.print_warning = false;
    check("non-symmetric kernel, cloud", ps, SkewKernel{}, hp, cp);
    CompressionParams qr = cp;
    qr.weights = CompressionParams::Weights::Qr;
    check("non-symmetric kernel, cloud", ps, SkewKernel{}, hp, qr);
    if (comm->getSize() > 1) {  // with a refinement pass: a clear error on every rank
      cp.max_refinement_passes = 1;
      try {
        buildCompressedH2MatrixPart<HostDevice>(ps.coords.data(), ps.size(), ps.dim, SkewKernel{}, hp, cp, ex);
        ADD_FAILURE() << "no error";
      } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("Maximum refinement passes"), std::string::npos) << e.what();
      }
    }
  }
}

// The same products as the replicated operator, on the default contiguous Map (an Import and
// Export inside apply) and on the tree Map (none), 1 and 5 vectors, a compressed operator on a
// grid and the uncompressed one on a disk with its own volumes; alpha and beta as Tpetra
// defines them (beta = 0 overwrites a NaN).
TEST(DistributedH2OperatorMpi, MatchesTheReplicatedOperator) {
  const auto comm = Tpetra::getDefaultComm();
  for (int which = 0; which < 2; ++which) {
    Operators S(which == 0 ? makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {64, 64, 1}) : makeDiskGrid(2, 1.0, 40), 1.5,
            which == 0 ? 1e-8 : 0.0);
    const auto plain = Teuchos::rcp(new map_type(S.ps.size(), 0, comm));
    const auto tree = makeTreeMap<int, long long, Node>(S.K->clusterTree(), comm);
    H2Op ref(plain, S.K, S.ps.volumes);
    for (const Teuchos::RCP<const map_type>& map : std::vector<Teuchos::RCP<const map_type>>{plain, tree}) {
      DistH2Op A(map, *S.K, S.ps.volumes);
      EXPECT_TRUE(A.treeMap()->isSameAs(*tree));
      for (int nv : {1, 5}) {
        multivector_type Xp(plain, nv), Yp(plain, nv), X(map, nv), Y(map, nv), Yin(plain, nv);
        fill(Xp);
        fill(X);
        ref.apply(Xp, Yp);
        Y.putScalar(std::numeric_limits<double>::quiet_NaN());
        A.apply(X, Y);  // beta = 0: the NaN goes
        Tpetra::Import<int, long long, Node> back(map, plain);
        Yin.doImport(Y, back, Tpetra::INSERT);
        const double d = relDiff(Yin, Yp);
        EXPECT_LE(d, 1e-13) << (which ? "disk" : "grid") << ", " << (map == plain ? "default" : "tree") << " Map, "
                            << nv << " vectors";
        // Y = 2 Y - 0.5 A X = 1.5 A X
        A.apply(X, Y, Teuchos::NO_TRANS, -0.5, 2.0);
        Yin.doImport(Y, back, Tpetra::INSERT);
        Yp.scale(1.5);
        EXPECT_LE(relDiff(Yin, Yp), 1e-13);
        // the exchanges blocking instead of overlapped: the same numbers, to the last bit
        multivector_type Yb(map, nv);
        A.apply(X, Y);
        A.setOverlapExchanges(false);
        A.apply(X, Yb);
        A.setOverlapExchanges(true);
        EXPECT_EQ(relDiff(Yb, Y), 0.0);
      }
      if (comm->getSize() > 1) {
        const auto& st = A.exchangeStats();
        EXPECT_GT(st.halo_points, 0);
        EXPECT_GT(st.halo_coefficients, 0);
        EXPECT_GE(st.point_neighbours, 1);
        EXPECT_LT(st.point_neighbours, comm->getSize());
        // this rank's share of the matrix: well under the whole
        const double whole = static_cast<double>(S.K->memoryStats().totalBytes());
        // (3 ranks: split at level 5 of 7 here (the shallowest balanced split), so the replicated
        // levels above it are a large share at this N)
        EXPECT_LT(st.stored_bytes, (comm->getSize() == 3 ? 0.85 : 1.0 / comm->getSize() + 0.3) * whole);
      } else {
        EXPECT_EQ(A.exchangeStats().halo_points, 0);
      }
    }
  }
}

// -A + c I (c > 0: a well-conditioned SPD operator, so that CG's iteration count is a property
// of the operator and not of the rounding in its ~1,000 iterations on -A alone, which already
// varies with the rank count for the replicated operator).
class ShiftedNegated : public operator_type {
 public:
  ShiftedNegated(Teuchos::RCP<const operator_type> A, double c) : A_(std::move(A)), c_(c) {}
  Teuchos::RCP<const map_type> getDomainMap() const override { return A_->getDomainMap(); }
  Teuchos::RCP<const map_type> getRangeMap() const override { return A_->getRangeMap(); }
  void apply(const multivector_type& X, multivector_type& Y, Teuchos::ETransp mode, double alpha,
             double beta) const override {
    multivector_type AX(Y.getMap(), Y.getNumVectors());
    A_->apply(X, AX, mode);
    AX.update(c_, X, -1.0);  // AX = c X - A X
    Y.update(alpha, AX, beta);
  }

 private:
  Teuchos::RCP<const operator_type> A_;
  double c_;
};

// CG on -A + c I takes the same iterations with either operator (Belos, unpreconditioned, to
// 1e-10), and the solutions agree to CG's tolerance.
TEST(DistributedH2OperatorMpi, CgTakesTheSameIterations) {
  const auto comm = Tpetra::getDefaultComm();
  Operators S(makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {40, 40, 1}), 1.5, 1e-10);
  const auto plain = Teuchos::rcp(new map_type(S.ps.size(), 0, comm));
  auto ref = Teuchos::rcp(new H2Op(plain, S.K, S.ps.volumes));
  auto dist = Teuchos::rcp(new DistH2Op(plain, *S.K, S.ps.volumes));
  auto B = Teuchos::rcp(new multivector_type(plain, 1));
  B->putScalar(1.0);
  Teuchos::ParameterList p;
  p.set("Convergence Tolerance", 1e-10);
  p.set("Maximum Iterations", 500);
  SolveResult r[2];
  Teuchos::RCP<multivector_type> U[2];
  for (int i = 0; i < 2; ++i) {
    U[i] = Teuchos::rcp(new multivector_type(plain, 1));
    const Teuchos::RCP<const operator_type> op =
        i == 0 ? Teuchos::RCP<const operator_type>(ref) : Teuchos::RCP<const operator_type>(dist);
    r[i] = solveWithBelos(Teuchos::rcp(new ShiftedNegated(op, 2.0)), Teuchos::null, B, U[i], "CG", p);
    EXPECT_TRUE(r[i].converged);
  }
  EXPECT_EQ(r[0].iterations, r[1].iterations);
  std::printf("CG to 1e-10 on %d ranks: %d and %d iterations\n", comm->getSize(), r[0].iterations, r[1].iterations);
  EXPECT_LE(relDiff(*U[1], *U[0]), 1e-9);
  EXPECT_GT(r[0].iterations, 10);
  EXPECT_LT(r[0].iterations, 150);
}

// Bad input, the same clear error on every rank (no rank left in a collective): global ids
// that are not 0 .. N-1, sizes that differ, more ranks than leaves, X on another Map.
TEST(DistributedH2OperatorMpi, BadInputIsAClearErrorOnEveryRank) {
  const auto comm = Tpetra::getDefaultComm();
  Operators S(makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {30, 30, 1}), 1.5, 0.0);
  std::vector<long long> mine;
  for (long long g = comm->getRank(); g < S.ps.size(); g += comm->getSize()) mine.push_back(g + 1);
  const auto shifted =
      Teuchos::rcp(new map_type(S.ps.size(), Teuchos::ArrayView<const long long>(mine.data(), mine.size()), 0, comm));
  auto expectError = [](const std::function<void()>& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "no error, expected one naming '" << needle << "'";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expectError([&] { DistH2Op bad(shifted, *S.K, S.ps.volumes); }, "0 .. N-1");
  const auto plain = Teuchos::rcp(new map_type(S.ps.size(), 0, comm));
  std::vector<double> short_volumes(S.ps.volumes.begin(), S.ps.volumes.end() - 1);
  expectError([&] { DistH2Op bad(plain, *S.K, short_volumes); }, "volumes");
  DistH2Op A(plain, *S.K, S.ps.volumes);
  const auto other = Teuchos::rcp(new map_type(S.ps.size() + 1, 0, comm));
  multivector_type X(other, 1), Y(plain, 1);
  expectError([&] { A.apply(X, Y); }, "map mismatch");
  // the same sizes, another order of the global indices (the tree Map): named as such
  const auto tree = makeTreeMap<int, long long, Node>(S.K->clusterTree(), comm);
  multivector_type Xt(tree, 1);
  expectError([&] { A.apply(Xt, Y); },
              tree->getNodeNumElements() == plain->getNodeNumElements() ? "another order" : "map mismatch");
  // 36 points: one leaf, so more than one rank is too many
  Operators T(makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {6, 6, 1}), 1.5, 0.0);
  const auto small = Teuchos::rcp(new map_type(T.ps.size(), 0, comm));
  if (comm->getSize() > 1)
    expectError([&] { DistH2Op bad(small, *T.K, T.ps.volumes); }, "leaves");
  else
    EXPECT_NO_THROW(DistH2Op ok(small, *T.K, T.ps.volumes));
}

// frach2's problems give the same answers on this run's ranks (1-4 in CI) as on one rank (each
// rank runs the 1-rank reference on a communicator of its own): Case 1 (RK4 with the H2
// operator, compressed, and the interpolation uncompressed: both built as parts), Case 2 steady
// with block Jacobi and with the approximate inverse (built from the whole matrix, applied
// distributed) -- the same L1 error, the same CG iterations (+-1), u(0) to CG's tolerance -- and the
// summary names the ranks and the largest part.
TEST(DistributedH2OperatorMpi, Frach2ProblemsGiveTheSameAnswersOnAnyNumberOfRanks) {
  using frach2test::runFrach2;
  const auto comm = Tpetra::getDefaultComm();
  const auto self = comm->split(comm->getRank(), 0);
  const std::vector<std::string> c1 = {"Problem=Case 1 transient", "Discretization/Nx=41", "Case 1/Time step=0.05",
                                        "Operator/Type=H2", "Operator/H2/Compression tolerance=1e-8"};
  const auto r1 = runFrach2(c1, self), d1 = runFrach2(c1);
  EXPECT_NEAR(d1.summary.number("l1_error"), r1.summary.number("l1_error"), 1e-10 * r1.summary.number("l1_error"));
  // (the interpolation uncompressed, built as parts too: buildH2MatrixPart)
  const std::vector<std::string> c0 = {"Problem=Case 1 transient", "Discretization/Nx=41", "Case 1/Time step=0.05",
                                        "Operator/Type=H2", "Operator/H2/Compression tolerance=0"};
  const auto r0 = runFrach2(c0, self), d0 = runFrach2(c0);
  EXPECT_NEAR(d0.summary.number("l1_error"), r0.summary.number("l1_error"), 1e-10 * r0.summary.number("l1_error"));
  EXPECT_NEAR(d0.summary.number("operator_details/sampled_relative_error"),
              r0.summary.number("operator_details/sampled_relative_error"),
              1e-6 * r0.summary.number("operator_details/sampled_relative_error"));
  const std::vector<std::string> c2 = {"Discretization/Nx=32", "Operator/Type=H2",
                                        "Case 2 steady/Preconditioner=Block Jacobi", "Case 2 steady/Block size=64"};
  const auto r2 = runFrach2(c2, self), d2 = runFrach2(c2);
  // (+-1: the parts and the whole build sum in another order, and rounding decides at which
  // iteration a residual that is near the tolerance crosses it: 111 vs 112 on 2 ranks, seen once)
  EXPECT_NEAR(d2.summary.number("iterations"), r2.summary.number("iterations"), 1.0);
  EXPECT_NEAR(d2.summary.number("u_origin"), r2.summary.number("u_origin"), 1e-8 * std::abs(r2.summary.number("u_origin")));
  EXPECT_GT(r2.summary.number("iterations"), 5);
  EXPECT_EQ(d2.summary.number("operator_details/ranks"), comm->getSize());
  EXPECT_EQ(r2.summary.number("operator_details/ranks"), 1);
  if (comm->getSize() > 1)
    EXPECT_LT(d2.summary.number("operator_details/largest_part_bytes"),
              r2.summary.number("operator_details/largest_part_bytes"));
  const std::vector<std::string> c3 = {"Discretization/Nx=32", "Operator/Type=H2",
                                        "Case 2 steady/Preconditioner=Approximate inverse",
                                        "Case 2 steady/Approximate inverse/Iterations=4"};
  const auto r3 = runFrach2(c3, self), d3 = runFrach2(c3);
  EXPECT_EQ(d3.summary.number("iterations"), r3.summary.number("iterations"));
  EXPECT_GT(r3.summary.number("iterations"), 5);
  EXPECT_NEAR(d3.summary.number("u_origin"), r3.summary.number("u_origin"), 1e-8 * std::abs(r3.summary.number("u_origin")));
  // (the same iterates to rounding: the parts' sums run in another order)
  EXPECT_NEAR(d3.summary.number("approximate_inverse/residual_estimate"),
              r3.summary.number("approximate_inverse/residual_estimate"),
              1e-10 * r3.summary.number("approximate_inverse/residual_estimate"));
  // built distributed on 2-4 ranks: on 2 and 4 from the operator's parts (its split at or above
  // the top coupling level), on 3 from parts of its own coarser split (3 / 3 / 2 of 8 clusters)
  const int P = comm->getSize();
  EXPECT_EQ(d3.summary.encoded("approximate_inverse/built"), P == 1 ? "\"one rank\"" : "\"distributed\"");
  if (P == 3) {
    EXPECT_GT(d3.summary.number("approximate_inverse/split_imbalance"), 1.0);
    EXPECT_LE(d3.summary.number("approximate_inverse/split_imbalance"), 1.5 + 1e-12);
  }
  if (P == 2 || P == 4) EXPECT_LT(d3.summary.number("approximate_inverse/split_imbalance"), 1.1);
  EXPECT_EQ(r3.summary.encoded("approximate_inverse/built"), "\"one rank\"");
}

