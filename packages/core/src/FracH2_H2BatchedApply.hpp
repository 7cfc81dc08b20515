// FracH2_H2BatchedApply.hpp -- the many-vector H^2 apply as batched GEMMs (issue 34; design:
// docs/design/batched-gemm-apply.md).
//
//   H2BatchedApply<Device> batched(A);          // the plan, built once from A's layout
//   batched.multiplyClusterOrder(Xc, Z);        // Z = A Xc, cluster order, as A.multiplyClusterOrder
//
// WHY: the Kokkos apply multiplies every stored block by a team of threads, one block at a time;
// on a GPU with many vectors that runs far below the card's FP64 rate (benchmarks/gpu/README.md).
// Here every phase of the apply is a few calls of ONE batched GEMM each: on Kokkos::Cuda cuBLAS'
// grouped batched dgemm for the leaves and near field, and a fused Kokkos kernel for the phases whose
// outputs have at most kSmallGemm rows (leaf upsweep, upsweep, coupling, downsweep): all the rounds of
// a phase in one launch, a team per output summing its problems in registers and writing it once
// (FusedFamily, fusedCall; the round-wise team kernel and cuBLAS for everything remain as backends:
// runCalls, FRACH2_BATCHED_BACKEND); on the host plain loops, the reference that CI checks against
// the Kokkos apply together with both Kokkos kernels: everything but the vendor call runs there.
//
// THE PLAN (built on the host from A's stored layout; FracH2_H2Matrix.hpp describes it). A problem
// is C (m x nv) += op(A) (m x k) B (k x nv), column-major as cuBLAS reads it: a row-major p x q
// block at `a` is the column-major q x p matrix with lda = q, so M B is op T and M^T B is op N; B
// and C are rows of the LayoutLeft multivectors (Xc, x^, y^, Z: ld = their column stride).
//   1 leaf upsweep   x^_t += U_t^T x_t                     op N, m = r_t, k = |t|    (one call)
//   2 upsweep        x^_t += E_c^T x^_c, c = child 0 / 1    op N, m = r_t, k = r_c   (two calls a level)
//   3 coupling       y^_t += S_ts x^_s (stored (t, s))      op T, m = r_t, k = r_s
//                    y^_t += S_st^T x^_s (pair stored once as (s, t), s < t: the same storage,
//                    read the other way: no pair buffer)   op N, m = r_t, k = r_s
//                    the rows of ALL levels in the same rounds (they write disjoint y^; all x^
//                    are ready)
//   4 downsweep      y^_c += E_c y^_p                        op T, m = r_c, k = r_p   (a call a level)
//   5 leaves         z_t += U_t y^_t and z_t += D_ts x_s (mirrors as in 3; congruent blocks simply
//                    share their `a`), in rounds as the coupling
// ROUNDS (3 and 5, whose problems share outputs): the problems writing one output, sorted by shape,
// go to rounds 0, 1, ... in that order; so no two problems of a call write the same rows of C, and
// outputs with alike shapes put alike shapes into the same round (fewer groups per call than
// rounds by CSR position: the grouped call's cost grows with its groups).  Each call is one
// parallel batch.  x^, y^ and Z are zeroed first and every product accumulates (beta = 1):
// nodes of rank 0 and empty rows then need no special case.  Problems with m = 0 or k = 0 are
// dropped.  Within a call the problems are sorted into GROUPS of one shape (op, m, k, lda and the
// operands), what cublasDgemmGroupedBatched takes.
// SCOPE: the whole matrix (a part of a distributed matrix needs the x^ exchange: the Kokkos apply
// keeps it; std::invalid_argument here).  The plan holds A's Views' data pointers: A's storage
// must outlive it and not be reallocated (nothing writes A's Views after its build).
#ifndef FRACH2_H2_BATCHED_APPLY_HPP
#define FRACH2_H2_BATCHED_APPLY_HPP

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <tuple>
#include <type_traits>
#include <vector>

#include <Kokkos_Core.hpp>
#if defined(KOKKOS_ENABLE_CUDA) && defined(__CUDACC__)
#include <mma.h>  // (the fused kernel's FP64 tensor-core tiles: nvcuda::wmma, sm_80 and later)
#endif

#include "FracH2_H2Matrix.hpp"
#include "FracH2_HostParallel.hpp"

namespace frach2 {
namespace detail {

/// The multivectors a batched problem reads (B) or writes (C).
enum class GemmOperand : int { X = 0, XHat = 1, YHat = 2, Z = 3 };

/// One problem of a call: A at `a` (m x k after op, from its group), B rows from b_row, C rows from c_row.
struct GemmProblem {
  const double* a = nullptr;
  std::int64_t b_row = 0, c_row = 0;
};
/// Problems [first, first + count) of a call with one shape.
struct GemmGroup {
  bool trans_a = false;
  int m = 0, k = 0, lda = 0;
  GemmOperand b = GemmOperand::X, c = GemmOperand::Z;
  std::int64_t first = 0, count = 0;
};
/// One batched call: its groups, in the order of the plan's problem list.
struct GemmCall {
  std::string phase;  ///< "leaf upsweep", "upsweep level 5 child 1", "coupling round 3", ...
  std::vector<GemmGroup> groups;
  std::int64_t first = 0, count = 0;  ///< its problems in H2BatchedPlan::problems
};
struct H2BatchedPlan {
  std::vector<GemmProblem> problems;
  std::vector<GemmCall> calls;
  std::int64_t n = 0, hat_size = 0;
  double flops_per_vector = 0;  ///< 2 m k summed over the problems: the apply's arithmetic
};

/// The plan of A (see the top of the file).
template <class Device>
H2BatchedPlan buildH2BatchedPlan(const H2Matrix<Device>& A) {
  using i64 = std::int64_t;
  if (!A.share().whole())
    throw std::invalid_argument("frach2::H2BatchedApply: a part of a distributed matrix (its apply needs the x^ "
                                "exchange of the Kokkos apply)");
  H2BatchedPlan plan;
  plan.n = A.numRows();
  plan.hat_size = A.hatSize();
  if (plan.n == 0) return plan;
  const ClusterTree& T = A.clusterTree();
  const BlockTree& B = A.blockTree();
  const int L = T.leafLevel();
  const i64 lb = ClusterTree::levelBegin(L), nleaves = ClusterTree::levelSize(L);
  const int top = A.topCouplingLevel();
  const bool pairs_once = A.isSymmetric();
  const std::vector<int>& rank = A.rankHost();
  auto host = [](const auto& v) { return Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), v); };
  const auto hoff = host(A.hatOffset());
  const auto nbeg = host(A.nodeBegin());
  const auto nend = host(A.nodeEnd());
  const auto uoff = host(A.basisOffset());
  const double* basis = A.basis().data();
  auto size = [&](i64 t) { return static_cast<int>(nend(t) - nbeg(t)); };

