// FracH2_CompressRefinement.hpp -- compression of a stored H^2 matrix: compress(A) (one pass of
// the four stages over A's stored blocks) and the refinement passes at the same threshold that
// both compress(A) and buildCompressedH2Matrix end with.
//
//   Refinement: the first pass's row weights still hold the parts that the column
//   projection removes, so a second pass at the same tau can drop a few more sigma.  Passes
//   at the same tau are repeated on the (cheap, low-rank) result until no rank changes (at
//   most 4; their dropped energy is added to error_bound by the triangle inequality, and a
//   pass that would take it above eps is not taken).  With a threshold rule (not "use up
//   the budget") the result is a fixed point: compressing A_c again at the same eps drops
//   nothing and changes the product by ~1e-17 (tested).
#ifndef FRACH2_COMPRESS_REFINEMENT_HPP
#define FRACH2_COMPRESS_REFINEMENT_HPP

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Kokkos_Core.hpp>

#include "FracH2_BlockTree.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_CompressCore.hpp"
#include "FracH2_CompressDistributed.hpp"
#include "FracH2_CompressOrthogonalize.hpp"
#include "FracH2_CompressProjection.hpp"
#include "FracH2_CompressTruncation.hpp"
#include "FracH2_CompressWeights.hpp"
#include "FracH2_CompressionParams.hpp"
#include "FracH2_CompressWorkspace.hpp"
#include "FracH2_H2Build.hpp"  // denseNormSquared
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_PartExchange.hpp"
#include "FracH2_TreePartition.hpp"

namespace frach2 {
namespace detail {
/// Host Views of an H2Matrix's stored data (no copy when Device is host-accessible).
template <class Device>
struct HostMirrorOf {
  using mv = Kokkos::View<double*, Kokkos::HostSpace>;
  using ov = Kokkos::View<std::int64_t*, Kokkos::HostSpace>;
  typename H2Matrix<Device>::values_type::HostMirror basis;
  typename H2Matrix<Device>::offsets_type::HostMirror basis_off;
  std::vector<typename H2Matrix<Device>::values_type::HostMirror> transfer, coupling;
  std::vector<typename H2Matrix<Device>::offsets_type::HostMirror> transfer_off;
  explicit HostMirrorOf(const H2Matrix<Device>& A) {
    basis = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.basis());
    basis_off = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.basisOffset());
    const int nl = A.clusterTree().numLevels();
    transfer.resize(nl);
    coupling.resize(nl);
    transfer_off.resize(nl);
    for (int l = 0; l < nl; ++l) {
      coupling[l] = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.coupling(l));
      if (l >= 1) {
        transfer[l] = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.transfer(l));
        transfer_off[l] = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.transferOffset(l));
      }
    }
  }
};

