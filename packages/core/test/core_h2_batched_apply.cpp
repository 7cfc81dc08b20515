// The batched-GEMM apply (FracH2_H2BatchedApply.hpp) through its host reference: the plan's ops,
// leading dimensions, mirrors of pairs stored once, shared congruent blocks and rounds against
// the Kokkos apply (itself checked against direct sums in core_h2_apply), and against direct sums
// once.  Everything of the GPU path but the cuBLAS call itself runs here.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "FracH2_H2BatchedApply.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Slice.hpp"
#include "core_test_env.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

H2Params params(int m, std::int64_t leaf = 32, double eta = 0.8) {
  H2Params p;
  p.cheb_points = m;
  p.leaf_size = leaf;
  p.eta = eta;
  return p;
}

double relDiff(const MV& a, const MV& b) {
  double num = 0, den = 0;
  for (std::size_t v = 0; v < a.extent(1); ++v)
    for (std::size_t i = 0; i < a.extent(0); ++i) {
      num += (a(i, v) - b(i, v)) * (a(i, v) - b(i, v));
      den += b(i, v) * b(i, v);
    }
  return std::sqrt(num / std::max(den, 1e-300));
}

// Z = A Xc by the batched plan and by the Kokkos apply, for several vector counts; Z starts as
// NaN (the batched apply must overwrite it).  Returns the largest relative difference.
double compareEngines(const H2Matrix<Device>& A, const char* what, std::vector<int> nvs = {1, 3, 16}) {
  H2BatchedApply<Device> batched(A);
  double worst = 0;
  // the host implementations of the calls: the reference loops, the round-wise Kokkos team kernel and
  // the fused kernel (every family's rounds in one launch, each output summed in registers: what the
  // GPU runs for the outputs of <= kSmallGemm rows; here every family, on teams of one thread, which
  // loop over passes of register tiles; fused-mma: the same with 8 x 8 tiles, as the tensor-core kernel
  // stages and writes them, its 8 x 8 x 4 products as loops here; dmma: the register-direct tensor-core
  // kernel, every lane's fragment loads and writes as on the device, the m8n8k4 product from the
  // fragments by the PTX layout: only the mma instruction is device-only)
  // ("@5": FRACH2_FUSED_CHUNK = 5, teams of 5 vectors: several chunks per output, the last one partial;
  // "dmma@20": 20 vectors a team, 8-vector tiles of which the last partial; "dmma%2": FRACH2_DMMA_NT = 2,
  // 16 vectors a warp at every chunk: up to 4 warps over the vectors)
  for (const std::string backend :
       {"reference", "kokkos", "fused", "fused-mma", "fused@5", "fused-mma@5", "dmma", "dmma@5", "dmma@20", "dmma%2"})
  for (int nv : nvs) {
    const std::size_t at = backend.find('@'), pc = backend.find('%');
    setenv("FRACH2_BATCHED_BACKEND", backend.substr(0, std::min(at, pc)).c_str(), 1);
    if (at != std::string::npos) setenv("FRACH2_FUSED_CHUNK", backend.substr(at + 1).c_str(), 1);
    if (pc != std::string::npos) setenv("FRACH2_DMMA_NT", backend.substr(pc + 1).c_str(), 1);
    MV Xc = randomMV(A.numRows(), nv, 17 + nv), Zb("Zb", A.numRows(), nv), Zk("Zk", A.numRows(), nv);
    Kokkos::deep_copy(Zb, std::numeric_limits<double>::quiet_NaN());
    batched.multiplyClusterOrder(Xc, Zb);
    A.applyClusterOrder(Xc, Zk);
    const double d = relDiff(Zb, Zk);
    long long groups = 0;
    for (const auto& c : batched.plan().calls) groups += static_cast<long long>(c.groups.size());
    std::printf("%s, %s, nv = %d: batched vs Kokkos apply %.3e (%lld problems in %lld calls, %lld groups)\n", what,
                backend.c_str(), nv, d, (long long)batched.numProblems(), (long long)batched.numCalls(), groups);
    unsetenv("FRACH2_BATCHED_BACKEND");
    unsetenv("FRACH2_FUSED_CHUNK");
    unsetenv("FRACH2_DMMA_NT");
    worst = std::max(worst, std::isfinite(d) ? d : std::numeric_limits<double>::infinity());
  }
  return worst;
}