  // A call's problems, collected with their shapes, then sorted into groups.
  struct Entry {
    GemmGroup shape;
    GemmProblem p;
  };
  std::vector<Entry> pending;
  auto add = [&](bool trans_a, int m, int k, int lda, const double* a, GemmOperand b, i64 b_row, GemmOperand c,
                 i64 c_row) {
    if (m <= 0 || k <= 0) return;
    Entry e;
    e.shape.trans_a = trans_a;
    e.shape.m = m;
    e.shape.k = k;
    e.shape.lda = lda;
    e.shape.b = b;
    e.shape.c = c;
    e.p.a = a;
    e.p.b_row = b_row;
    e.p.c_row = c_row;
    pending.push_back(e);
    plan.flops_per_vector += 2.0 * m * k;
  };
  auto key = [](const GemmGroup& g) {
    return std::make_tuple(g.trans_a, g.m, g.k, g.lda, static_cast<int>(g.b), static_cast<int>(g.c));
  };
  auto flush = [&](const std::string& phase) {
    if (pending.empty()) return;
    std::stable_sort(pending.begin(), pending.end(),
                     [&](const Entry& x, const Entry& y) { return key(x.shape) < key(y.shape); });
    GemmCall call;
    call.phase = phase;
    call.first = static_cast<i64>(plan.problems.size());
    for (const Entry& e : pending) {
      if (call.groups.empty() || key(call.groups.back()) != key(e.shape)) {
        GemmGroup g = e.shape;
        g.first = static_cast<i64>(plan.problems.size());
        g.count = 0;
        call.groups.push_back(g);
      }
      ++call.groups.back().count;
      plan.problems.push_back(e.p);
    }
    call.count = static_cast<i64>(plan.problems.size()) - call.first;
    plan.calls.push_back(std::move(call));
    pending.clear();
  };
  // The problems of a phase whose problems share outputs (coupling; leaves + near field), split
  // into calls without conflicts: the problems writing one output, sorted by shape, go to rounds
  // 0, 1, ... in that order (ROUNDS at the top).
  auto flushRounds = [&](const std::string& phase) {
    std::vector<Entry> all;
    all.swap(pending);
    std::vector<std::size_t> order(all.size());
    for (std::size_t j = 0; j < order.size(); ++j) order[j] = j;
    auto outKey = [&](const Entry& e) { return std::make_tuple(static_cast<int>(e.shape.c), e.p.c_row); };
    std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
      const auto kx = std::tuple_cat(outKey(all[x]), key(all[x].shape));
      const auto ky = std::tuple_cat(outKey(all[y]), key(all[y].shape));
      return kx < ky;
    });
    std::vector<int> round(all.size(), 0);
    int rounds = all.empty() ? 0 : 1;
    for (std::size_t j = 1; j < order.size(); ++j) {
      const Entry& a = all[order[j - 1]];
      const Entry& b = all[order[j]];
      if (outKey(a) == outKey(b)) round[order[j]] = round[order[j - 1]] + 1;
      rounds = std::max(rounds, round[order[j]] + 1);
    }
    std::vector<std::vector<Entry>> by(rounds);
    for (std::size_t j = 0; j < all.size(); ++j) by[round[j]].push_back(all[j]);
    for (int q = 0; q < rounds; ++q) {
      pending.swap(by[q]);
      flush(phase + " round " + std::to_string(q));
    }
  };
  using O = GemmOperand;
  if (top >= 0) {
    // 1. leaf upsweep: U_t (|t| x r_t row-major) read as r_t x |t| column-major = U_t^T: op N.
    for (i64 i = 0; i < nleaves; ++i) {
      const i64 t = lb + i;
      add(false, rank[t], size(t), rank[t], basis + uoff(i), O::X, nbeg(t), O::XHat, hoff(t));
    }
    flush("leaf upsweep");
    // 2. upsweep: E_c (r_c x r_t row-major) read as r_t x r_c = E_c^T: op N; one call per child index.
    for (int l = L - 1; l >= top; --l) {
      const auto eoff = host(A.transferOffset(l + 1));
      const double* E = A.transfer(l + 1).data();
      const i64 c0 = ClusterTree::levelBegin(l + 1);
      for (int c = 0; c < 2; ++c) {
        for (i64 t = ClusterTree::levelBegin(l); t < ClusterTree::levelBegin(l + 1); ++t) {
          const i64 ch = 2 * t + 1 + c;
          add(false, rank[t], rank[ch], rank[t], E + eoff(ch - c0), O::XHat, hoff(ch), O::XHat, hoff(t));
        }
        flush("upsweep level " + std::to_string(l) + " child " + std::to_string(c));
      }
    }
    // 3. coupling, all levels in one set of rounds (ROUNDS at the top); the block tree's CSR.
    for (int l = top; l <= L; ++l) {
      const auto& cptr = B.couplingRowPtr(l);
      const auto& ccol = B.couplingCol(l);
      const double* S = A.coupling(l).data();
      const auto& off = A.couplingOffsetHost(l);
      const i64 b0 = ClusterTree::levelBegin(l);
      for (i64 i = 0; i + 1 < static_cast<i64>(cptr.size()); ++i)
        for (i64 bb = cptr[i]; bb < cptr[i + 1]; ++bb) {
          const i64 t = b0 + i, s = ccol[bb];
          const int rt = rank[t], rs = rank[s];
          if (pairs_once && s < t)  // the storage of (s, t), r_s x r_t row-major: S_st^T x^_s, op N
            add(false, rt, rs, rt, S + off[bb], O::XHat, hoff(s), O::YHat, hoff(t));
          else  // S_ts, r_t x r_s row-major: op T
            add(true, rt, rs, rs, S + off[bb], O::XHat, hoff(s), O::YHat, hoff(t));
        }
    }
    flushRounds("coupling");
    // 4. downsweep: E_c (r_c x r_p row-major) read as r_p x r_c = E_c^T: op T gives E_c.
    for (int l = top + 1; l <= L; ++l) {
      const auto eoff = host(A.transferOffset(l));
      const double* E = A.transfer(l).data();
      const i64 c0 = ClusterTree::levelBegin(l);
      for (i64 c = c0; c < ClusterTree::levelBegin(l + 1); ++c) {
        const i64 p = ClusterTree::parent(c);
        add(true, rank[c], rank[p], rank[p], E + eoff(c - c0), O::YHat, hoff(p), O::YHat, hoff(c));
      }
      flush("downsweep level " + std::to_string(l));
    }
    // 5: z_t += U_t y^_t (U_t read as U_t^T: op T), in rounds with the near field below.
    for (i64 i = 0; i < nleaves; ++i) {
      const i64 t = lb + i;
      add(true, size(t), rank[t], rank[t], basis + uoff(i), O::YHat, hoff(t), O::Z, nbeg(t));
    }
  }
  // 5: the dense near field (the block tree's CSR), in the rounds of the leaves' products.
  {
    const auto& dptr = B.denseRowPtr();
    const auto& dcol = B.denseCol();
    const auto& doff = A.denseOffsetHost();
    const double* D = A.dense().data();
    for (i64 i = 0; i < nleaves; ++i)
      for (i64 bb = dptr[i]; bb < dptr[i + 1]; ++bb) {
        const i64 t = lb + i, s = dcol[bb];
        const int nt = size(t), ns = size(s);
        if (pairs_once && s < t)  // the storage of (s, t), |s| x |t| row-major: D_st^T x_s, op N
          add(false, nt, ns, nt, D + doff[bb], O::X, nbeg(s), O::Z, nbeg(t));
        else
          add(true, nt, ns, ns, D + doff[bb], O::X, nbeg(s), O::Z, nbeg(t));
      }
    flushRounds("leaves and dense");
  }
  return plan;
}

/// A FAMILY: the consecutive calls of one phase that the rounds or the child index split ("coupling
/// round 0", "coupling round 1", ...; "upsweep level 5 child 0", "... child 1"), regrouped by output
/// for the fused kernel (H2BatchedApply::fusedCall): segment s writes the rows [c_row, c_row + m_s) of
/// one operand, and its problems seg_prob[seg_ptr[s] .. seg_ptr[s + 1]) (indices into the plan's
/// problem list) are summed into it in one pass, so C is written once instead of once per round.
struct FusedFamily {
  std::string phase;                  ///< the calls' phase without " round N" / " child N"
  std::size_t call_begin = 0, call_end = 0;  ///< its calls in H2BatchedPlan::calls
  std::vector<std::int64_t> seg_ptr;  ///< segments + 1
  std::vector<std::int64_t> seg_prob;
  std::vector<int> seg_m;             ///< rows of each segment's output (every problem of it: the same m)
  int m_max = 0, k_max = 0;
  std::int64_t max_problems = 0;      ///< the longest segment
  bool fusable = true;                ///< false if two problems of one output had different m
};

/// The families of `plan` (see FusedFamily), in the plan's call order (which is the order of
/// dependencies: leaf upsweep, upsweep from the leaves up, coupling, downsweep, leaves).
inline std::vector<FusedFamily> buildFusedFamilies(const H2BatchedPlan& plan) {
  auto familyOf = [](const std::string& phase) {
    for (const char* w : {" round ", " child "}) {
      const std::size_t at = phase.rfind(w);
      if (at != std::string::npos) return phase.substr(0, at);
    }
    return phase;
  };
  std::vector<FusedFamily> out;
  for (std::size_t ci = 0; ci < plan.calls.size();) {
    FusedFamily f;
    f.phase = familyOf(plan.calls[ci].phase);
    f.call_begin = ci;
    while (ci < plan.calls.size() && familyOf(plan.calls[ci].phase) == f.phase) ++ci;
    f.call_end = ci;
    struct Rec {
      int c;
      std::int64_t row, j;
      int m;
    };
    std::vector<Rec> recs;
    for (std::size_t q = f.call_begin; q < f.call_end; ++q)
      for (const GemmGroup& g : plan.calls[q].groups) {
        f.m_max = std::max(f.m_max, g.m);
        f.k_max = std::max(f.k_max, g.k);
        for (std::int64_t j = g.first; j < g.first + g.count; ++j)
          recs.push_back({static_cast<int>(g.c), plan.problems[j].c_row, j, g.m});
      }
    std::sort(recs.begin(), recs.end(), [](const Rec& x, const Rec& y) {
      return std::tie(x.c, x.row, x.j) < std::tie(y.c, y.row, y.j);
    });
    f.seg_ptr.push_back(0);
    for (std::size_t r = 0; r < recs.size(); ++r) {
      if (r > 0 && (recs[r].c != recs[r - 1].c || recs[r].row != recs[r - 1].row)) {
        f.seg_ptr.push_back(static_cast<std::int64_t>(r));
        f.seg_m.push_back(recs[r - 1].m);
      } else if (r > 0 && recs[r].m != recs[r - 1].m) {
        f.fusable = false;
      }
      f.seg_prob.push_back(recs[r].j);
    }
    if (!recs.empty()) {
      f.seg_ptr.push_back(static_cast<std::int64_t>(recs.size()));
      f.seg_m.push_back(recs.back().m);
    }
    for (std::size_t s = 0; s + 1 < f.seg_ptr.size(); ++s)
      f.max_problems = std::max(f.max_problems, f.seg_ptr[s + 1] - f.seg_ptr[s]);
    out.push_back(std::move(f));
  }
  return out;
}

/// The multivectors of one apply, as the problems' B and C see them (ld: column strides).
struct GemmOperands {
  const double* x = nullptr;
  double *xhat = nullptr, *yhat = nullptr, *z = nullptr;
  std::int64_t ldx = 0, ldh = 0, ldz = 0;
  int nv = 0;
  const double* read(GemmOperand o) const {
    return o == GemmOperand::X ? x : o == GemmOperand::XHat ? xhat : o == GemmOperand::YHat ? yhat : z;
  }
  double* write(GemmOperand o) const { return o == GemmOperand::XHat ? xhat : o == GemmOperand::YHat ? yhat : z; }
  std::int64_t ld(GemmOperand o) const {
    return o == GemmOperand::X ? ldx : (o == GemmOperand::XHat || o == GemmOperand::YHat) ? ldh : ldz;
  }
};