/// One compression pass of A's low-rank part (dense NOT copied into the result).
/// tau_fixed > 0: use that threshold (refinement), with norm2_fixed for the bound.
/// A part of a distributed matrix (A.share()): `partition` and `exchange` of its parts (every
/// part calls this alike); only symmetric matrices (a non-symmetric part's weights would need
/// the other parts' blocks (s, t) of its columns).
template <class Device>
H2Matrix<Device> compressPass(const H2Matrix<Device>& A, const CompressionParams& params, CompressionStats& st,
                              double tau_fixed = -1.0, double norm2_fixed = -1.0,
                              const TreePartition* partition = nullptr, PartExchange* exchange = nullptr) {
  const ClusterTree& T = A.clusterTree();
  const BlockTree& B = A.blockTree();
  const bool part = !A.share().whole();
  if (part && (!partition || !exchange))
    throw std::invalid_argument("frach2::compress: a part of a distributed matrix needs its partition and exchange");
  if (part && !A.isSymmetric())
    throw std::invalid_argument(
        "frach2::compress: recompressing a part of a distributed non-symmetric matrix is not supported; expected a "
        "symmetric kernel or \"Maximum refinement passes\" = 0");
  HostMirrorOf<Device> H(A);
  traceMemory("pass: host mirror");
  CompressCore core;
  core.configure(params, st);
  core.init(T, B, A.isSymmetric(), A.rankHost());
  if (part) core.setPartition(*partition, A.share().part, exchange);
  if (tau_fixed <= 0) {
    core.norm2_dense = denseNormSquared<typename Device::execution_space, typename Device::memory_space>(
        T, B, A.denseOffsetHost(), A.dense(), core.rowBegin(T.leafLevel()), core.rowEnd(T.leafLevel()));
    if (part) core.norm2_dense = exchange->sumAll(core.norm2_dense);
  }
  double t0 = compressClock();
  const i64 lb = core.rowBegin(T.leafLevel());
  core.orthogonalize([&](i64 t) { return H.basis.data() + H.basis_off(t - lb); }, [&](int) {},
                     [&](i64 c) {
                       const int l = ClusterTree::levelOf(c);
                       return H.transfer[l].data() + H.transfer_off[l](c - A.share().transfer_begin[l]);
                     });
  st.t_ortho += compressClock() - t0;
  traceMemory("pass: orthogonalised");
  auto fetch = [&](int l, const std::vector<BlockReq>& reqs, double* out) {
    const auto& off = A.couplingOffsetHost(l);
    hostParallelFor(0, static_cast<i64>(reqs.size()),
                         [&](const i64 q) {
                           const BlockReq& rq = reqs[q];
                           const int rt = core.r0[rq.row], rs = core.r0[rq.col];
                           const double* src = H.coupling[l].data() + off[core.localEntry(l, rq.bidx)];
                           if (core.readsTransposed(rq.row, rq.col)) {
                             // Stored once as (s, t), rs x rt: hand out its transpose.
                             for (int a = 0; a < rt; ++a)
                               for (int j = 0; j < rs; ++j) out[rq.off + i64(a) * rs + j] = src[i64(j) * rt + a];
                           } else {
                             std::copy(src, src + i64(rt) * rs, out + rq.off);
                           }
                         });
  };
  core.weights<Device>(fetch, st.t_weights_kernel, st.t_weights_la);
  core.gprod = HostVals();  // (the weights' class products: not needed from here on)
  core.raw = HostVals();
  traceMemory("pass: weights");
  core.stored_block = [&](int l, const BlockReq& rq, bool& transposed) -> const double* {
    transposed = core.readsTransposed(rq.row, rq.col);
    return H.coupling[l].data() + A.couplingOffsetHost(l)[core.localEntry(l, rq.bidx)];
  };
  t0 = compressClock();
  core.chooseRanks(params.eps, st, tau_fixed, norm2_fixed);
  st.t_truncate += compressClock() - t0;
  core.releaseWeights();
  releaseFreedHeap();
  traceMemory("pass: truncated");
  H2Matrix<Device> out(A.clusterTreePtr(), A.blockTreePtr(), core.outputRanks(), A.isSymmetric(),
                       A.chebPoints(), /*zero_fill=*/false,  // dense: allocated (A's layout), not touched here
                       A.denseOffsetHost(), A.share());
  core.fillOutput(out, fetch, st.t_project_kernel, st.t_project_la);
  core.rankStats(st);
  traceMemory("pass: projected");
  return out;
}

