// FracH2_CompressWeights.hpp -- stage 2 of the compression (CompressCore::weights): the
// block-row weights, the far field a node's basis must represent, which the truncation's
// singular values measure.
//
//  2 Block-row weights (downsweep, levels top..L).  For node t, the far field of its rows
//    (own coupling blocks and those of all ancestors, restricted to t) is Q_t W_t with
//    W_t = [S~_ts1 ... S~_tsk, E'_t W_parent]; we keep a triangular Z_t with
//    Z_t Z_t^T = W_t W_t^T: Z_t^T = R of the QR of the stacked matrix
//    [ (E'_t Z_parent)^T ; S~_ts1^T ; ... ]  (r1_t columns).  For a non-symmetric kernel
//    the column blocks S~_st are stacked as well (the one basis must serve rows and columns).
//    Gram weights (CompressionParams::Weights, the default for eps >= 1e-8): G_t = W_t W_t^T
//    itself, G_t = E'_t G_parent E'_t^T + sum S~_ts S~_ts^T (+ S~_st^T S~_st), the products
//    formed once per class of congruent blocks: GEMMs only, no stack.  Step 3 then takes the
//    eigenpairs of Ehat G_t Ehat^T (the left singular vectors and sigma^2 of Ehat Z_t).
#ifndef FRACH2_COMPRESS_WEIGHTS_HPP
#define FRACH2_COMPRESS_WEIGHTS_HPP

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <utility>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_BlockTree.hpp"
#include "FracH2_CompressCore.hpp"
#include "FracH2_CompressDevice.hpp"  // gramRowsOnDevice
#include "FracH2_CongruentBlocks.hpp"
#include "FracH2_HostParallel.hpp"

namespace frach2 {
namespace detail {
/// Index of block (row, col) in the level-l CSR of B (columns sorted), -1 if absent.
inline i64 findCouplingBlock(const BlockTree& B, int l, i64 row, i64 col) {
  const auto& ptr = B.couplingRowPtr(l);
  const auto& cl = B.couplingCol(l);
  const i64 i = row - ClusterTree::levelBegin(l);
  auto b = std::lower_bound(cl.begin() + ptr[i], cl.begin() + ptr[i + 1], col);
  if (b == cl.begin() + ptr[i + 1] || *b != col) return -1;
  return static_cast<i64>(b - cl.begin());
}

template <class Device, class FetchFn>
void CompressCore::weights(FetchFn&& fetch, double& t_kernel, double& t_la) {
  if (top < 0) return;
  using dmem = typename Device::memory_space;
  using DevVals = Kokkos::View<double*, dmem>;
  const bool on_device = gram && device_la;
  DevVals Zg_d, E1_d, prod_d, work_d;  // on_device: the pool, E', the chunk's class products, work
  // Stack heights -> widths w_t.
  for (int l = top; l <= L; ++l) {
    const auto& ptr = B->couplingRowPtr(l);
    const auto& col = B->couplingCol(l);
    const i64 b0 = ClusterTree::levelBegin(l);
    for (i64 i = 0; i < ClusterTree::levelSize(l); ++i) {
      const i64 t = b0 + i;
      i64 m = l > top ? w[ClusterTree::parent(t)] : 0;
      for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) m += (symmetric ? 1 : 2) * i64(r1[col[b]]);
      w[t] = static_cast<int>(std::min<i64>(m, r1[t]));
    }
  }
  if (!gram) Zn.assign(nn, std::vector<double>());
  if (gram) {
    zg_off.assign(nn + 1, 0);
    for (i64 t = 0; t < nn; ++t) {
      const int l = ClusterTree::levelOf(t);
      const bool row = l >= top && t >= rowBegin(l) && t < rowEnd(l);
      zg_off[t + 1] = zg_off[t] + (row ? i64(r1[t]) * (r1[t] + 1) / 2 : 0);
    }
    Zg = hostAlloc("frach2::compress::gram", zg_off[nn]);
    if (on_device) {
      Zg_d = DevVals(Kokkos::view_alloc("frach2::compress::gram_device", Kokkos::WithoutInitializing), zg_off[nn]);
      E1_d = DevVals(Kokkos::view_alloc("frach2::compress::E1_device", Kokkos::WithoutInitializing), E1.extent(0));
      Kokkos::deep_copy(E1_d, E1);
    }
  }