/// The host reference of a call: each problem C += op(A) B with cuBLAS' column-major semantics,
/// the problems on the host threads (no two write the same C).
inline void hostGemmCall(const H2BatchedPlan& plan, const GemmCall& call, const GemmOperands& ops) {
  for (const GemmGroup& g : call.groups) {
    const double* Bb = ops.read(g.b);
    double* Cb = ops.write(g.c);
    const std::int64_t ldb = ops.ld(g.b), ldc = ops.ld(g.c);
    hostParallelFor(g.first, g.first + g.count, [&](std::int64_t j) {
      const GemmProblem& p = plan.problems[j];
      for (int v = 0; v < ops.nv; ++v) {
        const double* b = Bb + p.b_row + v * ldb;
        double* c = Cb + p.c_row + v * ldc;
        for (int i = 0; i < g.m; ++i) {
          double acc = 0.0;
          if (g.trans_a)
            for (int q = 0; q < g.k; ++q) acc += p.a[q + static_cast<std::int64_t>(i) * g.lda] * b[q];
          else
            for (int q = 0; q < g.k; ++q) acc += p.a[i + static_cast<std::int64_t>(q) * g.lda] * b[q];
          c[i] += acc;
        }
      }
    });
  }
}

#if defined(KOKKOS_ENABLE_CUDA)
/// One call through cublasDgemmGroupedBatched (FracH2_BatchedGemmCublas.cpp, linked only into the
/// CUDA programs): `a`, `b`, `c` are device arrays of the call's problems' pointers in group order;
/// `stream` the cudaStream_t to run on.  Throws std::runtime_error naming `phase` and cuBLAS' status.
void cublasGemmCall(const std::vector<GemmGroup>& groups, const std::vector<std::int64_t>& ldb,
                    const std::vector<std::int64_t>& ldc, int nv, const double* const* a, const double* const* b,
                    double* const* c, void* stream, const std::string& phase);
#endif

}  // namespace detail

/// The batched apply of one H2 matrix (see the top of the file).
template <class Device>
class H2BatchedApply {
 public:
  using memory_space = typename Device::memory_space;
  using execution_space = typename Device::execution_space;
  using multivector_type = Kokkos::View<double**, Kokkos::LayoutLeft, memory_space>;
  using const_multivector_type = Kokkos::View<const double**, Kokkos::LayoutLeft, memory_space>;

  explicit H2BatchedApply(const H2Matrix<Device>& A)
      : plan_(detail::buildH2BatchedPlan(A)), families_(detail::buildFusedFamilies(plan_)) {}

  const detail::H2BatchedPlan& plan() const { return plan_; }
  const std::vector<detail::FusedFamily>& families() const { return families_; }
  std::int64_t numProblems() const { return static_cast<std::int64_t>(plan_.problems.size()); }
  std::int64_t numCalls() const { return static_cast<std::int64_t>(plan_.calls.size()); }
  /// Benchmarks: fence after every call and add its seconds to callSeconds()[call] (off by default:
  /// the fences serialise what the vendor library may overlap).
  void setCallTiming(bool on) {
    timing_ = on;
    call_seconds_.assign(plan_.calls.size(), 0.0);
  }
  const std::vector<double>& callSeconds() const { return call_seconds_; }

  /// Z = A Xc (cluster order, N x nv LayoutLeft; Z overwritten), as H2Matrix::multiplyClusterOrder.
  void multiplyClusterOrder(const const_multivector_type& Xc, const multivector_type& Z) {
    const int nv = static_cast<int>(Xc.extent(1));
    if (static_cast<int>(xhat_.extent(1)) < nv) {
      xhat_ = multivector_type(Kokkos::view_alloc("frach2::batched::xhat", Kokkos::WithoutInitializing),
                               std::max<std::int64_t>(plan_.hat_size, 1), nv);
      yhat_ = multivector_type(Kokkos::view_alloc("frach2::batched::yhat", Kokkos::WithoutInitializing),
                               std::max<std::int64_t>(plan_.hat_size, 1), nv);
    }
    multiplyClusterOrder(Xc, Z, xhat_, yhat_);
  }
  /// The same with the coefficient work arrays given (hatSize() x >= nv each: H2Matrix's own).
  void multiplyClusterOrder(const const_multivector_type& Xc, const multivector_type& Z,
                            const multivector_type& xhat, const multivector_type& yhat) {
    const int nv = static_cast<int>(Xc.extent(1));
    if (static_cast<std::int64_t>(Xc.extent(0)) != plan_.n || static_cast<std::int64_t>(Z.extent(0)) != plan_.n ||
        static_cast<int>(Z.extent(1)) != nv)
      throw std::invalid_argument("frach2::H2BatchedApply: X is " + std::to_string(Xc.extent(0)) + " x " +
                                  std::to_string(nv) + " and Z " + std::to_string(Z.extent(0)) + " x " +
                                  std::to_string(Z.extent(1)) + ", expected " + std::to_string(plan_.n) +
                                  " rows both and equal columns");
    if (nv == 0) return;
    if (static_cast<int>(xhat.extent(1)) < nv || static_cast<int>(yhat.extent(1)) < nv ||
        static_cast<std::int64_t>(xhat.extent(0)) < plan_.hat_size || static_cast<std::int64_t>(yhat.extent(0)) < plan_.hat_size)
      throw std::invalid_argument("frach2::H2BatchedApply: the coefficient work arrays are smaller than hatSize() x nv");
    auto xh = Kokkos::subview(xhat, Kokkos::ALL(), std::make_pair(0, nv));
    auto yh = Kokkos::subview(yhat, Kokkos::ALL(), std::make_pair(0, nv));
    Kokkos::deep_copy(xh, 0.0);
    Kokkos::deep_copy(yh, 0.0);
    Kokkos::deep_copy(Z, 0.0);
    detail::GemmOperands ops;
    ops.x = Xc.data();
    ops.xhat = xh.data();
    ops.yhat = yh.data();
    ops.z = Z.data();
    ops.ldx = nv > 1 ? static_cast<std::int64_t>(Xc.stride(1)) : plan_.n;
    ops.ldh = nv > 1 ? static_cast<std::int64_t>(xh.stride(1)) : std::max<std::int64_t>(plan_.hat_size, 1);
    ops.ldz = nv > 1 ? static_cast<std::int64_t>(Z.stride(1)) : plan_.n;
    ops.nv = nv;
    runCalls(ops);
  }

  /// Which implementation runs a call (FRACH2_BATCHED_BACKEND): "cublas" (Kokkos::Cuda), "kokkos" (the
  /// round-wise team kernel below, any execution space), "fused" (the fused kernel for every family,
  /// any execution space), "reference" (the host loops; host spaces only), "rounds" (Kokkos::Cuda:
  /// the round-wise team kernel for calls whose blocks are all at most kSmallGemm x kSmallGemm,
  /// cuBLAS for the rest: the default before the fused kernel) or "auto" (the default: on
  /// Kokkos::Cuda the fused kernel for the families whose outputs have at most kSmallGemm rows and
  /// sum several problems -- upsweep, coupling: every round of a family in one launch, each output
  /// summed in registers and written once -- and "rounds" for the rest; on the host the reference
  /// loops).  "dmma" (any execution space): the register-direct tensor-core kernel (dmmaCall) for
  /// every family; "auto-dmma" (Kokkos::Cuda): that kernel for the families that sum several problems
  /// per output (upsweep, coupling, leaves and near field), the rest as auto; "auto-dmma-nf": auto with
  /// that kernel for the leaves and near field only.  "fused-mma", "auto-mma": the wmma variant.
  static constexpr int kSmallGemm = 32;
  /// The fused kernel's register tile: each thread sums kTileRows x kTileVecs outputs, kTiles tiles.
  static constexpr int kTileRows = 4, kTileVecs = 4, kTiles = 2;
  /// The k-panel the fused kernel stages in scratch per step (op(A): m x kPanel, B: kPanel x chunk).
  static constexpr int kPanel = 32;
  /// The vectors of one team of the fused kernel (larger nv: more teams per output).
  static constexpr int kMaxChunk = 64;

