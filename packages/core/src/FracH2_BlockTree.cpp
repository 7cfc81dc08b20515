// FracH2_BlockTree.cpp -- dual traversal, structure queries, the block structure as a PNG image.
#include "FracH2_BlockTree.hpp"
#include "FracH2_Png.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace frach2 {

bool BlockTree::admissible(const ClusterTree& tree, index_type t, index_type s, double eta,
                           Admissibility form, double min_gap) {
  if (min_gap > 0.0) {
    double g2 = 0.0;  // squared distance between the two bounding boxes
    for (int k = 0; k < tree.dim(); ++k) {
      const double gap = std::max({0.0, tree.boxLo(s)[k] - tree.boxHi(t)[k], tree.boxLo(t)[k] - tree.boxHi(s)[k]});
      g2 += gap * gap;
    }
    // Ties (a gap equal to min_gap in real arithmetic, common on grids) are inadmissible,
    // as for eta below, whatever the rounding of g2.
    if (g2 < min_gap * min_gap * (1.0 + 2.0 * kAdmissibilityTieTolerance)) return false;
  }
  const double* ct = tree.center(t);
  const double* cs = tree.center(s);
  double d2 = 0.0;
  for (int k = 0; k < tree.dim(); ++k) d2 += (ct[k] - cs[k]) * (ct[k] - cs[k]);
  const double dist = std::sqrt(d2), avg_diam = 0.5 * (tree.diameter(t) + tree.diameter(s));
  // Regular point sets (uniform grids) meet exact ties, eta dist == avg_diam in real
  // arithmetic; rounding (and whether the compiler contracts d2 into FMAs) would decide
  // them either way, so the block structure would depend on the ISA flags.  A tie within
  // kAdmissibilityTieTolerance (relative) is inadmissible on every machine.
  const double margin = 1.0 + kAdmissibilityTieTolerance;
  if (form == Admissibility::EtaTimesDistance) return eta * dist > avg_diam * margin;
  return dist > eta * avg_diam * margin;
}

BlockTree::BlockTree(const ClusterTree& tree, const BlockTreeParams& params) {
  if (!(params.eta > 0.0) || !std::isfinite(params.eta)) {
    std::ostringstream os;
    os << "frach2::BlockTree: \"Eta\" = " << params.eta << ", expected a finite number > 0";
    throw std::invalid_argument(os.str());
  }
  eta_ = params.eta;
  form_ = params.admissibility;
  if (!(params.min_gap >= 0.0) || !std::isfinite(params.min_gap)) {
    std::ostringstream os;
    os << "frach2::BlockTree: \"Minimum gap\" = " << params.min_gap << ", expected a finite number >= 0";
    throw std::invalid_argument(os.str());
  }
  min_gap_ = params.min_gap;
  num_levels_ = tree.numLevels();
  const int L = tree.leafLevel();
  cpl_ptr_.assign(num_levels_, {});
  cpl_col_.assign(num_levels_, {});

  std::vector<std::pair<index_type, index_type>> cur, next, cpl, dense;
  if (tree.size(0) > 0) cur.emplace_back(0, 0);
  for (int l = 0; l <= L; ++l) {
    cpl.clear();
    next.clear();
    for (const auto& p : cur) {
      const index_type t = p.first, s = p.second;
      if (admissible(tree, t, s, eta_, form_, min_gap_)) {
        cpl.push_back(p);
      } else if (l == L) {
        dense.push_back(p);
      } else {
        for (int a = 0; a < 2; ++a)
          for (int b = 0; b < 2; ++b) {
            const index_type tc = tree.child(t, a), sc = tree.child(s, b);
            if (tree.size(tc) > 0 && tree.size(sc) > 0) next.emplace_back(tc, sc);
          }
      }
    }
    std::sort(cpl.begin(), cpl.end());
    const index_type lb = ClusterTree::levelBegin(l), ln = ClusterTree::levelSize(l);
    auto& ptr = cpl_ptr_[l];
    auto& col = cpl_col_[l];
    ptr.assign(ln + 1, 0);
    col.resize(cpl.size());
    for (std::size_t b = 0; b < cpl.size(); ++b) {
      ++ptr[cpl[b].first - lb + 1];
      col[b] = cpl[b].second;
    }
    for (index_type i = 0; i < ln; ++i) ptr[i + 1] += ptr[i];
    std::swap(cur, next);
  }
  std::sort(dense.begin(), dense.end());
  const index_type lb = ClusterTree::levelBegin(L), ln = ClusterTree::levelSize(L);
  dense_ptr_.assign(ln + 1, 0);
  dense_col_.resize(dense.size());
  for (std::size_t b = 0; b < dense.size(); ++b) {
    ++dense_ptr_[dense[b].first - lb + 1];
    dense_col_[b] = dense[b].second;
  }
  for (index_type i = 0; i < ln; ++i) dense_ptr_[i + 1] += dense_ptr_[i];
}