  for (int l = top; l <= L; ++l) {
    const auto& ptr = B->couplingRowPtr(l);
    const auto& col = B->couplingCol(l);
    const i64 b0 = ClusterTree::levelBegin(l), nrow = rowEnd(l) - b0;
    const double count = countsLevel(l) ? 1.0 : 0.0;
    CongruentBlocks classes(*T, block_congruence);
    i64 a = rowBegin(l) - b0;
    while (a < nrow) {
      // Chunk of rows [a, e): bounded bytes of the raw blocks evaluated (one per class).
      i64 e = a;
      double bytes = 0;
      classes.clear();
      // (block (t, s) of row e, and for a non-symmetric kernel its mirror (s, t) too)
      auto forRowBlocks = [&](i64 row, auto&& f) {
        for (i64 b = ptr[row]; b < ptr[row + 1]; ++b) {
          f(b0 + row, col[b]);
          if (!symmetric) f(col[b], b0 + row);
        }
      };
      while (e < nrow) {
        double rb = 0;  // the row's blocks in no class of the chunk yet
        // (gram: and its class's two products S~ S~^T, S~^T S~, in the same budget)
        forRowBlocks(e, [&](i64 r, i64 c) {
          if (classes.find(r, c) < 0)
            rb += 8.0 * (double(r0[r]) * r0[c] + (gram ? double(r1[r]) * r1[r] + double(r1[c]) * r1[c] : 0.0));
        });
        if (e > a && bytes + rb > chunk_bytes) break;
        bytes += rb;
        forRowBlocks(e, [&](i64 r, i64 c) {
          if (classes.find(r, c) < 0) classes.add(r, c);
        });
        ++e;
      }
      const i64 ta = b0 + a, te = b0 + e;
      auto inC = [&](i64 x) { return x >= ta && x < te; };
      // Blocks to evaluate (one per class) and contributions per row.
      std::vector<BlockReq> reqs;   // per entry; .off: its class's raw block
      std::vector<BlockReq> evals;  // per class: what fetch() evaluates
      std::vector<i64> cls;         // per entry: its class
      std::vector<char> to_row, to_col;
      std::vector<std::vector<std::pair<i64, bool>>> contrib(e - a);  // (entry, as row)
      i64 off = 0;
      classes.clear();
      auto add = [&](i64 r, i64 c, i64 bidx, bool row_side, bool col_side) {
        const i64 q = static_cast<i64>(reqs.size());
        i64 u = classes.find(r, c);
        if (u < 0) {
          u = classes.add(r, c);
          evals.push_back({r, c, bidx, off});
          off += i64(r0[r]) * r0[c];
        }
        reqs.push_back({r, c, bidx, evals[u].off});
        cls.push_back(u);
        to_row.push_back(row_side);
        to_col.push_back(col_side);
        if (row_side) contrib[r - ta].push_back({q, true});
        if (col_side) contrib[c - ta].push_back({q, false});
      };
      for (i64 t = ta; t < te; ++t) {
        const i64 i = t - b0;
        for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) {
          const i64 s = col[b];
          if (symmetric) {
            if (inC(s) && s < t) continue;
            add(t, s, b, true, inC(s) && s != t);
          } else {
            add(t, s, b, true, inC(s));
          }
        }
        if (!symmetric)
          for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) {
            const i64 s = col[b];  // structurally symmetric: (s, t) exists
            if (inC(s)) continue;
            const i64 mb = findCouplingBlock(*B, l, s, t);
            if (mb < 0) throw std::logic_error("frach2::compress: block structure is not symmetric");
            add(s, t, mb, false, true);
          }
      }
      blocks_requested += static_cast<i64>(reqs.size());
      blocks_evaluated += static_cast<i64>(evals.size());
      double tk = compressClock();
      growHost(raw, off, "frach2::compress::raw");
      fetch(l, evals, raw.data());
      t_kernel += compressClock() - tk;
      tk = compressClock();
      // S~ = R_r S R_c^T once per class (congruent rows share R: orthogonalize's classes).
      std::vector<i64> toff(evals.size() + 1, 0);
      for (std::size_t u = 0; u < evals.size(); ++u)
        toff[u + 1] = toff[u] + i64(r1[evals[u].row]) * r1[evals[u].col];
      growHost(til, toff.back(), "frach2::compress::tilde");
      // Gram weights: per class the products its entries add, S~ S~^T (as a row: block (t, s))
      // and S~^T S~ (as a column: block (s, t)), once per class.
      std::vector<i64> prow_off, pcol_off;
      if (gram) {
        std::vector<char> as_row(evals.size(), 0), as_col(evals.size(), 0);
        for (std::size_t q = 0; q < reqs.size(); ++q) {
          if (to_row[q]) as_row[cls[q]] = 1;
          if (to_col[q]) as_col[cls[q]] = 1;
        }
        prow_off.assign(evals.size() + 1, 0);
        pcol_off.assign(evals.size() + 1, 0);
        i64 po = 0;
        for (std::size_t u = 0; u < evals.size(); ++u) {
          prow_off[u] = po;
          po += as_row[u] ? i64(r1[evals[u].row]) * r1[evals[u].row] : 0;
          pcol_off[u] = po;
          po += as_col[u] ? i64(r1[evals[u].col]) * r1[evals[u].col] : 0;
        }
        prow_off[evals.size()] = pcol_off[evals.size()] = po;
        growHost(gprod, po, "frach2::compress::gram_products");
      }
      std::vector<double> nrm(evals.size(), 0.0);
      hostParallelFor(0, static_cast<i64>(evals.size()),
          [&](const i64 u) {
            const BlockReq& rq = evals[u];
            const i64 r = rq.row, c = rq.col;
            CMapM S(raw.data() + rq.off, r0[r], r0[c]);
            CMapM Rr(R.data() + R_off[r], r1[r], r0[r]);
            CMapM Rc(R.data() + R_off[c], r1[c], r0[c]);
            MapM St(til.data() + toff[u], r1[r], r1[c]);
            // (the product R_r S in thread scratch: an Eigen temporary per block was a fresh
            // heap block, i.e. page faults and zeroing, on every call)
            MapM RS(scratch(1, std::size_t(r1[r]) * r0[c]), r1[r], r0[c]);
            RS.noalias() = Rr * S;
            St.noalias() = RS * Rc.transpose();
            nrm[u] = St.squaredNorm();
            if (gram) {
              if (pcol_off[u] > prow_off[u])
                MapM(gprod.data() + prow_off[u], r1[r], r1[r]).noalias() = St * St.transpose();
              if (prow_off[u + 1] > pcol_off[u])
                MapM(gprod.data() + pcol_off[u], r1[c], r1[c]).noalias() = St.transpose() * St;
            }
          });
      for (std::size_t q = 0; q < reqs.size(); ++q)
        norm2_far += count * nrm[cls[q]] * (symmetric ? double(to_row[q] + to_col[q]) : double(to_row[q]));
      if (on_device) {
        // G_t for the rows of the chunk in Device's execution space: the same sums as the host
        // branch below (w_t and the rows' product lists here, the products by gramRowsOnDevice).
        GramRowBatch gb;
        for (i64 t = ta; t < te; ++t) {
          const int rt = r1[t];
          if (rt == 0 || w[t] == 0) continue;
          const i64 p = ClusterTree::parent(t);
          const int wp = (l > top) ? w[p] : 0;
          i64 height = wp;
          const std::size_t c_begin = gb.c_off.size();
          for (const auto& cq : contrib[t - ta]) {
            const i64 u = cls[cq.first];
            gb.c_off.push_back(cq.second ? prow_off[u] : pcol_off[u]);
            height += r1[cq.second ? reqs[cq.first].col : reqs[cq.first].row];
          }
          w[t] = static_cast<int>(std::min<i64>(height, rt));
          if (w[t] == 0) {
            gb.c_off.resize(c_begin);
            continue;
          }
          gb.g_off.push_back(zg_off[t]);
          gb.gp_off.push_back(wp > 0 ? zg_off[p] : -1);
          gb.e_off.push_back(wp > 0 ? E1_off[t] : 0);
          gb.rt.push_back(rt);
          gb.rp.push_back(wp > 0 ? r1[p] : 0);
          gb.c_ptr.push_back(static_cast<i64>(gb.c_off.size()));
        }
        const i64 po = prow_off[evals.size()];
        if (static_cast<i64>(prod_d.extent(0)) < po) {
          const i64 cap = std::max<i64>(po, static_cast<i64>(1.25 * double(prod_d.extent(0))));
          prod_d = DevVals();
          prod_d = DevVals(Kokkos::view_alloc("frach2::compress::gram_products_device", Kokkos::WithoutInitializing),
                           static_cast<std::size_t>(cap));
        }
        if (po > 0)
          Kokkos::deep_copy(Kokkos::subview(prod_d, std::make_pair(i64(0), po)),
                            Kokkos::subview(gprod, std::make_pair(i64(0), po)));
        gramRowsOnDevice<Device>(Zg_d, E1_d, prod_d, gb, work_d, device_work_bytes);
        t_la += compressClock() - tk;
        a = e;
        continue;
      }
      // Z_t for the rows of the chunk.
      hostParallelFor(ta, te, [&](const i64 t) {
            const int rt = r1[t];
            if (rt == 0 || w[t] == 0) return;
            const i64 p = ClusterTree::parent(t);
            const int wp = (l > top) ? w[p] : 0;
            if (gram) {  // G_t = E'_t G_p E'_t^T + the class products of its blocks
              MapM G(scratch(2, std::size_t(rt) * rt), rt, rt);
              if (wp > 0) {
                CMapM Et(E1.data() + E1_off[t], rt, r1[p]);
                double* Gp = scratch(0, std::size_t(r1[p]) * r1[p]);
                unpackGram(p, Gp);
                MapM EG(scratch(1, std::size_t(rt) * r1[p]), rt, r1[p]);  // (scratch: see S~)
                EG.noalias() = Et * CMapM(Gp, r1[p], r1[p]);
                G.noalias() = EG * Et.transpose();
              } else {
                G.setZero();
              }
              i64 height = wp;  // the QR path's stack height: rank(W_t) <= min(height, r1_t)
              for (const auto& cq : contrib[t - ta]) {
                const i64 u = cls[cq.first];
                G += CMapM(gprod.data() + (cq.second ? prow_off[u] : pcol_off[u]), rt, rt);
                height += r1[cq.second ? reqs[cq.first].col : reqs[cq.first].row];
              }
              // w_t: the most singular values W_t can have (the truncation keeps no more: the
              // other eigenvalues of G_t are rounding noise, which a tau below ~1e-8 sigma_max
              // would otherwise keep); 0: no far field
              w[t] = static_cast<int>(std::min<i64>(height, rt));
              if (w[t] > 0) packGram(t, G.data());
              return;
            }
            i64 m = wp;
            for (const auto& cq : contrib[t - ta]) {
              const BlockReq& rq = reqs[cq.first];
              m += r1[cq.second ? rq.col : rq.row];
            }
            MapCol M(scratch(0, std::size_t(m) * rt), m, rt);
            i64 row = 0;
            if (wp > 0) {
              M.topRows(wp).noalias() = (CMapM(Zn[p].data(), r1[p], wp).transpose() *
                                         CMapM(E1.data() + E1_off[t], rt, r1[p]).transpose());
              row = wp;
            }
            for (const auto& cq : contrib[t - ta]) {
              const BlockReq& rq = reqs[cq.first];
              CMapM St(til.data() + toff[cls[cq.first]], r1[rq.row], r1[rq.col]);
              if (cq.second) {  // block (t, s): S~^T is r1_s x r1_t
                M.middleRows(row, r1[rq.col]) = St.transpose();
                row += r1[rq.col];
              } else {  // block (s, t): S~ is r1_s x r1_t
                M.middleRows(row, r1[rq.row]) = St;
                row += r1[rq.row];
              }
            }
            if (m == 0) { w[t] = 0; return; }
            const int wt = static_cast<int>(std::min<i64>(m, rt));
            Eigen::HouseholderQR<Eigen::Ref<ColMat>> qr(M);
            const RowMat Rt = qr.matrixQR().topRows(wt).template triangularView<Eigen::Upper>();
            if (!(z_drop > 0)) {
              w[t] = wt;
              Zn[t].resize(std::size_t(rt) * wt);
              MapM(Zn[t].data(), rt, wt) = Rt.transpose();
              return;
            }
            // Z_t only matters through Z_t Z_t^T = Rt^T Rt: keep the leading rows of a pivoted
            // QR of Rt (Rt P = Q2 R2) whose trailing rows have Frobenius norm <= z_drop, so
            // that Z' Z'^T differs from Z Z^T by <= z_drop^2 in norm (see z_drop).
            Eigen::ColPivHouseholderQR<RowMat> pqr(Rt);
            const RowMat R2 = pqr.matrixR().topRows(wt).template triangularView<Eigen::Upper>();
            int kp = wt;
            double tail = 0;
            const double drop2 = z_drop * z_drop;
            while (kp > 0) {
              const double rn = R2.row(kp - 1).squaredNorm();
              if (tail + rn > drop2) break;
              tail += rn;
              --kp;
            }
            w[t] = kp;
            Zn[t].resize(std::size_t(rt) * kp);
            if (kp > 0)
              MapM(Zn[t].data(), rt, kp) = (R2.topRows(kp) * pqr.colsPermutation().transpose()).transpose();
          });
      t_la += compressClock() - tk;
      a = e;
    }
  }
  if (on_device) {  // the truncation reads G on the host
    const double tk = compressClock();
    Kokkos::deep_copy(Zg, Zg_d);
    t_la += compressClock() - tk;
  }
  if (distributed()) norm2_far = exchange->sumAll(norm2_far);
}

}  // namespace detail
}  // namespace frach2

#endif
