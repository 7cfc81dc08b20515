// FracH2_ClusterTree.cpp -- host construction of the k-d cluster tree.
#include "FracH2_ClusterTree.hpp"

#include <algorithm>
#include <cstdint>
#include <limits>
#include <unordered_map>
#include <cmath>
#include <numeric>
#include <sstream>
#include <stdexcept>

namespace frach2 {

int ClusterTree::levelOf(index_type node) {
  int l = 0;
  while (levelEnd(l) <= node) ++l;
  return l;
}

ClusterTree::ClusterTree(const double* coords, index_type n, int dim,
                         const ClusterTreeParams& params) {
  build(coords, n, dim, params);
}

ClusterTree::ClusterTree(
    Kokkos::View<const double**, Kokkos::LayoutRight, Kokkos::HostSpace> points,
    const ClusterTreeParams& params) {
  build(points.data(), static_cast<index_type>(points.extent(0)),
        static_cast<int>(points.extent(1)), params);
}

void ClusterTree::build(const double* coords, index_type n, int dim,
                        const ClusterTreeParams& params) {
  if (n <= 0) {
    std::ostringstream os;
    os << "frach2::ClusterTree: number of points N = " << n << ", expected N >= 1";
    throw std::invalid_argument(os.str());
  }
  if (dim < 1 || dim > 3) {
    std::ostringstream os;
    os << "frach2::ClusterTree: dimension d = " << dim << ", expected 1, 2 or 3";
    throw std::invalid_argument(os.str());
  }
  if (params.leaf_size < 1) {
    std::ostringstream os;
    os << "frach2::ClusterTree: \"Leaf size\" = " << params.leaf_size
       << ", expected an integer >= 1";
    throw std::invalid_argument(os.str());
  }
  if (coords == nullptr) throw std::invalid_argument("frach2::ClusterTree: coordinates pointer is null");
  for (index_type i = 0; i < n; ++i)
    for (int k = 0; k < dim; ++k)
      if (!std::isfinite(coords[i * dim + k])) {
        std::ostringstream os;
        os << "frach2::ClusterTree: point " << i << " has a non-finite coordinate (x[" << k
           << "] = " << coords[i * dim + k] << "), expected finite coordinates";
        throw std::invalid_argument(os.str());
      }
  if (n >= 2) {
    bool all_same = true;
    for (index_type i = 1; i < n && all_same; ++i)
      for (int k = 0; k < dim; ++k)
        if (coords[i * dim + k] != coords[k]) { all_same = false; break; }
    if (all_same) {
      std::ostringstream os;
      os << "frach2::ClusterTree: all " << n
         << " points are identical, expected points with a non-degenerate bounding box";
      throw std::invalid_argument(os.str());
    }
  }

  dim_ = dim;
  n_ = n;
  leaf_size_ = params.leaf_size;
  // Depth: smallest L with ceil(n / 2^L) <= leaf_size.
  int L = 0;
  while (((n + (index_type(1) << L) - 1) >> L) > leaf_size_) ++L;
  num_levels_ = L + 1;
  const index_type nn = numNodes();

  perm_.resize(n);
  std::iota(perm_.begin(), perm_.end(), index_type(0));
  begin_.assign(nn, 0);
  end_.assign(nn, 0);
  lo_.assign(nn * 3, 0.0);
  hi_.assign(nn * 3, 0.0);
  center_.assign(nn * 3, 0.0);
  diam_.assign(nn, 0.0);

  auto tightBox = [&](index_type node) {
    double* lo = &lo_[node * 3];
    double* hi = &hi_[node * 3];
    for (int k = 0; k < dim; ++k) { lo[k] = INFINITY; hi[k] = -INFINITY; }
    for (index_type c = begin_[node]; c < end_[node]; ++c) {
      const double* x = &coords[perm_[c] * dim];
      for (int k = 0; k < dim; ++k) {
        lo[k] = std::min(lo[k], x[k]);
        hi[k] = std::max(hi[k], x[k]);
      }
    }
  };

  begin_[0] = 0;
  end_[0] = n;
  tightBox(0);
  double root_hw = 0.0;
  for (int k = 0; k < dim; ++k) root_hw = std::max(root_hw, 0.5 * (hi_[k] - lo_[k]));
  const double min_hw = root_hw > 0.0 ? 1e-8 * root_hw : 1.0;  // N == 1: any box

  auto finishBox = [&](index_type node) {
    double* lo = &lo_[node * 3];
    double* hi = &hi_[node * 3];
    const index_type p = parent(node);
    if (end_[node] == begin_[node]) {  // empty cluster (leaf_size == 1 only): parent's box
      for (int k = 0; k < dim; ++k) { lo[k] = lo_[p * 3 + k]; hi[k] = hi_[p * 3 + k]; }
    } else {
      for (int k = 0; k < dim; ++k) {
        const double c = 0.5 * (lo[k] + hi[k]);
        const double hw = 0.5 * (hi[k] - lo[k]);
        if (hw < min_hw) { lo[k] = c - min_hw; hi[k] = c + min_hw; }
        if (p >= 0) {
          lo[k] = std::max(lo[k], lo_[p * 3 + k]);
          hi[k] = std::min(hi[k], hi_[p * 3 + k]);
        }
      }
    }
    double d2 = 0.0;
    for (int k = 0; k < dim; ++k) {
      center_[node * 3 + k] = 0.5 * (lo[k] + hi[k]);
      d2 += (hi[k] - lo[k]) * (hi[k] - lo[k]);
    }
    diam_[node] = std::sqrt(d2);
  };
  finishBox(0);

  for (int l = 0; l < L; ++l) {
    for (index_type t = levelBegin(l); t < levelEnd(l); ++t) {
      const index_type b = begin_[t], e = end_[t];
      // Split along the longest edge of the tight box of the points (not the padded one);
      // edges within 10 % of the longest count as equally long, and of those the axis
      // l mod dim is taken, so that nearly square nodes of a grid (321 x 320 points) are
      // split in the same alternation everywhere and the leaves all have one orientation.
      int axis = 0;
      double best = -1.0, ext[3] = {0.0, 0.0, 0.0};
      for (int k = 0; k < dim; ++k) {
        double lo = INFINITY, hi = -INFINITY;
        for (index_type c = b; c < e; ++c) {
          const double v = coords[perm_[c] * dim + k];
          lo = std::min(lo, v);
          hi = std::max(hi, v);
        }
        ext[k] = e > b ? hi - lo : 0.0;
        if (e > b && hi - lo > best) { best = hi - lo; axis = k; }
      }
      if (best > 0.0 && ext[l % dim] >= 0.9 * best) axis = l % dim;
      index_type m = (e - b) / 2;
      if (m > 0 && e - b > 1) {
        std::nth_element(perm_.begin() + b, perm_.begin() + b + m, perm_.begin() + e,
                         [&](index_type i, index_type j) {
                           const double vi = coords[i * dim + axis], vj = coords[j * dim + axis];
                           return vi < vj || (vi == vj && i < j);
                         });
        // The median may cut through points of equal coordinate (a grid column): then split
        // beside that group instead, if both children still fit (at most leaf_size x 2^(levels
        // below) points, so that balanced splits below keep every leaf <= leaf_size).  On a
        // uniform grid this makes leaves whole rectangles of grid points, translates of each
        // other, whose dense blocks share storage (congruentDenseBlockOffsets).
        const double v = coords[perm_[b + m] * dim + axis];
        index_type nless = 0, nleq = 0;
        for (index_type c = b; c < e; ++c) {
          const double x = coords[perm_[c] * dim + axis];
          nless += x < v;
          nleq += x <= v;
        }
        if (nless < m && m < nleq) {
          const int below = L - l - 1;
          const index_type cap = below >= 40 ? e - b : leaf_size_ * (index_type(1) << below);
          auto fits = [&](index_type k) { return k >= 1 && k <= e - b - 1 && k <= cap && e - b - k <= cap; };
          const bool left_ok = fits(nless), right_ok = fits(nleq);
          if (left_ok || right_ok) {
            const bool use_less = left_ok && (!right_ok || m - nless <= nleq - m);
            m = use_less ? nless : nleq;
            std::partition(perm_.begin() + b, perm_.begin() + e, [&](index_type i) {
              const double x = coords[i * dim + axis];
              return use_less ? x < v : x <= v;
            });
          }
        }
      }
      const index_type c0 = 2 * t + 1, c1 = 2 * t + 2;
      begin_[c0] = b;
      end_[c0] = b + m;
      begin_[c1] = b + m;
      end_[c1] = e;
      tightBox(c0);
      tightBox(c1);
      finishBox(c0);
      finishBox(c1);
    }
  }

  // Within a leaf, the points in lexicographic order of their coordinates (nth_element left
  // them in no particular order): two leaves that are translates of each other then list
  // their points in the same order, which is what lets congruent dense blocks share storage
  // (congruentDenseBlockOffsets).  Boxes and ranges do not change.
  for (index_type t = levelBegin(L); t < levelEnd(L); ++t)
    std::sort(perm_.begin() + begin_[t], perm_.begin() + end_[t], [&](index_type i, index_type j) {
      for (int k = 0; k < dim; ++k) {
        const double vi = coords[i * dim + k], vj = coords[j * dim + k];
        if (vi != vj) return vi < vj;
      }
      return i < j;
    });

  iperm_.resize(n);
  for (index_type c = 0; c < n; ++c) iperm_[perm_[c]] = c;
  coords_.resize(n * dim);
  for (index_type c = 0; c < n; ++c)
    for (int k = 0; k < dim; ++k) coords_[c * dim + k] = coords[perm_[c] * dim + k];
}

void ClusterTree::toClusterOrder(const double* in, double* out, int nv) const {
  for (int v = 0; v < nv; ++v)
    for (index_type c = 0; c < n_; ++c) out[v * n_ + c] = in[v * n_ + perm_[c]];
}

void ClusterTree::toInputOrder(const double* in, double* out, int nv) const {
  for (int v = 0; v < nv; ++v)
    for (index_type c = 0; c < n_; ++c) out[v * n_ + perm_[c]] = in[v * n_ + c];
}

CongruenceScale::CongruenceScale(const ClusterTree& T) {
  double xmax = 0.0, extent = 0.0;
  for (double v : T.clusterCoords()) xmax = std::max(xmax, std::fabs(v));
  for (int k = 0; k < T.dim(); ++k) {
    extent = std::max(extent, T.boxHi(0)[k] - T.boxLo(0)[k]);
    xmax = std::max({xmax, std::fabs(T.boxHi(0)[k]), std::fabs(T.boxLo(0)[k])});
  }
  tol = 64.0 * std::numeric_limits<double>::epsilon() * std::max(xmax, extent);
  // An irrational multiple (1/golden ratio) of 1e-6 x extent: a grid's points are multiples
  // of extent / (n - 1), and with exactly 1e-6 x extent a 641-point axis (1e6 / 640 = 1562.5
  // quanta per spacing) put every other point on a bucket boundary, where rounding decides
  // the bucket (90 leaf classes instead of 5 on frach2's Case 1 grid; test
  // CoreTree.CongruenceDoesNotDependOnTheDomain).
  constexpr double kInverseGolden = 0.6180339887498949;
  quantum = std::max(kInverseGolden * 1e-6 * extent, 1e6 * tol);
}

std::vector<ClusterTree::index_type> congruentNodes(const ClusterTree& T) {
  using i64 = ClusterTree::index_type;
  const i64 nn = T.numNodes();
  const int d = T.dim(), L = T.leafLevel();
  const std::vector<double>& X = T.clusterCoords();
  const CongruenceScale scale(T);
  const double tol = scale.tol;
  auto mix = [](std::uint64_t h, std::uint64_t v) { return CongruenceScale::mix(h, v); };
  // The numbers that must agree between congruent nodes, relative to the node's box corner:
  // a leaf's points and upper corner; an internal node's upper corner and its children's corners.
  std::vector<double> sig;
  auto signature = [&](i64 t) {
    sig.clear();
    const double* lo = T.boxLo(t);
    const double* hi = T.boxHi(t);
    for (int k = 0; k < d; ++k) sig.push_back(hi[k] - lo[k]);
    if (ClusterTree::levelOf(t) == L) {
      for (i64 p = T.begin(t); p < T.end(t); ++p)
        for (int k = 0; k < d; ++k) sig.push_back(X[p * d + k] - lo[k]);
    } else {
      for (const i64 c : {2 * t + 1, 2 * t + 2})
        for (int k = 0; k < d; ++k) sig.push_back(T.boxLo(c)[k] - lo[k]), sig.push_back(T.boxHi(c)[k] - lo[k]);
    }
  };
  std::vector<i64> rep(nn);
  std::vector<std::vector<double>> sigOf(nn);  // signatures of representatives only
  for (int l = L; l >= 0; --l) {
    std::unordered_map<std::uint64_t, std::vector<i64>> classes;
    for (i64 t = ClusterTree::levelBegin(l); t < ClusterTree::levelEnd(l); ++t) {
      rep[t] = t;
      if (T.size(t) == 0) continue;
      signature(t);
      std::uint64_t h = mix(0, static_cast<std::uint64_t>(T.size(t)));
      if (l < L) h = mix(mix(h, static_cast<std::uint64_t>(rep[2 * t + 1])), static_cast<std::uint64_t>(rep[2 * t + 2]));
      for (double v : sig) h = scale.mix(h, v);
      auto& reps = classes[h];
      for (const i64 c : reps) {
        if (T.size(c) != T.size(t)) continue;
        if (l < L && (rep[2 * c + 1] != rep[2 * t + 1] || rep[2 * c + 2] != rep[2 * t + 2])) continue;
        const std::vector<double>& sc = sigOf[c];
        bool same = sc.size() == sig.size();
        for (std::size_t i = 0; same && i < sig.size(); ++i) same = std::fabs(sc[i] - sig[i]) <= tol;
        if (same) {
          rep[t] = c;
          break;
        }
      }
      if (rep[t] == t) {
        reps.push_back(t);
        sigOf[t] = sig;
      }
    }
    // Children's signatures are no longer needed once their parents are classified.
    if (l < L)
      for (i64 c = ClusterTree::levelBegin(l + 1); c < ClusterTree::levelEnd(l + 1); ++c)
        std::vector<double>().swap(sigOf[c]);
  }
  return rep;
}

}  // namespace frach2
