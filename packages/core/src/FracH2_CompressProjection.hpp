// FracH2_CompressProjection.hpp -- stage 4 of the compression, the output
// (CompressCore::makeProjectors, CompressCore::fillOutput): the new bases and transfers from
// the truncation's factors, and every coupling block projected onto the truncated bases.
//
//  4 Projection.  S'_ts = H_t S_ts H_s^T with H_t = G_t R_t (k_t x r0_t), from the stored
//    (compress) or regenerated (buildCompressedH2Matrix) S_ts.  Dense blocks are unchanged.
#ifndef FRACH2_COMPRESS_PROJECTION_HPP
#define FRACH2_COMPRESS_PROJECTION_HPP

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_CompressCore.hpp"
#include "FracH2_CompressDevice.hpp"  // projectBlocksOnDevice
#include "FracH2_CompressDistributed.hpp"  // exchangeNeeded
#include "FracH2_CongruentBlocks.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_Memory.hpp"

namespace frach2 {
namespace detail {

inline void CompressCore::makeProjectors() {
  H_off.assign(nn + 1, 0);
  for (i64 t = 0; t < nn; ++t) H_off[t + 1] = H_off[t] + (active(t) && present[t] ? i64(k[t]) * r0[t] : 0);
  H = hostAlloc("frach2::compress::H", H_off[nn]);
  hostParallelFor(0, nn, [&](const i64 t) {
    if (!active(t) || k[t] == 0 || !isRow(t)) return;
    MapM(H.data() + H_off[t], k[t], r0[t]) =
        CMapM(Gn[t].data(), k[t], r1[t]) * CMapM(R.data() + R_off[t], r1[t], r0[t]);
  });
  // A part: the projectors of the coupling columns of other parts.
  exchangeNeeded([&](i64 t) { return active(t) ? i64(k[t]) * r0[t] : i64(0); },
                 [&](i64 t) { return H.data() + H_off[t]; }, [&](i64 t) { return H.data() + H_off[t]; },
                 [](i64) { return true; });
}

template <class Device, class FetchFn, class DeviceFetchFn>
void CompressCore::fillOutput(H2Matrix<Device>& out, FetchFn&& fetch, double& t_kernel, double& t_la,
                              DeviceFetchFn&& device_fetch) {
  using dmem = typename Device::memory_space;
  using DevVals = Kokkos::View<double*, dmem>;
  double tk = compressClock();
  // Bases.
  {
    auto Uo = Kokkos::create_mirror_view(out.basis());
    auto uoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), out.basisOffset());
    const i64 lb = rowBegin(L);  // (a part: its leaves)
    hostParallelFor(0, rowEnd(L) - lb,
                         [&](const i64 i) {
                           const i64 t = lb + i;
                           const int kt = k[t], n = static_cast<int>(T->size(t));
                           if (kt == 0) return;
                           MapM(Uo.data() + uoff(i), n, kt) =
                               CMapM(Q.data() + q_off[t], n, r1[t]) *
                               CMapM(Gn[t].data(), kt, r1[t]).transpose();
                         });
    Kokkos::deep_copy(out.basis(), Uo);
  }
  // Transfers: E''_c = rows of P_parent.
  for (int l = 1; l <= L; ++l) {
    auto Eo = Kokkos::create_mirror_view(out.transfer(l));
    auto eoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), out.transferOffset(l));
    // (a part: its transfer range, TreeShare; the parents are its rows or shared ones)
    const i64 b0 = distributed() ? shares[me].transfer_begin[l] : ClusterTree::levelBegin(l);
    const i64 b1 = distributed() ? shares[me].transfer_end[l] : ClusterTree::levelEnd(l);
    for (i64 c = b0; c < b1; ++c) {
      const i64 p = ClusterTree::parent(c);
      const int kc = k[c], kp = k[p];
      if (kc == 0 || kp == 0) continue;
      const i64 first = (c == 2 * p + 1) ? 0 : k[2 * p + 1];
      const double* src = Pn[p].data() + first * kp;
      std::copy(src, src + i64(kc) * kp, Eo.data() + eoff(c - b0));
    }
    Kokkos::deep_copy(out.transfer(l), Eo);
  }
  makeProjectors();
  // Only H (and the raw blocks) are needed from here on.
  std::vector<std::vector<double>>().swap(Gn);
  std::vector<std::vector<double>>().swap(Pn);
  til = HostVals();
  gprod = HostVals();
  Q = HostVals();
  R = HostVals();
  E1 = HostVals();
  releaseWeights();
  releaseFreedHeap();
  // The projectors on Device (device_la with a device source of the raw blocks).
  constexpr bool has_device_fetch = !std::is_same<std::decay_t<DeviceFetchFn>, std::nullptr_t>::value;
  DevVals H_d, work_d;
  if (has_device_fetch && device_la) {
    H_d = DevVals(Kokkos::view_alloc("frach2::compress::H_device", Kokkos::WithoutInitializing), H.extent(0));
    Kokkos::deep_copy(H_d, H);
  }
  t_la += compressClock() - tk;
  // Couplings, a chunk of blocks at a time (the raw blocks of its classes within chunk_bytes).
  for (int l = top < 0 ? L + 1 : top; l <= L; ++l) {
    if (B->numCoupling(l) == 0) continue;
    const auto Pb = primaryBlocksOf(l);
    const auto& ooff = out.couplingOffsetHost(l);
    const auto& col = B->couplingCol(l);
    const i64 np = static_cast<i64>(Pb.block.size());
    const bool on_device = has_device_fetch && device_la;
    // (host: the level's values in a host mirror, copied up at the end; device: written in place)
    auto So = on_device ? typename H2Matrix<Device>::values_type::HostMirror()
                        : Kokkos::create_mirror_view(out.coupling(l));
    CongruentBlocks classes(*T, block_congruence);
    i64 a = 0;
    while (a < np) {
      std::vector<BlockReq> reqs;   // per block; .off: its class's raw block
      std::vector<BlockReq> evals;  // one per class (CongruentBlocks): what fetch() evaluates
      classes.clear();
      i64 off = 0;
      i64 e = a;
      while (e < np) {
        const i64 t = Pb.row[e], s = col[Pb.block[e]];
        i64 u = classes.find(t, s);
        if (u < 0) {
          const i64 sz = i64(r0[t]) * r0[s];
          if (e > a && double(off + sz) * 8.0 > chunk_bytes) break;
          u = classes.add(t, s);
          evals.push_back({t, s, Pb.block[e], off});
          off += sz;
        }
        reqs.push_back({t, s, Pb.block[e], evals[u].off});
        ++e;
      }
      blocks_requested += static_cast<i64>(reqs.size());
      blocks_evaluated += static_cast<i64>(evals.size());
      if constexpr (has_device_fetch) {
        if (on_device) {  // the raw blocks stay on Device; S' written in place there
          ProjectBatch pb;
          for (const BlockReq& rq : reqs) {
            pb.ht_off.push_back(H_off[rq.row]);
            pb.hs_off.push_back(H_off[rq.col]);
            pb.raw_off.push_back(rq.off);
            pb.out_off.push_back(ooff[localEntry(l, rq.bidx)]);
            pb.kt.push_back(k[rq.row]);
            pb.ks.push_back(k[rq.col]);
            pb.r0t.push_back(r0[rq.row]);
            pb.r0s.push_back(r0[rq.col]);
          }
          tk = compressClock();
          DevVals raw_d = device_fetch(l, evals);
          t_kernel += compressClock() - tk;
          tk = compressClock();
          projectBlocksOnDevice<Device>(H_d, raw_d, out.coupling(l), pb, work_d, device_work_bytes);
          t_la += compressClock() - tk;
          a = e;
          continue;
        }
      }
      const bool in_place = static_cast<bool>(stored_block);
      tk = compressClock();
      if (!in_place) {
        growHost(raw, off, "frach2::compress::raw");
        fetch(l, evals, raw.data());
      }
      t_kernel += compressClock() - tk;
      tk = compressClock();
      hostParallelFor(0, e - a, [&](const i64 q) {
        const BlockReq& rq = reqs[q];
        const i64 t = rq.row, s = rq.col;
        const int kt = k[t], ks = k[s];
        if (kt == 0 || ks == 0) return;
        CMapM Ht(H.data() + H_off[t], kt, r0[t]);
        CMapM Hs(H.data() + H_off[s], ks, r0[s]);
        MapM SH(scratch(0, std::size_t(r0[t]) * ks), r0[t], ks);  // S H_s^T (thread scratch: see S~)
        bool transposed = false;
        const double* src = in_place ? stored_block(l, rq, transposed) : raw.data() + rq.off;
        if (transposed)
          SH.noalias() = CMapM(src, r0[s], r0[t]).transpose() * Hs.transpose();
        else
          SH.noalias() = CMapM(src, r0[t], r0[s]) * Hs.transpose();
        // (symmetric: the mirror shares it)
        MapM(So.data() + ooff[localEntry(l, rq.bidx)], kt, ks).noalias() = Ht * SH;
      });
      t_la += compressClock() - tk;
      a = e;
    }
    if (!on_device) Kokkos::deep_copy(out.coupling(l), So);
  }
}

}  // namespace detail
}  // namespace frach2

#endif