/// Refinement to a fixed point: the first pass's row weights still hold the parts that
/// the column projection removes, so a second pass at the same tau may drop a few more
/// singular values.  Repeat (cheap: the ranks are the compressed ones) until no rank
/// changes (at most 4 times); the dropped energies add to the bound (triangle inequality),
/// and a pass that would take the bound above eps is not taken.
template <class Device>
H2Matrix<Device> refineToFixedPoint(H2Matrix<Device> C, const CompressionParams& params, CompressionStats& st,
                                    const TreePartition* partition = nullptr, PartExchange* exchange = nullptr) {
  const double norm2 = st.norm_fro * st.norm_fro;
  const double tau = st.threshold;
  st.refinement_passes = 0;
  for (int it = 0; it < params.max_refinement_passes && tau > 0; ++it) {
    CompressionStats s2;
    H2Matrix<Device> C2 = compressPass(C, params, s2, tau, norm2, partition, exchange);
    st.t_ortho += s2.t_ortho;
    st.t_weights_la += s2.t_weights_kernel + s2.t_weights_la;
    st.t_truncate += s2.t_truncate;
    st.t_project_la += s2.t_project_kernel + s2.t_project_la;
    ++st.refinement_passes;
    const bool same = C2.rankHost() == C.rankHost();
    if (!same && st.error_bound + s2.error_bound > params.eps) {
      // The bound must stay <= eps: keep the previous pass (only possible for small kappa).
      st.refinement_stopped_by_bound = true;
      break;
    }
    if (!same) {
      st.dropped_refinement += s2.dropped;
      st.error_bound += s2.error_bound;
      st.rank_min = s2.rank_min;
      st.rank_max = s2.rank_max;
      st.rank_mean = s2.rank_mean;
      C = std::move(C2);
    } else {
      break;  // fixed point: keep C (C2 equals it up to rounding)
    }
  }
  return C;
}
}  // namespace detail

namespace detail {
/// compress() and compressPart(): the passes over A (a part: with its partition and exchange),
/// the dense blocks copied, the checks and stats.
template <class Device>
H2Matrix<Device> compressStored(const H2Matrix<Device>& A, const CompressionParams& params,
                                const TreePartition* partition, PartExchange* exchange, CompressionStats* stats) {
  checkCompressionTolerance(params.eps);
  checkKappa(params.kappa);
  checkRefinementPasses(params.max_refinement_passes);
  if (A.numRows() == 0) throw std::invalid_argument("frach2::compress: the matrix is empty");
  CompressionStats st;
  st.eps = params.eps;
  st.before = A.memoryStats();
  H2Matrix<Device> out = refineToFixedPoint(compressPass(A, params, st, -1.0, -1.0, partition, exchange), params, st,
                                            partition, exchange);
  Kokkos::deep_copy(out.dense(), A.dense());
  Kokkos::fence();
  st.after = out.memoryStats();
  st.peak_rss_bytes = peakResidentBytes();
  if (!exchange) {
    requireFiniteValues(out, "compression");
  } else {  // (a part's values: every part throws together)
    std::string bad;
    try {
      requireFiniteValues(out, "compression");
    } catch (const std::exception& e) {
      bad = e.what();
    }
    if (exchange->anyFailed(!bad.empty()))
      throw std::runtime_error(bad.empty() ? "frach2::compress: another part's compressed values are not finite" : bad);
  }
  if (stats) *stats = st;
  return out;
}
}  // namespace detail

/// Compress an H^2 matrix to relative tolerance eps (see the criterion in FracH2_CompressTruncation.hpp).
template <class Device>
H2Matrix<Device> compress(const H2Matrix<Device>& A, const CompressionParams& params,
                          CompressionStats* stats = nullptr) {
  return detail::compressStored(A, params, nullptr, nullptr, stats);
}

/// compress() for a part of a distributed symmetric matrix (A.share()): every part calls it
/// alike with its partition and exchange; the result is the same part of the compressed whole
/// (the passes' per-cluster exchanges: FracH2_CompressDistributed.hpp).  The whole matrix:
/// compress(A, params).
template <class Device>
H2Matrix<Device> compressPart(const H2Matrix<Device>& A, const CompressionParams& params,
                              const TreePartition* partition, PartExchange* exchange,
                              CompressionStats* stats = nullptr) {
  if (A.share().whole()) return compress(A, params, stats);
  if (!partition || !exchange)
    throw std::invalid_argument("frach2::compressPart: a part needs its partition and exchange");
  return detail::compressStored(A, params, partition, exchange, stats);
}

template <class Device>
H2Matrix<Device> compress(const H2Matrix<Device>& A, double eps, CompressionStats* stats = nullptr) {
  CompressionParams p;
  p.eps = eps;
  return compress(A, p, stats);
}

}  // namespace frach2

#endif