BlockTree::index_type BlockTree::numCouplingTotal() const {
  index_type s = 0;
  for (int l = 0; l < num_levels_; ++l) s += numCoupling(l);
  return s;
}

BlockTree::index_type BlockTree::maxCouplingPerRow() const {
  index_type m = 0;
  for (int l = 0; l < num_levels_; ++l)
    for (std::size_t i = 0; i + 1 < cpl_ptr_[l].size(); ++i)
      m = std::max(m, cpl_ptr_[l][i + 1] - cpl_ptr_[l][i]);
  return m;
}

BlockTree::index_type BlockTree::maxDensePerRow() const {
  index_type m = 0;
  for (std::size_t i = 0; i + 1 < dense_ptr_.size(); ++i)
    m = std::max(m, dense_ptr_[i + 1] - dense_ptr_[i]);
  return m;
}

BlockTree::index_type BlockTree::sparsityConstant() const {
  index_type m = 0;
  for (int l = 0; l < num_levels_; ++l)
    for (std::size_t i = 0; i + 1 < cpl_ptr_[l].size(); ++i) {
      index_type c = cpl_ptr_[l][i + 1] - cpl_ptr_[l][i];
      if (l == num_levels_ - 1) c += dense_ptr_[i + 1] - dense_ptr_[i];
      m = std::max(m, c);
    }
  return m;
}

void writeBlockStructurePNG(const ClusterTree& tree, const BlockTree& blocks,
                            const std::string& filename, int pixels) {
  const std::int64_t n = tree.numPoints();
  const int P = pixels > 0 ? pixels : static_cast<int>(std::min<std::int64_t>(n, 1024));
  std::vector<unsigned char> img(static_cast<std::size_t>(P) * P * 3, 255);
  auto px = [&](std::int64_t i) { return static_cast<int>((i * P) / n); };
  auto fill = [&](std::int64_t r0, std::int64_t r1, std::int64_t c0, std::int64_t c1,
                  unsigned char R, unsigned char G, unsigned char B) {
    const int y0 = px(r0), y1 = std::max(px(r1), y0 + 1);
    const int x0 = px(c0), x1 = std::max(px(c1), x0 + 1);
    for (int y = y0; y < y1 && y < P; ++y)
      for (int x = x0; x < x1 && x < P; ++x) {
        const bool edge = (y == y0 || x == x0) && (y1 - y0 > 2 && x1 - x0 > 2);
        unsigned char* q = &img[(static_cast<std::size_t>(y) * P + x) * 3];
        q[0] = edge ? 90 : R;
        q[1] = edge ? 90 : G;
        q[2] = edge ? 90 : B;
      }
  };
  const int L = tree.leafLevel();
  for (int l = 0; l <= L; ++l) {
    const double f = L > 0 ? double(l) / L : 1.0;
    const auto R = static_cast<unsigned char>(40 + 120 * f);
    const auto G = static_cast<unsigned char>(110 + 120 * f);
    const auto B = static_cast<unsigned char>(60 + 170 * f);
    const auto& ptr = blocks.couplingRowPtr(l);
    const auto& col = blocks.couplingCol(l);
    for (std::int64_t i = 0; i + 1 < static_cast<std::int64_t>(ptr.size()); ++i) {
      const std::int64_t t = ClusterTree::levelBegin(l) + i;
      for (std::int64_t b = ptr[i]; b < ptr[i + 1]; ++b)
        fill(tree.begin(t), tree.end(t), tree.begin(col[b]), tree.end(col[b]), R, G, B);
    }
  }
  const auto& dptr = blocks.denseRowPtr();
  const auto& dcol = blocks.denseCol();
  for (std::int64_t i = 0; i + 1 < static_cast<std::int64_t>(dptr.size()); ++i) {
    const std::int64_t t = ClusterTree::levelBegin(L) + i;
    for (std::int64_t b = dptr[i]; b < dptr[i + 1]; ++b)
      fill(tree.begin(t), tree.end(t), tree.begin(dcol[b]), tree.end(dcol[b]), 210, 40, 40);
  }
  writePNG(filename, P, P, img);
}

}  // namespace frach2