 public:  // (the kernels: public only because CUDA extended lambdas may not live in private member functions)
  // The device arrays of every problem's A, B and C pointers and shape.  A's and the shapes are fixed;
  // B's and C's are rewritten by one kernel ("frach2::batched_marshal") from each problem's operand and
  // row when the operands move (another X or Z, other vector counts): an apply with new operands costs
  // that kernel, not a host loop and a copy.
  void marshal(const detail::GemmOperands& ops) {
    const std::int64_t np = numProblems();
    using PtrView = Kokkos::View<std::uintptr_t*, memory_space>;
    if (static_cast<std::int64_t>(a_.extent(0)) != np) {  // first apply: the fixed arrays
      a_ = PtrView("frach2::batched::a", np);
      b_ = PtrView("frach2::batched::b", np);
      c_ = PtrView("frach2::batched::c", np);
      brow_ = Kokkos::View<std::int64_t*, memory_space>("frach2::batched::b_row", np);
      crow_ = Kokkos::View<std::int64_t*, memory_space>("frach2::batched::c_row", np);
      bop_ = Kokkos::View<std::uint8_t*, memory_space>("frach2::batched::b_op", np);
      cop_ = Kokkos::View<std::uint8_t*, memory_space>("frach2::batched::c_op", np);
      shape_ = Kokkos::View<int* [4], memory_space>("frach2::batched::shape", np);
      auto ah = Kokkos::create_mirror_view(a_);
      auto brh = Kokkos::create_mirror_view(brow_), crh = Kokkos::create_mirror_view(crow_);
      auto boh = Kokkos::create_mirror_view(bop_), coh = Kokkos::create_mirror_view(cop_);
      auto shh = Kokkos::create_mirror_view(shape_);
      call_mk_.assign(plan_.calls.size(), 0);
      call_max_.assign(plan_.calls.size(), 0);
      for (std::size_t ci = 0; ci < plan_.calls.size(); ++ci)
        for (const auto& g : plan_.calls[ci].groups) {
          call_mk_[ci] = std::max(call_mk_[ci], g.m * g.k);
          call_max_[ci] = std::max(call_max_[ci], std::max(g.m, g.k));
          for (std::int64_t j = g.first; j < g.first + g.count; ++j) {
            const auto& p = plan_.problems[j];
            ah(j) = reinterpret_cast<std::uintptr_t>(p.a);
            brh(j) = p.b_row;
            crh(j) = p.c_row;
            boh(j) = static_cast<std::uint8_t>(g.b);
            coh(j) = static_cast<std::uint8_t>(g.c);
            shh(j, 0) = g.m;
            shh(j, 1) = g.k;
            shh(j, 2) = g.lda;
            shh(j, 3) = g.trans_a ? 1 : 0;
          }
        }
      Kokkos::deep_copy(a_, ah);
      Kokkos::deep_copy(brow_, brh);
      Kokkos::deep_copy(crow_, crh);
      Kokkos::deep_copy(bop_, boh);
      Kokkos::deep_copy(cop_, coh);
      Kokkos::deep_copy(shape_, shh);
      marshalled_ = detail::GemmOperands();
    }
    const bool same = marshalled_.x == ops.x && marshalled_.xhat == ops.xhat && marshalled_.yhat == ops.yhat &&
                      marshalled_.z == ops.z && marshalled_.ldx == ops.ldx && marshalled_.ldh == ops.ldh &&
                      marshalled_.ldz == ops.ldz && marshalled_.nv == ops.nv;
    if (same) return;
    const std::uintptr_t b0 = reinterpret_cast<std::uintptr_t>(ops.x), b1 = reinterpret_cast<std::uintptr_t>(ops.xhat),
                         b2 = reinterpret_cast<std::uintptr_t>(ops.yhat), b3 = reinterpret_cast<std::uintptr_t>(ops.z);
    auto b = b_, c = c_;
    auto brow = brow_, crow = crow_;
    auto bop = bop_, cop = cop_;
    Kokkos::parallel_for(
        "frach2::batched_marshal", Kokkos::RangePolicy<execution_space>(0, np), KOKKOS_LAMBDA(const std::int64_t j) {
          const std::uintptr_t bb = bop(j) == 0 ? b0 : bop(j) == 1 ? b1 : bop(j) == 2 ? b2 : b3;
          const std::uintptr_t cb = cop(j) == 0 ? b0 : cop(j) == 1 ? b1 : cop(j) == 2 ? b2 : b3;
          b(j) = bb + static_cast<std::uintptr_t>(brow(j)) * sizeof(double);
          c(j) = cb + static_cast<std::uintptr_t>(crow(j)) * sizeof(double);
        });
    ldb_.assign(plan_.calls.size(), {});
    ldc_.assign(plan_.calls.size(), {});
    for (std::size_t ci = 0; ci < plan_.calls.size(); ++ci)
      for (const auto& g : plan_.calls[ci].groups) {
        ldb_[ci].push_back(ops.ld(g.b));
        ldc_[ci].push_back(ops.ld(g.c));
      }
    marshalled_ = ops;
  }

