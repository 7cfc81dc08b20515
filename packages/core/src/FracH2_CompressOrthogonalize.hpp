// FracH2_CompressOrthogonalize.hpp -- stage 1 of the compression (CompressCore::orthogonalize):
// orthonormal nested bases from the input ones, so that the later stages work in coordinates
// where the norms of the small blocks are those of the matrix.
//
//  1 Orthogonalise (upsweep).  Leaf: U_t = Q_t R_t (Householder QR, r1_t = min(|t|, r0_t)).
//    Parent p of c1, c2: [R_c1 E_c1; R_c2 E_c2] = Qhat R_p, r1_p = min(r1_c1 + r1_c2, r0_p);
//    the new transfers E'_c are the row blocks of Qhat, so U_p = Q_p R_p with Q_p
//    orthonormal and nested.  Couplings in these bases: S~_ts = R_t S_ts R_s^T.
#ifndef FRACH2_COMPRESS_ORTHOGONALIZE_HPP
#define FRACH2_COMPRESS_ORTHOGONALIZE_HPP

#include <cstddef>
#include <vector>

#include <Eigen/Dense>

#include "FracH2_CompressCore.hpp"
#include "FracH2_CompressDistributed.hpp"  // exchangeNeeded
#include "FracH2_HostParallel.hpp"

namespace frach2 {
namespace detail {

template <class LeafFn, class PrepFn, class TransferFn>
void CompressCore::orthogonalize(LeafFn&& leafBasis, PrepFn&& prepareTransfers, TransferFn&& transfer,
                                 const std::vector<i64>* congruent) {
  if (top < 0) return;
  const bool share = congruent != nullptr && static_cast<i64>(congruent->size()) == nn;
  auto owner = [&](i64 t) { return share ? (*congruent)[t] : t; };
  // E'_c is a row block of its parent's QR: shared when the parent is.
  auto e1Owner = [&](i64 c) {
    if (!share || c == 0) return c;
    const i64 p = ClusterTree::parent(c), rp = (*congruent)[p];
    return rp == p ? c : c - (2 * p + 1) + (2 * rp + 1);
  };
  q_off.assign(nn + 1, 0);
  R_off.assign(nn + 1, 0);
  E1_off.assign(nn + 1, 0);
  i64 nq = 0, nr = 0, ne = 0;
  shared_nodes = 0;
  for (i64 t = 0; t < nn; ++t) {
    const bool leaf = T->isLeaf(t);
    if (owner(t) == t) {
      q_off[t] = nq;
      R_off[t] = nr;
      // (a part: Q of its own leaves, R of its rows and of the needed nodes, E' below its rows)
      nq += leaf && active(t) && isRow(t) ? T->size(t) * r1[t] : 0;
      nr += active(t) && present[t] ? i64(r1[t]) * r0[t] : 0;
    } else {
      q_off[t] = q_off[owner(t)];
      R_off[t] = R_off[owner(t)];
      shared_nodes += active(t) ? 1 : 0;
    }
    if (e1Owner(t) == t) {
      E1_off[t] = ne;
      ne += t > 0 && ClusterTree::levelOf(t) > top && isRow(ClusterTree::parent(t))
                ? i64(r1[t]) * r1[ClusterTree::parent(t)]
                : 0;
    } else {
      E1_off[t] = E1_off[e1Owner(t)];
    }
  }
  q_off[nn] = nq;
  R_off[nn] = nr;
  E1_off[nn] = ne;
  Q = hostAlloc("frach2::compress::Q", q_off[nn]);
  R = hostAlloc("frach2::compress::R", R_off[nn]);
  E1 = hostAlloc("frach2::compress::E1", E1_off[nn]);
  // Leaves.
  hostParallelFor(rowBegin(L), rowEnd(L),
      [&](const i64 t) {
        const int n = static_cast<int>(T->size(t)), a = r0[t], b = r1[t];
        if (b == 0 || owner(t) != t) return;
        ColMat U = CMapM(leafBasis(t), n, a);
        Eigen::HouseholderQR<Eigen::Ref<ColMat>> qr(U);
        MapM Qt(Q.data() + q_off[t], n, b);
        Qt = qr.householderQ() * ColMat::Identity(n, b);
        MapM Rt(R.data() + R_off[t], b, a);
        Rt = qr.matrixQR().topRows(b).template triangularView<Eigen::Upper>();
      });
  // Upsweep.  A part: its subtrees up to the split, then the R of the nodes it needs from the
  // others (the split level's for the shared levels, the coupling columns' for the weights).
  bool exchanged = false;
  auto exchangeR = [&] {
    exchanged = true;
    exchangeNeeded([&](i64 t) { return i64(r1[t]) * r0[t]; }, [&](i64 t) { return R.data() + R_off[t]; },
                   [&](i64 t) { return R.data() + R_off[t]; }, [](i64) { return true; });
  };
  for (int l = L - 1; l >= top; --l) {
    if (l + 1 == splitLevel() && distributed()) exchangeR();
    prepareTransfers(l + 1);
    hostParallelFor(rowBegin(l), rowEnd(l),
        [&](const i64 p) {
          const i64 c1 = 2 * p + 1, c2 = 2 * p + 2;
          const int m1 = r1[c1], m2 = r1[c2], a = r0[p], b = r1[p];
          if (b == 0 || owner(p) != p) return;
          MapCol M(scratch(0, std::size_t(m1 + m2) * a), m1 + m2, a);
          M.topRows(m1).noalias() = CMapM(R.data() + R_off[c1], m1, r0[c1]) * CMapM(transfer(c1), r0[c1], a);
          M.bottomRows(m2).noalias() = CMapM(R.data() + R_off[c2], m2, r0[c2]) * CMapM(transfer(c2), r0[c2], a);
          Eigen::HouseholderQR<Eigen::Ref<ColMat>> qr(M);
          MapCol Qh(scratch(1, std::size_t(m1 + m2) * b), m1 + m2, b);
          Qh.setIdentity();
          Qh.applyOnTheLeft(qr.householderQ());
          MapM(E1.data() + E1_off[c1], m1, b) = Qh.topRows(m1);
          MapM(E1.data() + E1_off[c2], m2, b) = Qh.bottomRows(m2);
          MapM(R.data() + R_off[p], b, a) =
              qr.matrixQR().topRows(b).template triangularView<Eigen::Upper>();
        });
  }
  if (distributed() && !exchanged) exchangeR();
}

}  // namespace detail
}  // namespace frach2

#endif