// Invariants of the plan: every coupling and dense CSR entry, leaf and child appears once, and in
// a call no two problems write overlapping rows of the same output.
void checkPlanInvariants(const H2Matrix<Device>& A) {
  const auto plan = detail::buildH2BatchedPlan(A);
  const ClusterTree& T = A.clusterTree();
  const int L = T.leafLevel(), top = A.topCouplingLevel();
  const auto& rank = A.rankHost();
  std::int64_t expected = 0;
  const std::int64_t lb = ClusterTree::levelBegin(L);
  auto size = [&](std::int64_t t) { return T.size(t); };
  if (top >= 0) {
    for (std::int64_t t = lb; t < T.numNodes(); ++t) expected += 2 * (rank[t] > 0 && size(t) > 0);  // up + leaves
    for (int l = top; l < L; ++l)
      for (std::int64_t t = ClusterTree::levelBegin(l); t < ClusterTree::levelBegin(l + 1); ++t)
        for (int c = 0; c < 2; ++c) expected += rank[t] > 0 && rank[2 * t + 1 + c] > 0;
    for (int l = top + 1; l <= L; ++l)
      for (std::int64_t c = ClusterTree::levelBegin(l); c < ClusterTree::levelBegin(l + 1); ++c)
        expected += rank[c] > 0 && rank[ClusterTree::parent(c)] > 0;
    const auto& B = A.blockTree();
    for (int l = top; l <= L; ++l) {
      const auto& ptr = B.couplingRowPtr(l);
      const auto& col = B.couplingCol(l);
      for (std::int64_t i = 0; i + 1 < static_cast<std::int64_t>(ptr.size()); ++i)
        for (auto bb = ptr[i]; bb < ptr[i + 1]; ++bb)
          expected += rank[ClusterTree::levelBegin(l) + i] > 0 && rank[col[bb]] > 0;
    }
  }
  expected += A.blockTree().numDense();
  EXPECT_EQ(static_cast<std::int64_t>(plan.problems.size()), expected);
  for (const auto& call : plan.calls) {
    std::map<std::pair<int, std::int64_t>, std::int64_t> rows;  // (operand, first row) -> end
    std::int64_t counted = 0;
    for (const auto& g : call.groups) {
      counted += g.count;
      EXPECT_GE(g.lda, g.trans_a ? g.k : g.m) << call.phase;
      for (auto j = g.first; j < g.first + g.count; ++j) {
        const auto key = std::make_pair(static_cast<int>(g.c), plan.problems[j].c_row);
        auto it = rows.lower_bound(key);
        if (it != rows.end() && it->first.first == key.first) EXPECT_GE(it->first.second, key.second + g.m) << call.phase;
        if (it != rows.begin()) {
          auto pr = std::prev(it);
          if (pr->first.first == key.first) EXPECT_LE(pr->second, key.second) << call.phase;
        }
        rows[key] = key.second + g.m;
      }
    }
    EXPECT_EQ(counted, call.count) << call.phase;
  }
  // The fused kernel's families: consecutive calls of one phase, together every problem once; a
  // segment's problems write the same rows (operand, first row, m); segments of a family disjoint.
  const auto fam = detail::buildFusedFamilies(plan);
  std::vector<int> seen(plan.problems.size(), 0);
  std::vector<std::pair<int, int>> shape(plan.problems.size());  // (output operand, m) of each problem
  for (const auto& call : plan.calls)
    for (const auto& g : call.groups)
      for (auto j = g.first; j < g.first + g.count; ++j) shape[j] = {static_cast<int>(g.c), g.m};
  std::size_t next_call = 0;
  for (const auto& f : fam) {
    EXPECT_EQ(f.call_begin, next_call) << f.phase;
    EXPECT_GT(f.call_end, f.call_begin) << f.phase;
    next_call = f.call_end;
    EXPECT_TRUE(f.fusable) << f.phase;
    ASSERT_EQ(f.seg_ptr.size(), f.seg_m.size() + 1) << f.phase;
    std::map<std::pair<int, std::int64_t>, int> outs;
    for (std::size_t sgi = 0; sgi < f.seg_m.size(); ++sgi) {
      ASSERT_LT(f.seg_ptr[sgi], f.seg_ptr[sgi + 1]) << f.phase;
      const auto j0 = f.seg_prob[f.seg_ptr[sgi]];
      const auto key = std::make_pair(shape[j0].first, plan.problems[j0].c_row);
      EXPECT_EQ(outs.count(key), 0u) << f.phase << ": an output in two segments";
      outs[key] = f.seg_m[sgi];
      for (auto p = f.seg_ptr[sgi]; p < f.seg_ptr[sgi + 1]; ++p) {
        const auto j = f.seg_prob[p];
        ++seen[j];
        EXPECT_EQ(shape[j].first, key.first) << f.phase;
        EXPECT_EQ(plan.problems[j].c_row, key.second) << f.phase;
        EXPECT_EQ(shape[j].second, f.seg_m[sgi]) << f.phase;
      }
    }
    for (auto it = outs.begin(); it != outs.end() && std::next(it) != outs.end(); ++it)
      if (std::next(it)->first.first == it->first.first)
        EXPECT_LE(it->first.second + it->second, std::next(it)->first.second) << f.phase << ": segments overlap";
  }
  EXPECT_EQ(next_call, plan.calls.size());
  for (std::size_t j = 0; j < seen.size(); ++j) EXPECT_EQ(seen[j], 1) << "problem " << j;
  // all coupling rounds in one family (one launch), the upsweep's two child calls of a level in one
  int coupling = 0;
  for (const auto& f : fam) coupling += f.phase == "coupling";
  if (A.topCouplingLevel() >= 0) EXPECT_EQ(coupling, 1);
  for (const auto& f : fam) EXPECT_EQ(f.phase.find(" child "), std::string::npos) << f.phase;
}

}  // namespace

