// FracH2_CompressDistributed.hpp -- CompressCore on one part of a TreePartition: which nodes'
// factors a part needs from the others, the exchanges that bring them (per cluster, never a
// block), and the congruence classes a part may share.
//
// DISTRIBUTED (buildCompressedH2MatrixPart): each part of a TreePartition runs the four
// stages on its rows only (CompressCore::setPartition): leaf QRs and the upsweep of its subtrees;
// then one exchange of the R factors of the clusters it needs from the others (the split level's
// nodes, for the shared levels above the split, which every part computes alike, and the
// coupling columns of its rows, for S~ = R_t S R_s^T); the weights of its rows (norms summed
// over the parts); per threshold try of the truncation one gather of the ranks and of the split
// level's G; the projectors H of its coupling columns; its blocks.  Messages are per cluster
// (PartExchange::allToAll, a few dozen calls), never a block.  The result equals the slice of the
// whole build (same ranks, same bound, products to rounding; tested on 1-4 MPI ranks).
// Congruent bases are shared only within a part and only along whole subtrees: the QR of a
// rank-deficient leaf basis is not unique, so congruent nodes orthogonalised on two parts hold
// different (equally valid) factors, and a parent may reuse another's R and E' only if their
// children's factors are the same numbers (CompressCore::localCongruence).  Classes of congruent
// coupling blocks (blockCongruence) follow each node's owner, so a pair across two parts is
// stored by each side from its own class's raw block: the two orientations are transposes to
// rounding, not bit for bit.
#ifndef FRACH2_COMPRESS_DISTRIBUTED_HPP
#define FRACH2_COMPRESS_DISTRIBUTED_HPP

#include <algorithm>
#include <array>
#include <cstddef>
#include <map>
#include <stdexcept>
#include <vector>

#include "FracH2_CompressCore.hpp"

namespace frach2 {
namespace detail {

inline void CompressCore::setPartition(const TreePartition& P, int part, PartExchange* ex) {
  partition = &P;
  exchange = ex;
  me = part;
  present.assign(nn, 1);
  if (!distributed()) return;
  if (!ex || ex->parts() != P.parts || ex->part() != part)
    throw std::invalid_argument("frach2::compress: the PartExchange is not of this partition's part");
  shares.clear();
  for (int q = 0; q < P.parts; ++q) shares.push_back(shareOf(*T, P, q));
  need.assign(P.parts, {});
  for (int q = 0; q < P.parts; ++q) {
    std::vector<i64>& nq = need[q];
    const TreeShare& sq = shares[q];
    if (top >= 0) {
      for (int l = std::max(top, P.level); l <= L; ++l) {
        const auto& ptr = B->couplingRowPtr(l);
        const auto& col = B->couplingCol(l);
        const i64 lv = ClusterTree::levelBegin(l);
        for (i64 g = ptr[sq.row_begin[l] - lv]; g < ptr[sq.row_end[l] - lv]; ++g)
          if (!sq.ownsRow(l, col[g])) nq.push_back(col[g]);
      }
      if (top < P.level)
        for (i64 t = ClusterTree::levelBegin(P.level); t < ClusterTree::levelEnd(P.level); ++t)
          if (!sq.ownsRow(P.level, t)) nq.push_back(t);
    }
    std::sort(nq.begin(), nq.end());
    nq.erase(std::unique(nq.begin(), nq.end()), nq.end());
  }
  for (i64 t = 0; t < nn; ++t) present[t] = isRow(t);
  for (i64 t : need[me]) present[t] = 1;
}

inline std::vector<i64> CompressCore::localCongruence(const std::vector<i64>& congruent) const {
  if (!distributed()) return congruent;
  std::vector<i64> rep(nn);
  for (i64 t = 0; t < nn; ++t) rep[t] = t;
  for (int l = L; l >= 0; --l) {
    std::map<std::array<i64, 3>, i64> first;  // (class, children's reps) -> first row of this part
    for (i64 t = rowBegin(l); t < rowEnd(l); ++t) {
      const std::array<i64, 3> key = {congruent[t], l < L ? rep[2 * t + 1] : -1, l < L ? rep[2 * t + 2] : -1};
      rep[t] = first.emplace(key, t).first->second;
    }
  }
  return rep;
}

inline std::vector<i64> CompressCore::blockCongruence(const std::vector<i64>& congruent) const {
  if (!distributed()) return congruent;
  std::vector<i64> rep(nn);
  for (i64 t = 0; t < nn; ++t) rep[t] = t;
  // (localCongruence's rule on each part's rows; its keys look only downwards, so the levels at
  // and below the split give each part's reps there exactly)
  for (int q = 0; q < partition->parts; ++q)
    for (int l = L; l >= partition->level; --l) {
      std::map<std::array<i64, 3>, i64> first;
      for (i64 t = shares[q].row_begin[l]; t < shares[q].row_end[l]; ++t) {
        const std::array<i64, 3> key = {congruent[t], l < L ? rep[2 * t + 1] : -1, l < L ? rep[2 * t + 2] : -1};
        rep[t] = first.emplace(key, t).first->second;
      }
    }
  return rep;
}

template <class SizeFn, class SrcFn, class DstFn, class KeepFn>
void CompressCore::exchangeNeeded(SizeFn&& size, SrcFn&& src, DstFn&& dst, KeepFn&& keep) {
  if (!distributed()) return;
  const int P = partition->parts;
  std::vector<std::vector<double>> send(P);
  for (int q = 0; q < P; ++q) {
    if (q == me) continue;
    for (i64 t : need[q]) {
      if (!keep(t) || partition->ownerOf(t) != me) continue;
      const double* v = src(t);
      send[q].insert(send[q].end(), v, v + size(t));
    }
  }
  const auto recv = exchange->allToAll(send);
  std::vector<std::size_t> at(P, 0);
  for (i64 t : need[me]) {
    if (!keep(t)) continue;
    const int p = partition->ownerOf(t);
    const std::size_t n = static_cast<std::size_t>(size(t));
    if (at[p] + n > recv[p].size()) throw std::logic_error("frach2::compress: a part sent fewer factors than expected");
    std::copy(recv[p].begin() + at[p], recv[p].begin() + at[p] + n, dst(t));
    at[p] += n;
  }
}

inline void CompressCore::gatherOwned(std::vector<int>& v) {
  if (!distributed()) return;
  const int P = partition->parts;
  std::vector<double> mine;
  for (int l = partition->level; l <= L; ++l)
    for (i64 t = rowBegin(l); t < rowEnd(l); ++t) mine.push_back(v[t]);
  const auto recv = exchange->allToAll(std::vector<std::vector<double>>(P, mine));
  for (int p = 0; p < P; ++p) {
    if (p == me) continue;
    std::size_t at = 0;
    for (int l = partition->level; l <= L; ++l)
      for (i64 t = shares[p].row_begin[l]; t < shares[p].row_end[l]; ++t) v[t] = static_cast<int>(recv[p].at(at++));
  }
}

}  // namespace detail
}  // namespace frach2

#endif