  // One call by the team kernel ("frach2::batched_small_gemm"): a team per problem stages op(A) in
  // scratch (column-major m x k, read in its storage order: coalesced), then each thread sums whole
  // outputs C(i, v) += sum_q op(A)(i, q) B(q, v); consecutive threads take consecutive i (coalesced C,
  // one B value for the warp).  Any number of shapes in one launch.
  void kokkosCall(std::size_t ci, const detail::GemmOperands& ops) {
    const auto& call = plan_.calls[ci];
    if (call.count == 0) return;
    using team_policy = Kokkos::TeamPolicy<execution_space>;
    using member = typename team_policy::member_type;
    const std::int64_t first = call.first;
    const int nv = ops.nv;
    const std::int64_t ld0 = ops.ldx, ld1 = ops.ldh, ld3 = ops.ldz;
    auto a = a_, b = b_, c = c_;
    auto bop = bop_, cop = cop_;
    auto shape = shape_;
    const std::size_t scratch = sizeof(double) * static_cast<std::size_t>(std::max(1, call_mk_[ci]));
    const bool host = Kokkos::SpaceAccessibility<Kokkos::HostSpace, memory_space>::accessible;
    team_policy pol = host ? team_policy(call.count, 1) : team_policy(call.count, 128);
    pol.set_scratch_size(0, Kokkos::PerTeam(scratch));
    Kokkos::parallel_for(
        "frach2::batched_small_gemm", pol, KOKKOS_LAMBDA(const member& team) {
          const std::int64_t j = first + team.league_rank();
          const int m = shape(j, 0), k = shape(j, 1), lda = shape(j, 2);
          const bool tr = shape(j, 3) != 0;
          const double* A = reinterpret_cast<const double*>(a(j));
          const double* B = reinterpret_cast<const double*>(b(j));
          double* C = reinterpret_cast<double*>(c(j));
          const std::int64_t ldb = bop(j) == 0 ? ld0 : bop(j) == 3 ? ld3 : ld1;
          const std::int64_t ldc = cop(j) == 0 ? ld0 : cop(j) == 3 ? ld3 : ld1;
          double* As = static_cast<double*>(team.team_scratch(0).get_shmem(scratch));
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, m * k), [&](const int f) {
            if (tr) {  // stored k x m column-major (lda): element (q, i) at q + i lda
              const int q = f % k, i = f / k;
              As[i + q * m] = A[q + static_cast<std::int64_t>(i) * lda];
            } else {  // stored m x k column-major: element (i, q) at i + q lda
              const int i = f % m, q = f / m;
              As[f] = A[i + static_cast<std::int64_t>(q) * lda];
            }
          });
          team.team_barrier();
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, m * nv), [&](const int e) {
            const int i = e % m, v = e / m;
            const double* Bv = B + v * ldb;
            double acc = 0.0;
            for (int q = 0; q < k; ++q) acc += As[i + q * m] * Bv[q];
            C[i + v * ldc] += acc;
          });
        });
  }

  // How the fused kernel runs family f for nv vectors: vectors per team (chunk), team size, scratch bytes;
  // false if its scratch exceeds what the execution space gives a team.
  struct FusedLaunch {
    int chunk = 0, team = 1;
    std::size_t scratch = 0;
  };
  bool fusedLaunch(const detail::FusedFamily& f, int nv, FusedLaunch& L) const {
    using team_policy = Kokkos::TeamPolicy<execution_space>;
    const bool host = Kokkos::SpaceAccessibility<Kokkos::HostSpace, memory_space>::accessible;
    if (!f.fusable || f.seg_m.empty()) return false;
    const std::size_t cap = static_cast<std::size_t>(team_policy::scratch_size_max(0));
    for (int chunk = std::min(nv, maxChunk()); chunk >= 1; chunk = chunk > 4 ? chunk - 4 : chunk - 1) {
      const int mp = pad(f.m_max), kp = std::min(f.k_max, kPanel), vp = pad(chunk);
      const std::size_t bytes = sizeof(double) * (static_cast<std::size_t>(mp) * kp + static_cast<std::size_t>(kp) * vp);
      if (bytes > cap) continue;
      L.chunk = chunk;
      L.scratch = bytes;
      const int tiles = ((f.m_max + kTileRows - 1) / kTileRows) * ((chunk + kTileVecs - 1) / kTileVecs);
      L.team = host ? 1 : std::min(256, std::max(32, ((tiles + kTiles - 1) / kTiles + 31) / 32 * 32));
      return true;
    }
    return false;
  }
  // kMaxChunk, or FRACH2_FUSED_CHUNK (1 ... 64: vectors per team; measurements)
  static int maxChunk() {
    const char* e = std::getenv("FRACH2_FUSED_CHUNK");
    const int c = e ? std::atoi(e) : kMaxChunk;
    return c >= 1 && c <= kMaxChunk ? c : kMaxChunk;
  }
  // (rows of a scratch panel: a multiple of the tile plus one, so that the staging writes, whose
  // consecutive threads step by a panel row, fall into distinct banks)
  static KOKKOS_INLINE_FUNCTION int pad(int n) { return (n + 3) / 4 * 4 + 1; }

  // One family by the fused kernel ("frach2::batched_fused_gemm"): a team per (output, chunk of vectors)
  // sums all the output's problems C += sum_j op(A_j) B_j, k-panel by k-panel: op(A_j) (m x panel)
  // and B_j (panel x chunk) staged in scratch, then each thread adds its kTiles tiles of kTileRows x
  // kTileVecs outputs in registers (kTileRows + kTileVecs scratch reads per kTileRows kTileVecs
  // multiply-adds); C is read and written once per output, after the last problem (the round-wise
  // calls read and write it once per round).  A team with more tiles than kTiles per thread (the host,
  // one thread a team) loops over passes of them.
  void fusedCall(std::size_t fi, const detail::GemmOperands& ops, const FusedLaunch& L) {
    const detail::FusedFamily& f = families_[fi];
    const std::int64_t nseg = static_cast<std::int64_t>(f.seg_m.size());
    if (nseg == 0) return;
    using team_policy = Kokkos::TeamPolicy<execution_space>;
    using member = typename team_policy::member_type;
    const int nv = ops.nv, chunk = L.chunk, nchunk = (nv + chunk - 1) / chunk;
    const std::int64_t ld0 = ops.ldx, ld1 = ops.ldh, ld3 = ops.ldz;
    const std::int64_t sb = fseg_begin_[fi], pb = fprob_begin_[fi];
    auto a = a_, b = b_, c = c_;
    auto bop = bop_, cop = cop_;
    auto shape = shape_;
    auto sptr = fseg_ptr_, sprob = fseg_prob_;
    auto sm = fseg_m_;
    const int mp = pad(f.m_max), vp = pad(chunk), kpl = std::min(f.k_max, static_cast<int>(kPanel));
    const std::size_t scratch = L.scratch;
    team_policy pol(nseg * nchunk, L.team);
    pol.set_scratch_size(0, Kokkos::PerTeam(scratch));
    Kokkos::parallel_for(
        "frach2::batched_fused_gemm", pol, KOKKOS_LAMBDA(const member& team) {
          constexpr int TR = kTileRows, TV = kTileVecs, NT = kTiles;
          const std::int64_t seg = sb + team.league_rank() / nchunk;
          const int v0 = (team.league_rank() % nchunk) * chunk;
          const int vc = nv - v0 < chunk ? nv - v0 : chunk;
          const int m = sm(seg);
          const std::int64_t p0 = pb + sptr(seg), p1 = pb + sptr(seg + 1);
          const int nrt = (m + TR - 1) / TR, nvt = (vc + TV - 1) / TV, ntiles = nrt * nvt;
          const int ts = team.team_size(), tid = team.team_rank();
          double* As = static_cast<double*>(team.team_scratch(0).get_shmem(scratch));
          double* Bs = As + mp * kpl;
          const std::int64_t j0 = sprob(p0);
          double* C = reinterpret_cast<double*>(c(j0));
          const std::int64_t ldc = cop(j0) == 0 ? ld0 : cop(j0) == 3 ? ld3 : ld1;
          for (int pass = 0; pass * ts * NT < ntiles; ++pass) {
            double acc[NT][TR][TV];
            for (int u = 0; u < NT; ++u)
              for (int r = 0; r < TR; ++r)
                for (int w = 0; w < TV; ++w) acc[u][r][w] = 0.0;
            for (std::int64_t p = p0; p < p1; ++p) {
              const std::int64_t j = sprob(p);
              const int k = shape(j, 1), lda = shape(j, 2);
              const bool tr = shape(j, 3) != 0;
              const double* A = reinterpret_cast<const double*>(a(j));
              const double* B = reinterpret_cast<const double*>(b(j)) + static_cast<std::int64_t>(v0) *
                                (bop(j) == 0 ? ld0 : bop(j) == 3 ? ld3 : ld1);
              const std::int64_t ldb = bop(j) == 0 ? ld0 : bop(j) == 3 ? ld3 : ld1;
              for (int q0 = 0; q0 < k; q0 += kpl) {
                const int kq = k - q0 < kpl ? k - q0 : kpl;
                // stage op(A)(i, q0 + q) at As[q mp + i] and B(q0 + q, v) at Bs[q vp + v]
                Kokkos::parallel_for(Kokkos::TeamThreadRange(team, m * kq), [&](const int e) {
                  if (tr) {  // stored k x m column-major: (q, i) at q + i lda; q fastest (coalesced)
                    const int q = e % kq, i = e / kq;
                    As[q * mp + i] = A[q0 + q + static_cast<std::int64_t>(i) * lda];
                  } else {  // stored m x k column-major: (i, q) at i + q lda; i fastest
                    const int i = e % m, q = e / m;
                    As[q * mp + i] = A[i + static_cast<std::int64_t>(q0 + q) * lda];
                  }
                });
                Kokkos::parallel_for(Kokkos::TeamThreadRange(team, kq * vc), [&](const int e) {
                  const int q = e % kq, v = e / kq;
                  Bs[q * vp + v] = B[q0 + q + static_cast<std::int64_t>(v) * ldb];
                });
                team.team_barrier();
                for (int u = 0; u < NT; ++u) {
                  const int t = (pass * NT + u) * ts + tid;
                  if (t < ntiles) {
                    const int i0 = (t % nrt) * TR, w0 = (t / nrt) * TV;
                    for (int q = 0; q < kq; ++q) {
                      double av[TR], bv[TV];
                      for (int r = 0; r < TR; ++r) av[r] = As[q * mp + i0 + r];
                      for (int w = 0; w < TV; ++w) bv[w] = Bs[q * vp + w0 + w];
                      for (int r = 0; r < TR; ++r)
                        for (int w = 0; w < TV; ++w) acc[u][r][w] += av[r] * bv[w];
                    }
                  }
                }
                team.team_barrier();
              }
            }
            for (int u = 0; u < NT; ++u) {
              const int t = (pass * NT + u) * ts + tid;
              if (t < ntiles) {
                const int i0 = (t % nrt) * TR, w0 = (t / nrt) * TV;
                for (int r = 0; r < TR; ++r)
                  for (int w = 0; w < TV; ++w)
                    if (i0 + r < m && w0 + w < vc)
                      C[i0 + r + static_cast<std::int64_t>(v0 + w0 + w) * ldc] += acc[u][r][w];
              }
            }
          }
        });
  }

  // The fused kernel on FP64 tensor cores ("frach2::batched_fused_mma"; backend fused-mma, and auto-mma):
  // the same teams, segments and k-panels as fusedCall, but each warp owns 8 x 8 output tiles kept in
  // nvcuda::wmma accumulator fragments (m8n8k4 double: DMMA on sm_80+), op(A) staged row-major and
  // B column-major with zero padding to multiples of 8 rows / 4 k / 8 vectors.  Off the device
  // (the host test) the same staging, tiles and write-back run with each tile's 8 x 8 x 4 product
  // as plain loops, a team of one thread standing in for the warp: only the wmma calls are not
  // exercised there.
  static constexpr int kMmaTiles = 8;  ///< 8 x 8 accumulator tiles per warp and pass
  static constexpr int kMmaLd = kPanel + 4;  ///< scratch row length (doubles): 32-byte rows, no bank conflicts
  bool fusedMmaLaunch(const detail::FusedFamily& f, int nv, FusedLaunch& L) const {
    using team_policy = Kokkos::TeamPolicy<execution_space>;
    const bool host = Kokkos::SpaceAccessibility<Kokkos::HostSpace, memory_space>::accessible;
    if (!f.fusable || f.seg_m.empty()) return false;
    const std::size_t cap = static_cast<std::size_t>(team_policy::scratch_size_max(0));
    const int m8 = (f.m_max + 7) / 8 * 8;
    for (int chunk = std::min(nv, maxChunk()); chunk >= 1; chunk = chunk > 8 ? chunk - 8 : chunk - 1) {
      const int v8 = (chunk + 7) / 8 * 8;
      const int tiles = (m8 / 8) * (v8 / 8);
      // (as few warps as hold the tiles, kMmaTiles each: the kernel's 94 registers a thread let only two
      // teams of 8 warps share a multiprocessor; FRACH2_FUSED_MMA_WARPS = w forces w, for measurements)
      const char* we = std::getenv("FRACH2_FUSED_MMA_WARPS");
      const int wforce = we ? std::atoi(we) : 0;
      const int warps = host ? 1
                             : wforce >= 1 && wforce <= 8 ? wforce
                                                          : std::min(8, std::max(1, (tiles + kMmaTiles - 1) / kMmaTiles));
      const std::size_t a_doubles = std::max<std::size_t>(static_cast<std::size_t>(m8) * kMmaLd, 64u * warps);
      const std::size_t bytes = sizeof(double) * (a_doubles + static_cast<std::size_t>(v8) * kMmaLd) + 64;
      if (bytes > cap) continue;
      L.chunk = chunk;
      L.scratch = bytes;
      L.team = host ? 1 : 32 * warps;
      return true;
    }
    return false;
  }
  void fusedMmaCall(std::size_t fi, const detail::GemmOperands& ops, const FusedLaunch& L) {
    const detail::FusedFamily& f = families_[fi];
    const std::int64_t nseg = static_cast<std::int64_t>(f.seg_m.size());
    if (nseg == 0) return;
    using team_policy = Kokkos::TeamPolicy<execution_space>;
    using member = typename team_policy::member_type;
    const int nv = ops.nv, chunk = L.chunk, nchunk = (nv + chunk - 1) / chunk;
    const std::int64_t ld0 = ops.ldx, ld1 = ops.ldh, ld3 = ops.ldz;
    const std::int64_t sb = fseg_begin_[fi], pb = fprob_begin_[fi];
    auto a = a_, b = b_, c = c_;
    auto bop = bop_, cop = cop_;
    auto shape = shape_;
    auto sptr = fseg_ptr_, sprob = fseg_prob_;
    auto sm = fseg_m_;
    const int m8max = (f.m_max + 7) / 8 * 8, kpl = std::min(f.k_max, static_cast<int>(kPanel));
    const std::size_t scratch = L.scratch;
    const int warps_hint = std::max(1, L.team / 32);
    const std::size_t a_doubles = std::max<std::size_t>(static_cast<std::size_t>(m8max) * kMmaLd, 64u * warps_hint);
    team_policy pol(nseg * nchunk, L.team);
    pol.set_scratch_size(0, Kokkos::PerTeam(scratch));
    Kokkos::parallel_for(
        "frach2::batched_fused_mma", pol, KOKKOS_LAMBDA(const member& team) {
          constexpr int NT = kMmaTiles, LD = kMmaLd;
          const std::int64_t seg = sb + team.league_rank() / nchunk;
          const int v0 = (team.league_rank() % nchunk) * chunk;
          const int vc = nv - v0 < chunk ? nv - v0 : chunk;
          const int m = sm(seg);
          const int nrb = (m + 7) / 8, nvb = (vc + 7) / 8, ntiles = nrb * nvb;
          const int m8 = nrb * 8, v8 = nvb * 8;
          const std::int64_t p0 = pb + sptr(seg), p1 = pb + sptr(seg + 1);
#if defined(__CUDA_ARCH__)
          const int lanes = 32, lane = team.team_rank() % 32, warp = team.team_rank() / 32;
          const int nwarps = team.team_size() / 32;
#else
          const int lanes = 1, lane = 0, warp = 0, nwarps = 1;
#endif
          double* As = static_cast<double*>(team.team_scratch(0).get_shmem_aligned(scratch - 32, 32));
          double* Bs = As + a_doubles;
          const std::int64_t j0 = sprob(p0);
          double* C = reinterpret_cast<double*>(c(j0));
          const std::int64_t ldc = cop(j0) == 0 ? ld0 : cop(j0) == 3 ? ld3 : ld1;
          for (int pass = 0; pass * nwarps * NT < ntiles; ++pass) {
#if defined(__CUDA_ARCH__)
            nvcuda::wmma::fragment<nvcuda::wmma::accumulator, 8, 8, 4, double> acc[NT];
#pragma unroll
            for (int u = 0; u < NT; ++u) nvcuda::wmma::fill_fragment(acc[u], 0.0);
#else
            double acc[NT][64];
            for (int u = 0; u < NT; ++u)
              for (int e = 0; e < 64; ++e) acc[u][e] = 0.0;
#endif
            for (std::int64_t p = p0; p < p1; ++p) {
              const std::int64_t j = sprob(p);
              const int k = shape(j, 1), lda = shape(j, 2);
              const bool tr = shape(j, 3) != 0;
              const double* A = reinterpret_cast<const double*>(a(j));
              const std::int64_t ldb = bop(j) == 0 ? ld0 : bop(j) == 3 ? ld3 : ld1;
              const double* B = reinterpret_cast<const double*>(b(j)) + static_cast<std::int64_t>(v0) * ldb;
              for (int q0 = 0; q0 < k; q0 += kpl) {
                const int kq = k - q0 < kpl ? k - q0 : kpl, k4 = (kq + 3) / 4 * 4;
                // op(A)(i, q0 + q) at As[i LD + q], B(q0 + q, v) at Bs[v LD + q]; zero outside m x kq, kq x vc
                Kokkos::parallel_for(Kokkos::TeamThreadRange(team, m8 * k4), [&](const int e) {
                  int i, q;
                  if (tr) { q = e % k4; i = e / k4; } else { i = e % m8; q = e / m8; }
                  double x = 0.0;
                  if (i < m && q < kq)
                    x = tr ? A[q0 + q + static_cast<std::int64_t>(i) * lda] : A[i + static_cast<std::int64_t>(q0 + q) * lda];
                  As[i * LD + q] = x;
                });
                Kokkos::parallel_for(Kokkos::TeamThreadRange(team, k4 * v8), [&](const int e) {
                  const int q = e % k4, v = e / k4;
                  Bs[v * LD + q] = q < kq && v < vc ? B[q0 + q + static_cast<std::int64_t>(v) * ldb] : 0.0;
                });
                team.team_barrier();
                for (int q = 0; q < k4; q += 4) {
#if defined(__CUDA_ARCH__)
                  nvcuda::wmma::fragment<nvcuda::wmma::matrix_a, 8, 8, 4, double, nvcuda::wmma::row_major> fa;
                  nvcuda::wmma::fragment<nvcuda::wmma::matrix_b, 8, 8, 4, double, nvcuda::wmma::col_major> fb;
#endif
                  int rb_loaded = -1;  // (the warp's tiles share their row block when nwarps is a multiple of nrb:
                                       // op(A)'s fragment loaded once for all of them)
#if defined(__CUDA_ARCH__)
#pragma unroll
#endif
                  for (int u = 0; u < NT; ++u) {
                    const int t = (pass * NT + u) * nwarps + warp;  // (warp-uniform)
                    if (t < ntiles) {
                      const int rb = t % nrb, i0 = rb * 8, w0 = (t / nrb) * 8;
#if defined(__CUDA_ARCH__)
                      if (rb != rb_loaded) nvcuda::wmma::load_matrix_sync(fa, As + i0 * LD + q, LD);
                      nvcuda::wmma::load_matrix_sync(fb, Bs + w0 * LD + q, LD);
                      nvcuda::wmma::mma_sync(acc[u], fa, fb, acc[u]);
#else
                      for (int cc = 0; cc < 8; ++cc)
                        for (int r = 0; r < 8; ++r) {
                          double x = 0.0;
                          for (int qq = 0; qq < 4; ++qq) x += As[(i0 + r) * LD + q + qq] * Bs[(w0 + cc) * LD + q + qq];
                          acc[u][cc * 8 + r] += x;
                        }
#endif
                      rb_loaded = rb;
                    }
                  }
                }
                team.team_barrier();
              }
            }
            // each warp's tiles through its 64 doubles of scratch (As is free after the last barrier), added to C
            double* Cw = As + 64 * warp;
#if defined(__CUDA_ARCH__)
#pragma unroll
#endif
            for (int u = 0; u < NT; ++u) {
              const int t = (pass * NT + u) * nwarps + warp;
              if (t < ntiles) {
                const int i0 = (t % nrb) * 8, w0 = (t / nrb) * 8;
#if defined(__CUDA_ARCH__)
                nvcuda::wmma::store_matrix_sync(Cw, acc[u], 8, nvcuda::wmma::mem_col_major);
                __syncwarp();
#else
                for (int e = 0; e < 64; ++e) Cw[e] = acc[u][e];
#endif
                for (int e = lane; e < 64; e += lanes) {
                  const int r = e % 8, cc = e / 8;
                  if (i0 + r < m && w0 + cc < vc) C[i0 + r + static_cast<std::int64_t>(v0 + w0 + cc) * ldc] += Cw[e];
                }
#if defined(__CUDA_ARCH__)
                __syncwarp();
#endif
              }
            }
            team.team_barrier();  // (the next pass stages into As again)
          }
        });
  }

  // The register-direct FP64 tensor-core kernel ("frach2::batched_fused_dmma"; backends dmma, auto-dmma,
  // auto-dmma-nf): the fused kernel's segments (a team per output and chunk of vectors, all the output's
  // problems summed before C is touched), but no scratch and no barrier: each warp owns a tile of
  // 32 rows x 8 NT vectors of the output as kDmmaRowTiles x NT accumulators of the PTX instruction
  // mma.sync.m8n8k4.f64 (DMMA), and loads every fragment straight from global memory (op(A) from the
  // block's storage, B from the multivector: 32-byte pieces, through the read-only cache; the near
  // field's congruent blocks and the x panels of neighbouring teams are L1 / L2 hits), the next k-step's
  // fragments while the current one's products run.  Rows past m and vectors past the chunk load a valid
  // row / vector instead (they only feed outputs that are not written); k past a problem's k loads
  // zeros.  Warps: ceil(m_max / 32) x ceil(chunk / 8 NT) (at most 8).  Off the device (the host test)
  // a team of one thread runs every warp of the team, each of its 32 lanes' fragment loads and writes
  // as the device lane does, and the m8n8k4 product from the fragments by the PTX layout (A(g, t) in
  // lane 4 g + t, B(t, n) in lane 4 n + t, C(g, 2 t + e) element e of lane 4 g + t): only the mma
  // instruction itself is device-only.
  static constexpr int kDmmaRowTiles = 4;  ///< 8-row accumulator tiles per warp (32 rows)
  static constexpr int kDmmaMaxWarps = 8;
  struct DmmaLaunch {
    int chunk = 0, wr = 1, wc = 1, nt = 4;  ///< vectors per team, warps over rows / vectors, 8-vector tiles a warp
  };
  bool dmmaLaunch(const detail::FusedFamily& f, int nv, DmmaLaunch& L) const {
    if (!f.fusable || f.seg_m.empty() || f.m_max <= 0) return false;
    const int wr = (f.m_max + 8 * kDmmaRowTiles - 1) / (8 * kDmmaRowTiles);
    if (wr > kDmmaMaxWarps) return false;
    int chunk = std::min(nv, maxChunk());
    // (FRACH2_DMMA_NT = 2 or 4 forces the 8-vector tiles a warp, for measurements: 2 at 64 vectors gives
    // teams of twice the warps at 122 instead of 164 registers)
    const char* ne = std::getenv("FRACH2_DMMA_NT");
    const int nforce = ne ? std::atoi(ne) : 0;
    const int nt = nforce == 2 || nforce == 4 ? nforce : chunk <= 16 ? 2 : 4;
    int wc = (chunk + 8 * nt - 1) / (8 * nt);
    while (wc > 1 && wr * wc > kDmmaMaxWarps) --wc;
    chunk = std::min(chunk, wc * 8 * nt);
    L.chunk = chunk;
    L.wr = wr;
    L.wc = wc;
    L.nt = nt;
    return true;
  }
  // C(8 x 8) += A(8 x 4) B(4 x 8) on one warp's fragments (LANES = 1: this lane's, on the device;
  // LANES = 32: all lanes', on the host).
  template <int LANES>
  static KOKKOS_INLINE_FUNCTION void dmma884(double (&c)[LANES][2], const double (&a)[LANES], const double (&b)[LANES]) {
#if defined(__CUDA_ARCH__)
#if __CUDA_ARCH__ >= 800
    asm volatile("mma.sync.aligned.m8n8k4.row.col.f64.f64.f64.f64 {%0, %1}, {%2}, {%3}, {%0, %1};\n"
                 : "+d"(c[0][0]), "+d"(c[0][1])
                 : "d"(a[0]), "d"(b[0]));
#else  // (no DMMA: the same product through shuffles)
    // (the lane from the linear thread index: Kokkos' teams are blockDim = (vector length 1, team size))
    const int lane = static_cast<int>(threadIdx.x + blockDim.x * (threadIdx.y + blockDim.y * threadIdx.z)) % 32;
    const int g = lane >> 2, tq = lane & 3;
    for (int t = 0; t < 4; ++t) {
      const double at = __shfl_sync(0xffffffffu, a[0], 4 * g + t);
      const double b0 = __shfl_sync(0xffffffffu, b[0], 4 * (2 * tq) + t);
      const double b1 = __shfl_sync(0xffffffffu, b[0], 4 * (2 * tq + 1) + t);
      c[0][0] += at * b0;
      c[0][1] += at * b1;
    }
#endif
#else
    static_assert(LANES == 32, "the host stands in for a whole warp");
    for (int lane = 0; lane < 32; ++lane) {
      const int g = lane >> 2, tq = lane & 3;
      for (int e = 0; e < 2; ++e) {
        const int n = 2 * tq + e;
        double x = 0.0;
        for (int t = 0; t < 4; ++t) x += a[4 * g + t] * b[4 * n + t];
        c[lane][e] += x;
      }
    }
#endif
  }
  static KOKKOS_INLINE_FUNCTION double ldro(const double* p) {
#if defined(__CUDA_ARCH__)
    return __ldg(p);
#else
    return *p;
#endif
  }
  template <int NT>
  void dmmaCall(std::size_t fi, const detail::GemmOperands& ops, const DmmaLaunch& L) {
    const detail::FusedFamily& f = families_[fi];
    const std::int64_t nseg = static_cast<std::int64_t>(f.seg_m.size());
    if (nseg == 0) return;
    using team_policy = Kokkos::TeamPolicy<execution_space>;
    using member = typename team_policy::member_type;
    const bool host = Kokkos::SpaceAccessibility<Kokkos::HostSpace, memory_space>::accessible;
    const int nv = ops.nv, chunk = L.chunk, nchunk = (nv + chunk - 1) / chunk, wr = L.wr, nwarps = L.wr * L.wc;
    const std::int64_t ld0 = ops.ldx, ld1 = ops.ldh, ld3 = ops.ldz;
    const std::int64_t sb = fseg_begin_[fi], pb = fprob_begin_[fi];
    auto a = a_, b = b_, c = c_;
    auto bop = bop_, cop = cop_;
    auto shape = shape_;
    auto sptr = fseg_ptr_, sprob = fseg_prob_;
    auto sm = fseg_m_;
    team_policy pol(nseg * nchunk, host ? 1 : 32 * nwarps);
    Kokkos::parallel_for(
        "frach2::batched_fused_dmma", pol, KOKKOS_LAMBDA(const member& team) {
          constexpr int MT = kDmmaRowTiles;
#if defined(__CUDA_ARCH__)
          constexpr int LANES = 1;
          // (nwarps is read in both compilation passes: an extended lambda must capture the same variables)
          const int w_first = team.team_rank() / 32, w_end = w_first < nwarps ? w_first + 1 : w_first;
          const int lane0 = team.team_rank() % 32;
#else
          constexpr int LANES = 32;
          const int w_first = 0, w_end = nwarps, lane0 = 0;
#endif
          const std::int64_t seg = sb + team.league_rank() / nchunk;
          const int v0 = (team.league_rank() % nchunk) * chunk;
          const int vc = nv - v0 < chunk ? nv - v0 : chunk;
          const int m = sm(seg);
          const std::int64_t p0 = pb + sptr(seg), p1 = pb + sptr(seg + 1);
          const std::int64_t j0 = sprob(p0);
          double* C = reinterpret_cast<double*>(c(j0));
          const std::int64_t ldc = cop(j0) == 0 ? ld0 : cop(j0) == 3 ? ld3 : ld1;
          for (int w = w_first; w < w_end; ++w) {
            const int i0 = (w % wr) * 8 * MT, n0 = (w / wr) * 8 * NT;  // the warp's first row, vector (warp-uniform)
            if (i0 >= m || n0 >= vc) continue;
            // the row / vector tiles that hold outputs (warp-uniform): the others are neither loaded nor multiplied
            const int mtu = (m - i0 + 7) / 8 < MT ? (m - i0 + 7) / 8 : MT;
            const int ntu = (vc - n0 + 7) / 8 < NT ? (vc - n0 + 7) / 8 : NT;
            double acc[MT][NT][LANES][2];
            for (int r = 0; r < MT; ++r)
              for (int cc = 0; cc < NT; ++cc)
                for (int l = 0; l < LANES; ++l) acc[r][cc][l][0] = acc[r][cc][l][1] = 0.0;
            // each lane's rows and vectors (clamped into the output: see above)
            int row[MT][LANES], vec[NT][LANES], tq[LANES];
            for (int l = 0; l < LANES; ++l) {
              const int lane = lane0 + l, g = lane >> 2;
              tq[l] = lane & 3;
              for (int r = 0; r < MT; ++r) row[r][l] = i0 + 8 * r + g < m ? i0 + 8 * r + g : m - 1;
              for (int cc = 0; cc < NT; ++cc) vec[cc][l] = n0 + 8 * cc + g < vc ? v0 + n0 + 8 * cc + g : v0 + vc - 1;
            }
            for (std::int64_t p = p0; p < p1; ++p) {
              const std::int64_t j = sprob(p);
              const int k = shape(j, 1), lda = shape(j, 2);
              const bool tr = shape(j, 3) != 0;
              const double* A = reinterpret_cast<const double*>(a(j));
              const double* B = reinterpret_cast<const double*>(b(j));
              const std::int64_t ldb = bop(j) == 0 ? ld0 : bop(j) == 3 ? ld3 : ld1;
              // op(A)(i, q) at A[ia + q sa], B(q, v) at B[ib + q]
              std::int64_t ia[MT][LANES], ib[NT][LANES];
              const std::int64_t sa = tr ? 1 : lda;
              for (int l = 0; l < LANES; ++l) {
                for (int r = 0; r < MT; ++r) ia[r][l] = tr ? static_cast<std::int64_t>(row[r][l]) * lda : row[r][l];
                for (int cc = 0; cc < NT; ++cc) ib[cc][l] = static_cast<std::int64_t>(vec[cc][l]) * ldb;
              }
              double fa[MT][LANES], fb[NT][LANES], ga[MT][LANES], gb[NT][LANES];
              auto load = [&](int q0, double (&xa)[MT][LANES], double (&xb)[NT][LANES]) {
                for (int l = 0; l < LANES; ++l) {
                  const int q = q0 + tq[l];
                  const bool in = q < k;
                  const int qc = in ? q : k - 1;
                  for (int r = 0; r < MT; ++r)
                    if (r < mtu) {
                      const double x = ldro(A + ia[r][l] + qc * sa);
                      xa[r][l] = in ? x : 0.0;
                    }
                  for (int cc = 0; cc < NT; ++cc)
                    if (cc < ntu) xb[cc][l] = ldro(B + ib[cc][l] + qc);
                }
              };
              load(0, fa, fb);
              for (int q0 = 0; q0 < k; q0 += 8) {
                if (q0 + 4 < k) load(q0 + 4, ga, gb);
                for (int r = 0; r < MT; ++r)
                  for (int cc = 0; cc < NT; ++cc)
                    if (r < mtu && cc < ntu) dmma884<LANES>(acc[r][cc], fa[r], fb[cc]);
                if (q0 + 4 >= k) break;
                if (q0 + 8 < k) load(q0 + 8, fa, fb);
                for (int r = 0; r < MT; ++r)
                  for (int cc = 0; cc < NT; ++cc)
                    if (r < mtu && cc < ntu) dmma884<LANES>(acc[r][cc], ga[r], gb[cc]);
              }
            }
            for (int l = 0; l < LANES; ++l) {
              const int lane = lane0 + l, g = lane >> 2;
              for (int r = 0; r < MT; ++r) {
                const int i = i0 + 8 * r + g;
                if (i >= m) continue;
                for (int cc = 0; cc < NT; ++cc)
                  for (int e = 0; e < 2; ++e) {
                    const int v = n0 + 8 * cc + 2 * tq[l] + e;
                    if (v < vc) C[i + static_cast<std::int64_t>(v0 + v) * ldc] += acc[r][cc][l][e];
                  }
              }
            }
          }
        });
  }
  void dmmaCall(std::size_t fi, const detail::GemmOperands& ops, const DmmaLaunch& L) {
    if (L.nt == 2)
      dmmaCall<2>(fi, ops, L);
    else
      dmmaCall<4>(fi, ops, L);
  }

  // The fused kernel's device arrays (first apply): every family's segments and problems, concatenated.
  void uploadFamilies() {
    if (fseg_begin_.size() == families_.size() && !families_.empty()) return;
    std::int64_t nseg = 0, nprob = 0;
    fseg_begin_.clear();
    fprob_begin_.clear();
    for (const auto& f : families_) {
      fseg_begin_.push_back(nseg);
      fprob_begin_.push_back(nprob);
      nseg += static_cast<std::int64_t>(f.seg_m.size()) + 1;  // (+1: its seg_ptr's end)
      nprob += static_cast<std::int64_t>(f.seg_prob.size());
    }
    fseg_ptr_ = Kokkos::View<std::int64_t*, memory_space>("frach2::batched::seg_ptr", std::max<std::int64_t>(nseg, 1));
    fseg_m_ = Kokkos::View<int*, memory_space>("frach2::batched::seg_m", std::max<std::int64_t>(nseg, 1));
    fseg_prob_ = Kokkos::View<std::int64_t*, memory_space>("frach2::batched::seg_prob", std::max<std::int64_t>(nprob, 1));
    auto ph = Kokkos::create_mirror_view(fseg_ptr_);
    auto mh = Kokkos::create_mirror_view(fseg_m_);
    auto qh = Kokkos::create_mirror_view(fseg_prob_);
    for (std::size_t fi = 0; fi < families_.size(); ++fi) {
      const auto& f = families_[fi];
      for (std::size_t s = 0; s < f.seg_ptr.size(); ++s) {
        ph(fseg_begin_[fi] + static_cast<std::int64_t>(s)) = f.seg_ptr[s];
        mh(fseg_begin_[fi] + static_cast<std::int64_t>(s)) = s < f.seg_m.size() ? f.seg_m[s] : 0;
      }
      for (std::size_t q = 0; q < f.seg_prob.size(); ++q) qh(fprob_begin_[fi] + static_cast<std::int64_t>(q)) = f.seg_prob[q];
    }
    Kokkos::deep_copy(fseg_ptr_, ph);
    Kokkos::deep_copy(fseg_m_, mh);
    Kokkos::deep_copy(fseg_prob_, qh);
  }

  void runCalls(const detail::GemmOperands& ops) {
    const char* env = std::getenv("FRACH2_BATCHED_BACKEND");
    const std::string backend = env ? env : "auto";
    if (backend != "auto" && backend != "cublas" && backend != "kokkos" && backend != "reference" &&
        backend != "fused" && backend != "rounds" && backend != "fused-mma" && backend != "auto-mma" &&
        backend != "dmma" && backend != "auto-dmma" && backend != "auto-dmma-nf")
      throw std::invalid_argument("FRACH2_BATCHED_BACKEND = \"" + backend +
                                  "\": expected auto, auto-mma, auto-dmma, auto-dmma-nf, cublas, kokkos, fused, "
                                  "fused-mma, dmma, rounds or reference");
    constexpr bool cuda =
#if defined(KOKKOS_ENABLE_CUDA)
        std::is_same<execution_space, Kokkos::Cuda>::value;
#else
        false;
#endif
    constexpr bool host = Kokkos::SpaceAccessibility<Kokkos::HostSpace, memory_space>::accessible;
    if ((backend == "cublas" || backend == "rounds" || backend == "auto-mma" || backend == "auto-dmma" ||
         backend == "auto-dmma-nf") && !cuda)
      throw std::invalid_argument("FRACH2_BATCHED_BACKEND = " + backend +
                                  " needs Kokkos::Cuda (this apply runs on the host)");
    if (backend == "reference" && !host)
      throw std::invalid_argument("FRACH2_BATCHED_BACKEND = reference runs on the host only");
    if (host && (backend == "auto" || backend == "reference")) {
      Kokkos::fence();
      for (std::size_t ci = 0; ci < plan_.calls.size(); ++ci) {
        const double t0 = timing_ ? clock() : 0.0;
        detail::hostGemmCall(plan_, plan_.calls[ci], ops);
        if (timing_) call_seconds_[ci] += clock() - t0;
      }
      return;
    }
    marshal(ops);
    const bool mma = backend == "fused-mma" || backend == "auto-mma";
    const bool dmma_all = backend == "dmma", dmma_multi = backend == "auto-dmma", dmma_nf = backend == "auto-dmma-nf";
    const bool fuse_all = backend == "fused" || backend == "fused-mma" || dmma_all;
    const bool auto_like = backend == "auto" || backend == "auto-mma" || dmma_multi || dmma_nf;
    const bool fuse_any = fuse_all || (auto_like && cuda);
    if (fuse_any) uploadFamilies();
    Kokkos::fence();  // (the zeroing and the marshal kernel ran on Kokkos' stream)
    std::size_t skip_to = 0;  // calls below it ran in a fused family
    for (std::size_t ci = 0; ci < plan_.calls.size(); ++ci) {
      if (ci < skip_to) continue;
      const auto& call = plan_.calls[ci];
      const double t0 = timing_ ? clock() : 0.0;
      if (fuse_any) {  // the family starting at ci, fused if the backend takes it and the kernel can run it
        std::size_t fi = 0;
        while (fi < families_.size() && families_[fi].call_begin != ci) ++fi;
        // (dmma: the register-direct tensor-core kernel for every family; auto-dmma: for the families that
        // sum several problems per output -- coupling, upsweep, leaves and near field; auto-dmma-nf: for
        // the leaves and near field only, the rest as auto)
        DmmaLaunch dl;
        if (fi < families_.size() &&
            (dmma_all || (dmma_multi && families_[fi].max_problems > 1) ||
             (dmma_nf && families_[fi].max_problems > 1 && families_[fi].m_max > kSmallGemm)) &&
            dmmaLaunch(families_[fi], ops.nv, dl)) {
          dmmaCall(fi, ops, dl);
          skip_to = families_[fi].call_end;
          if (timing_) {
            Kokkos::fence();
            call_seconds_[ci] += clock() - t0;
          }
          continue;
        }
        FusedLaunch launch;
        // (auto: the families whose outputs sum several problems -- coupling, upsweep; one problem per
        // output, as in the leaf upsweep and the downsweep, leaves nothing to fuse: measured slower fused)
        if (fi < families_.size() && !dmma_all &&
            (fuse_all || (families_[fi].m_max <= kSmallGemm && families_[fi].max_problems > 1)) &&
            (mma ? fusedMmaLaunch(families_[fi], ops.nv, launch) : fusedLaunch(families_[fi], ops.nv, launch))) {
          if (mma)
            fusedMmaCall(fi, ops, launch);
          else
            fusedCall(fi, ops, launch);
          skip_to = families_[fi].call_end;
          if (timing_) {
            Kokkos::fence();
            call_seconds_[ci] += clock() - t0;  // (the family's time on its first call: its phase)
          }
          continue;
        }
      }
      const bool small = backend == "kokkos" || fuse_all ||
                         ((backend == "auto" || dmma_multi || dmma_nf || backend == "rounds") && call_max_[ci] <= kSmallGemm);
      if (small || !cuda) {
        kokkosCall(ci, ops);
      } else {
#if defined(KOKKOS_ENABLE_CUDA)
        if constexpr (cuda) {
          // (Kokkos' stream: its kernels and cuBLAS' stay in order)
          void* stream = static_cast<void*>(execution_space().cuda_stream());
          detail::cublasGemmCall(call.groups, ldb_[ci], ldc_[ci], ops.nv,
                                 reinterpret_cast<const double* const*>(a_.data() + call.first),
                                 reinterpret_cast<const double* const*>(b_.data() + call.first),
                                 reinterpret_cast<double* const*>(c_.data() + call.first), stream, call.phase);
        }
#endif
      }
      if (timing_) {
        Kokkos::fence();
        call_seconds_[ci] += clock() - t0;
      }
    }
    Kokkos::fence();
  }

 private:
  Kokkos::View<std::uintptr_t*, memory_space> a_, b_, c_;
  Kokkos::View<std::int64_t*, memory_space> brow_, crow_;
  Kokkos::View<std::uint8_t*, memory_space> bop_, cop_;
  Kokkos::View<int* [4], memory_space> shape_;  // m, k, lda, op T
  std::vector<int> call_mk_, call_max_;          // per call: the largest m k and max(m, k)
  std::vector<std::vector<std::int64_t>> ldb_, ldc_;
  detail::GemmOperands marshalled_;
  static double clock() {
    static Kokkos::Timer t;
    return t.seconds();
  }
  detail::H2BatchedPlan plan_;
  std::vector<detail::FusedFamily> families_;
  Kokkos::View<std::int64_t*, memory_space> fseg_ptr_, fseg_prob_;  // the families', concatenated
  Kokkos::View<int*, memory_space> fseg_m_;
  std::vector<std::int64_t> fseg_begin_, fprob_begin_;
  multivector_type xhat_, yhat_;
  bool timing_ = false;
  std::vector<double> call_seconds_;
};

}  // namespace frach2

#endif