TEST(CoreH2BatchedApply, SymmetricEqualsKokkosApplyAndDirectSums) {
  Points P = randomCloud(2, 3000, -1, 1, 5);
  TestGaussianKernel k(2, 0.5);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(6));
  ASSERT_TRUE(A.isSymmetric());
  ASSERT_GE(A.topCouplingLevel(), 0);
  EXPECT_LT(compareEngines(A, "Gaussian N = 3000, m = 6", {1, 3, 16, 67}), 1e-14);
  checkPlanInvariants(A);
  // The H2Matrix apply takes the batched engine on Kokkos::Cuda only (the host keeps its kernels,
  // at OpenBLAS' dgemm rate already: benchmarks/inverse.md).
  EXPECT_FALSE(A.usesBatchedApply(64));
  // and against direct sums (input order: Xc = X permuted)
  H2BatchedApply<Device> batched(A);
  MV X = randomMV(P.n, 2, 9), Xc("Xc", P.n, 2), Zc("Zc", P.n, 2), Y("Y", P.n, 2);
  const auto perm = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.perm());
  for (std::int64_t c = 0; c < P.n; ++c)
    for (int v = 0; v < 2; ++v) Xc(c, v) = X(perm(c), v);
  batched.multiplyClusterOrder(Xc, Zc);
  for (std::int64_t c = 0; c < P.n; ++c)
    for (int v = 0; v < 2; ++v) Y(perm(c), v) = Zc(c, v);
  std::vector<std::int64_t> rows;
  for (std::int64_t i = 0; i < P.n; i += 7) rows.push_back(i);
  // (m = 6 interpolates to ~1e-4: the batched product carries exactly the matrix's error)
  const double err = relError(Y, exactRows(k, P, X, rows), rows);
  std::printf("batched product vs direct sums: %.3e\n", err);
  EXPECT_LT(err, 1e-3);
}

TEST(CoreH2BatchedApply, CompressedRanksVaryWithinALevel) {
  Points P = randomCloud(2, 4000, -1, 1, 8);
  TestGaussianKernel k(2, 0.5);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(8));
  CompressionParams cp;
  cp.eps = 1e-6;
  auto C = compress(A, cp);
  const auto& r = C.rankHost();
  const int L = C.clusterTree().leafLevel();
  const auto lb = ClusterTree::levelBegin(L);
  EXPECT_NE(*std::min_element(r.begin() + lb, r.end()), *std::max_element(r.begin() + lb, r.end()))
      << "the compressed leaf ranks should vary (many groups per call)";
  EXPECT_LT(compareEngines(C, "compressed to 1e-6", {1, 5, 20}), 1e-13);
  checkPlanInvariants(C);
}

TEST(CoreH2BatchedApply, CongruentDenseBlocksAndMirrors) {
  Points P = uniformGrid(2, -1, 1, 81);
  TestGaussianKernel k(2, 0.5);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(10, 64));
  const auto st = A.structure();
  ASSERT_LT(st.num_dense_stored_blocks * 5, st.num_dense_blocks) << "the grid's dense blocks share storage";
  EXPECT_LT(compareEngines(A, "81 x 81 grid, shared dense blocks"), 1e-14);
  checkPlanInvariants(A);
}

TEST(CoreH2BatchedApply, NonSymmetricKernelStoresEveryBlock) {
  Points P = randomCloud(2, 2500, -1, 1, 21);
  TestNonsymKernel k(2);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(8));
  ASSERT_FALSE(A.isSymmetric());
  EXPECT_LT(compareEngines(A, "non-symmetric kernel"), 1e-14);
  const auto plan = detail::buildH2BatchedPlan(A);
  for (const auto& call : plan.calls)
    if (call.phase.rfind("coupling", 0) == 0 || call.phase.rfind("dense", 0) == 0)
      for (const auto& g : call.groups) EXPECT_TRUE(g.trans_a) << call.phase << ": no mirrors without symmetry";
  checkPlanInvariants(A);
}

TEST(CoreH2BatchedApply, SmallerThanOneLeafIsDenseOnly) {
  Points P = randomCloud(2, 50, -1, 1, 12);
  TestGaussianKernel k(2, 0.5);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(10, 64));
  ASSERT_EQ(A.topCouplingLevel(), -1);
  EXPECT_LT(compareEngines(A, "one leaf"), 1e-14);
  const auto plan = detail::buildH2BatchedPlan(A);
  ASSERT_EQ(plan.calls.size(), 1u);
  EXPECT_EQ(plan.calls[0].phase, "leaves and dense round 0");
}

TEST(CoreH2BatchedApply, ColumnSubviewsAndBadInput) {
  Points P = randomCloud(2, 2000, -1, 1, 4);
  TestGaussianKernel k(2, 0.5);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(6));
  H2BatchedApply<Device> batched(A);
  // X and Z as column ranges of wider Views (ld = N, first column not 0), then a second X.
  MV Xw = randomMV(P.n, 7, 3), Zw("Zw", P.n, 7);
  auto X = Kokkos::subview(Xw, Kokkos::ALL(), std::make_pair(2, 6));
  auto Z = Kokkos::subview(Zw, Kokkos::ALL(), std::make_pair(1, 5));
  MV Xcopy("Xcopy", P.n, 4), Zk("Zk", P.n, 4), Zb("Zb", P.n, 4);
  Kokkos::deep_copy(Xcopy, X);
  batched.multiplyClusterOrder(X, Z);
  A.applyClusterOrder(Xcopy, Zk);
  Kokkos::deep_copy(Zb, Z);
  EXPECT_LT(relDiff(Zb, Zk), 1e-14);
  // Bad shapes: named, nothing written.
  MV Xbad("Xbad", P.n - 1, 2), Zbad("Zbad", P.n, 3);
  EXPECT_THROW(batched.multiplyClusterOrder(Xbad, Zb), std::invalid_argument);
  EXPECT_THROW(batched.multiplyClusterOrder(Xcopy, Zbad), std::invalid_argument);
  // A backend that does not exist, or one this space cannot run: named.
  for (const char* b : {"cuBLAS", "cublas", "rounds", "auto-mma", "auto-dmma", "auto-dmma-nf"}) {
    setenv("FRACH2_BATCHED_BACKEND", b, 1);
    try {
      batched.multiplyClusterOrder(Xcopy, Zb);
      ADD_FAILURE() << b << " accepted on the host";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("FRACH2_BATCHED_BACKEND"), std::string::npos) << e.what();
    }
  }
  unsetenv("FRACH2_BATCHED_BACKEND");
  // A part of a distributed matrix: refused, naming the reason.
  const TreePartition part = partitionTree(A.clusterTree(), 2);
  auto S = sliceH2Matrix(A, part, 0);
  try {
    H2BatchedApply<Device> b2(S);
    ADD_FAILURE() << "a part was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("part of a distributed matrix"), std::string::npos) << e.what();
  }
}
