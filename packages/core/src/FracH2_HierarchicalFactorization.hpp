// FracH2_HierarchicalFactorization.hpp -- a symmetric factorization At ~ L L^T of the SPD matrix
// At = scale K + sigma I on K's cluster tree, positive definite by construction, whose inverse
// (L^{-T} L^{-1}, applied in O(N r levels)) preconditions CG: a hierarchical approximate inverse
// built from O(r) products per level instead of the hyperpower's sampled iterates.
//
//   HierarchicalFactorization<Device> F(K, scale, sigma, params);   // host execution spaces
//   F.applyClusterOrder(X, Y);   // Y = (L L^T)^{-1} X, cluster order (apply(): input order)
//
// FACTORS (weak admissibility, the scaled off-diagonal compression of Xing & Chow, SIMAX 2018,
// and Agullo, Darve, Giraud, Harness, SISC 2018): on a leaf t, L_t = D_t^{1/2}, D_t = scale K_tt
// + sigma I (symmetric square root, FracH2_LeafBlockScaling.hpp).  On a cluster t with children
// c1, c2 whose factors L1, L2 are built,
//     C_t = L1^{-1} At(c1, c2) L2^{-T}   ~   U S V^T    (singular values > tolerance, <= max rank),
//     L_t = diag(L1, L2) (I + W G W^T),   W = diag(U, V),   G = (I + [0 S; S 0])^{1/2} - I,
// so that L_t L_t^T = [[L1 L1^T, L1 U S V^T L2^T], [.., L2 L2^T]]: the children's blocks and
// the off-diagonal block At(c1, c2) to the tolerance in the scaled norm.  It is positive definite
// whenever every kept singular value is < 1 (||C_t|| < 1 for the exact children; the children's
// approximation can push it over: such values are capped, MaxScaledSingularValue, and counted).
// A scaled singular value s dropped moves the eigenvalues of L_t^{-1} At_tt L_t^{-T} into
// [1 - s, 1 + s]: a tolerance of a few per cent gives a preconditioner with a small condition
// number, without the products' error ever making it indefinite (an unscaled truncation of
// At(c1, c2) would need the tolerance below lambda_min(At), ~1e-6 relative for Case 2).
// L_t^{-1} = (I + W G' W^T) diag(L1, L2)^{-1}, G' = (I + [0 S; S 0])^{-1/2} - I: in the
// (u_i, v_i) plane G' has eigenvalues 1/sqrt(1 +- s_i) - 1, so (I + W G' W^T) x adds
// U (a a_x + b b_x) to x_c1 and V (b a_x + a b_x) to x_c2 (a_x = U^T x_c1, b_x = V^T x_c2).
// BUILD (bottom-up, one level at a time; the levels below are the block-diagonal L_{>l}):
//   pass 1: Z = L_{>l}^{-T} Omega (Omega Gaussian on the rows of every c2, k columns),
//           Y = L_{>l}^{-1} scale K_sib(l) Z   -> rows of c1: C_t Omega,   Q1 = orth(C_t Omega);
//   pass 2: the same with Q1 on the rows of c1  -> rows of c2: C_t^T Q1;  C_t ~ Q1 (Q1^T C_t),
//           the SVD of Q1^T C_t gives U = Q1 U_b, S, V.
// K_sib(l) is the matrix's own apply restricted to the blocks between siblings of level l
// (H2Matrix::applySiblingBlocks), so both passes over all levels cost 2 (k + p) products with
// K in all.  A node whose kept rank reaches k - oversampling gets twice the samples (rounds).
// COMPENSATION (HierarchicalFactorizationParams::compensate; the library's "Compensation" =
// "Automatic" builds without it first, FracH2_TpetraOperators.cpp): dropping s_j moves the middle's eigenvalues 1 +- s_j to 1 on both sides,
// so the children's approximations can be smaller than At in places, the parent's scaled block
// then exceeds 1 and would have to be capped (the factor nearly singular there).  Instead the
// dropped part is bounded from above, E <= delta (I - W W^T) (delta >= every dropped value):
//     middle = (1 + delta) I + W (D - delta I) W^T,   D = [0 S; S 0],
// exact on the kept vectors, 1 + delta >= 1 +- s_dropped on the rest.  Every level's
// approximation is then >= what it approximates (Loewner order), so every parent's C_t has
// norm < 1 and nothing is capped; L_t^{-1} = (1 + delta)^{-1/2} (I + W G' W^T) diag(L1, L2)^{-1}
// with G' in the (u_i, v_i) plane sqrt((1 + delta) / (1 +- s_i)) - 1.
// COST: the solves with L_{>l} dominate, ~4 N (sum of the ranks below) per sample column.
#ifndef FRACH2_HIERARCHICAL_FACTORIZATION_HPP
#define FRACH2_HIERARCHICAL_FACTORIZATION_HPP

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <memory>
#include <ostream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_HierarchicalFactorizationStats.hpp"
#include "FracH2_HostBlas.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_LeafBlockScaling.hpp"

namespace frach2 {

/// Parameters ("Hierarchical factorization" sublist of the preconditioner; defaults measured,
/// benchmarks/inverse.md).
struct HierarchicalFactorizationParams {
  /// Scaled singular values of C_t at or below this are dropped (in (0, 1)).
  double tolerance = 0.005;
  /// Largest rank of an off-diagonal block (>= 1).
  int max_rank = 1024;
  /// Sample columns beyond the rank (>= 2).
  int oversampling = 10;
  /// First sample count of the lowest level (later levels start from twice the rank below).
  int min_samples = 16;
  /// Replace the dropped singular values by their bound on the kept vectors' complement, so that
  /// every level's approximation is >= the matrix it approximates (see the top of the file):
  /// never breaks down; without it, fewer CG iterations where no value needs capping.
  bool compensate = true;
  unsigned seed = 1;
};


template <class Device>
class HierarchicalFactorization {
 public:
  using i64 = std::int64_t;
  using MV = typename H2Matrix<Device>::multivector_type;
  using CMV = typename H2Matrix<Device>::const_multivector_type;
  using ColMat = Eigen::MatrixXd;
  /// Kept scaled singular values are capped below 1 (the factor stays positive definite).
  static constexpr double kMaxScaledSingularValue = 0.999;
  /// With the compensation, kept values are < 1 in exact arithmetic: only rounding is capped.
  static constexpr double kMaxCompensatedValue = 1.0 - 1e-12;
  /// Sketch directions below this fraction of the largest are not part of the range basis.
  static constexpr double kRangeFloor = 1e-7;

  HierarchicalFactorization(const H2Matrix<Device>& K, double scale, double sigma,
                            const HierarchicalFactorizationParams& params, std::ostream* log = nullptr)
      : tree_(K.clusterTreePtr()) {
    static_assert(Kokkos::SpaceAccessibility<Kokkos::HostSpace, typename Device::memory_space>::accessible,
                  "frach2::HierarchicalFactorization: host memory spaces only");
    check(params);
    if (K.numRows() == 0) throw std::invalid_argument("Hierarchical factorization: the operator is empty");
    if (!K.isSymmetric())
      throw std::invalid_argument("Hierarchical factorization: the operator's H2 matrix is not symmetric");
    if (!(scale != 0) || !std::isfinite(scale) || !(sigma >= 0) || !std::isfinite(sigma))
      throw std::invalid_argument("Hierarchical factorization: expected a finite nonzero scale and sigma >= 0");
    const double t_start = clock();
    const ClusterTree& T = *tree_;
    const i64 N = T.numPoints();
    n_ = N;
    const int L = T.leafLevel();
    {
      const auto p = K.perm();
      auto ph = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p);
      perm_.assign(ph.data(), ph.data() + N);
    }
    leaves_ = std::make_unique<detail::LeafBlockScaling<Device>>(K, scale, sigma, "Hierarchical factorization");
    levels_.assign(L, {});
    node_index_.assign(L, {});
    st_.max_rank_per_level.assign(L + 1, 0);
    st_.samples_per_level.assign(L + 1, 0);
    st_.rounds_per_level.assign(L + 1, 0);
    st_.seconds_per_level.assign(L + 1, 0.0);
    int rank_below = 0;
    for (int l = L - 1; l >= 0; --l) {
      const double tl = clock();
      std::vector<Node> nodes;
      std::vector<i64> idx;
      for (i64 t = ClusterTree::levelBegin(l); t < ClusterTree::levelBegin(l) + ClusterTree::levelSize(l); ++t) {
        const i64 c1 = 2 * t + 1, c2 = 2 * t + 2;
        if (T.size(c1) == 0 || T.size(c2) == 0) continue;
        idx.push_back(t - ClusterTree::levelBegin(l));
        Node nd;
        nd.b1 = T.begin(c1);
        nd.n1 = T.size(c1);
        nd.b2 = T.begin(c2);
        nd.n2 = T.size(c2);
        nodes.push_back(std::move(nd));
      }
      const int kcap = params.max_rank + params.oversampling;
      int k = std::min(kcap, std::max(params.min_samples, 2 * rank_below) + params.oversampling);
      std::vector<char> done(nodes.size(), 0);
      int rounds = 0;
      for (;;) {
        ++rounds;
        factorLevel(K, scale, l, k, params, nodes, done);
        bool more = false;
        for (std::size_t i = 0; i < nodes.size(); ++i) more |= !done[i];
        if (!more || k >= kcap) break;
        k = std::min(kcap, 2 * k);
      }
      int rmax = 0;
      for (std::size_t i = 0; i < nodes.size(); ++i) rmax = std::max(rmax, static_cast<int>(nodes[i].U.cols()));
      rank_below = rmax;
      st_.max_rank_per_level[l] = rmax;
      st_.samples_per_level[l] = k;
      st_.rounds_per_level[l] = rounds;
      levels_[l] = std::move(nodes);
      node_index_[l] = std::move(idx);
      st_.seconds_per_level[l] = clock() - tl;
      if (log) {
        std::ostringstream os;
        os << "hierarchical factorization: level " << l << ": " << levels_[l].size() << " blocks, max rank " << rmax
           << ", " << k << " samples, " << rounds << " round(s), " << st_.seconds_per_level[l] << " s\n";
        *log << os.str() << std::flush;
      }
    }
    i64 bytes = 0;
    for (const auto& lev : levels_)
      for (const auto& nd : lev) bytes += 8 * (nd.U.size() + nd.V.size() + nd.a.size() + nd.b.size());
    for (i64 t = ClusterTree::levelBegin(L); t < T.numNodes(); ++t) bytes += 8 * T.size(t) * T.size(t);
    st_.bytes = bytes;
    st_.seconds_total = clock() - t_start;
  }

  i64 numRows() const { return n_; }
  const HierarchicalFactorizationStats& stats() const { return st_; }

  /// Y = (L L^T)^{-1} X, cluster order (N x nv each; X and Y may not alias).
  void applyClusterOrder(const CMV& X, const MV& Y) const {
    checkShapes(X, Y, "applyClusterOrder");
    const int nv = static_cast<int>(X.extent(1));
    MV tmp("frach2::hfact::tmp", n_, nv);
    lowerSolve(X, tmp, -1);
    upperSolve(tmp, Y, -1);
  }
  /// The same in the points' input order (K's permutation).
  void apply(const CMV& X, const MV& Y) const {
    checkShapes(X, Y, "apply");
    const int nv = static_cast<int>(X.extent(1));
    MV xc("frach2::hfact::xc", n_, nv), yc("frach2::hfact::yc", n_, nv);
    for (int v = 0; v < nv; ++v)
      for (i64 c = 0; c < n_; ++c) xc(c, v) = X(perm_[c], v);
    applyClusterOrder(xc, yc);
    for (int v = 0; v < nv; ++v)
      for (i64 c = 0; c < n_; ++c) Y(perm_[c], v) = yc(c, v);
  }

 private:
  struct Node {
    i64 b1 = 0, n1 = 0, b2 = 0, n2 = 0;
    ColMat U, V;          ///< n1 x r, n2 x r (orthonormal columns)
    Eigen::VectorXd a, b; ///< (I + W G' W^T): x_c1 += U (a.*U'x1 + b.*V'x2), x_c2 += V (b.*U'x1 + a.*V'x2)
    double gamma = 1.0;   ///< (1 + delta)^{-1/2}: the compensation's scale of the whole block
  };

  static double clock() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
  }
  static void check(const HierarchicalFactorizationParams& p) {
    auto bad = [](const std::string& s) { throw std::invalid_argument("Hierarchical factorization: " + s); };
    if (!(p.tolerance > 0 && p.tolerance < 1)) {
      std::ostringstream os;
      os << "\"Tolerance\" = " << p.tolerance << " must be in (0, 1)";
      bad(os.str());
    }
    if (p.max_rank < 1) bad("\"Maximum rank\" = " + std::to_string(p.max_rank) + " must be >= 1");
    if (p.oversampling < 2) bad("\"Oversampling\" = " + std::to_string(p.oversampling) + " must be >= 2");
    if (p.min_samples < 1) bad("\"Minimum samples\" = " + std::to_string(p.min_samples) + " must be >= 1");
  }
  void checkShapes(const CMV& X, const MV& Y, const char* what) const {
    if (static_cast<i64>(X.extent(0)) != n_ || static_cast<i64>(Y.extent(0)) != n_ || X.extent(1) != Y.extent(1))
      throw std::invalid_argument(std::string("frach2::HierarchicalFactorization::") + what + ": expected " +
                                  std::to_string(n_) + " rows in both and the same number of columns");
    if (X.data() == Y.data()) throw std::invalid_argument(std::string("frach2::HierarchicalFactorization::") + what +
                                                         ": X and Y must not alias");
  }
  using Stride = Eigen::OuterStride<>;
  static Eigen::Map<ColMat, 0, Stride> rows(const MV& M, i64 b, i64 n) {
    return Eigen::Map<ColMat, 0, Stride>(M.data() + b, n, static_cast<Eigen::Index>(M.extent(1)),
                                         Stride(static_cast<Eigen::Index>(M.stride(1))));
  }
  /// x <- gamma (I + W G' W^T) x on the node's rows, columns [v0, v1).
  static void middle(const Node& nd, const MV& M, int v0, int v1) {
    auto x1 = rows(M, nd.b1, nd.n1).middleCols(v0, v1 - v0);
    auto x2 = rows(M, nd.b2, nd.n2).middleCols(v0, v1 - v0);
    if (nd.gamma != 1.0) {
      x1 *= nd.gamma;
      x2 *= nd.gamma;
    }
    if (nd.U.cols() == 0) return;
    const ColMat p = nd.U.transpose() * x1, q = nd.V.transpose() * x2;
    const ColMat d1 = nd.a.asDiagonal() * p + nd.b.asDiagonal() * q;
    const ColMat d2 = nd.b.asDiagonal() * p + nd.a.asDiagonal() * q;
    x1.noalias() += nd.U * d1;
    x2.noalias() += nd.V * d2;
  }
  /// The nodes of level l, split into column ranges where the level has fewer nodes than there
  /// are host threads (the top levels: one or two large nodes).
  /// Levels whose nodes have this many rows on average run a node at a time with the system BLAS
  /// on its threads (its CPU's kernels: benchmarks/inverse.md, session 12); smaller ones a node
  /// per host thread with Eigen.
  static constexpr i64 kBlasNode = 128;
  static bool largeNodes(const std::vector<const Node*>& lev, i64 rows_per_node) {
    i64 rows = 0;
    for (const Node* nd : lev) rows += nd->n1 + nd->n2;
    return !lev.empty() && rows >= rows_per_node * static_cast<i64>(lev.size());
  }
  /// middle() with the system BLAS on its threads (large nodes, many columns); false without one.
  static bool middleBlas(const Node& nd, const MV& M) {
    const int nv = static_cast<int>(M.extent(1)), r = static_cast<int>(nd.U.cols());
    const int ld = static_cast<int>(M.stride(1));
    if (!detail::haveSystemBlas()) return false;
    double* x1 = M.data() + nd.b1;
    double* x2 = M.data() + nd.b2;
    if (nd.gamma != 1.0)
      for (int v = 0; v < nv; ++v) {
        for (i64 i = 0; i < nd.n1; ++i) x1[v * static_cast<i64>(ld) + i] *= nd.gamma;
        for (i64 i = 0; i < nd.n2; ++i) x2[v * static_cast<i64>(ld) + i] *= nd.gamma;
      }
    if (r == 0) return true;
    ColMat p(r, nv), q(r, nv);
    const int n1 = static_cast<int>(nd.n1), n2 = static_cast<int>(nd.n2);
    detail::systemDgemm(true, false, r, nv, n1, 1.0, nd.U.data(), n1, x1, ld, 0.0, p.data(), r);
    detail::systemDgemm(true, false, r, nv, n2, 1.0, nd.V.data(), n2, x2, ld, 0.0, q.data(), r);
    const ColMat d1 = nd.a.asDiagonal() * p + nd.b.asDiagonal() * q;
    const ColMat d2 = nd.b.asDiagonal() * p + nd.a.asDiagonal() * q;
    detail::systemDgemm(false, false, n1, nv, r, 1.0, nd.U.data(), n1, d1.data(), r, 1.0, x1, ld);
    detail::systemDgemm(false, false, n2, nv, r, 1.0, nd.V.data(), n2, d2.data(), r, 1.0, x2, ld);
    return true;
  }
  void middleLevel(int l, const MV& M, int below = -1, int side = 0) const {
    const auto& all = levels_[l];
    std::vector<const Node*> lev;
    lev.reserve(all.size());
    for (const Node& nd : all)
      if (side == 0 || sideOf(nd, l, below) == side) lev.push_back(&nd);
    const int nv = static_cast<int>(M.extent(1));
    const i64 nn = static_cast<i64>(lev.size());
    // few large nodes and many columns (the build's passes): the system BLAS, a node at a time
    if (nn > 0 && largeNodes(lev, kBlasNode) && nv >= 8 && detail::haveSystemBlas()) {
      bool all_done = true;
      for (const Node* nd : lev) all_done &= middleBlas(*nd, M);
      if (all_done) return;
    }
    const int chunks = nn >= detail::hostThreads() ? 1 : std::max(1, std::min(nv, 2 * detail::hostThreads()));
    detail::hostParallelFor(0, nn * chunks, [&](i64 q) {
      const int c = static_cast<int>(q % chunks);
      const int v0 = static_cast<int>(static_cast<i64>(nv) * c / chunks);
      const int v1 = static_cast<int>(static_cast<i64>(nv) * (c + 1) / chunks);
      if (v1 > v0) middle(*lev[q / chunks], M, v0, v1);
    });
  }
  /// A^T A of a tall block (rows split over the host threads where `parallel`).
  static ColMat gram(const ColMat& A, bool parallel) {
    const i64 n = A.rows();
    if (parallel && n >= kBlasNode && A.cols() > 0) {  // (the system BLAS on its own threads)
      ColMat G(A.cols(), A.cols());
      if (detail::systemDgemm(true, false, static_cast<int>(A.cols()), static_cast<int>(A.cols()), static_cast<int>(n),
                              1.0, A.data(), static_cast<int>(n), A.data(), static_cast<int>(n), 0.0, G.data(),
                              static_cast<int>(A.cols())))
        return G;
    }
    if (!parallel || n < 4096) return A.transpose() * A;
    const int nc = 2 * detail::hostThreads();
    std::vector<ColMat> part(nc);
    detail::hostParallelFor(0, nc, [&](i64 c) {
      const i64 r0 = n * c / nc, r1 = n * (c + 1) / nc;
      part[c] = A.middleRows(r0, r1 - r0).transpose() * A.middleRows(r0, r1 - r0);
    });
    ColMat G = part[0];
    for (int c = 1; c < nc; ++c) G += part[c];
    return G;
  }
  /// A B for a tall A (rows split over the host threads where `parallel`).
  static ColMat product(const ColMat& A, const ColMat& B, bool parallel) {
    const i64 n = A.rows();
    if (parallel && n >= kBlasNode && B.cols() > 0) {
      ColMat P(n, B.cols());
      if (detail::systemDgemm(false, false, static_cast<int>(n), static_cast<int>(B.cols()), static_cast<int>(A.cols()),
                              1.0, A.data(), static_cast<int>(n), B.data(), static_cast<int>(B.rows()), 0.0, P.data(),
                              static_cast<int>(n)))
        return P;
    }
    if (!parallel || n < 4096) return A * B;
    ColMat P(n, B.cols());
    const int nc = 2 * detail::hostThreads();
    detail::hostParallelFor(0, nc, [&](i64 c) {
      const i64 r0 = n * c / nc, r1 = n * (c + 1) / nc;
      P.middleRows(r0, r1 - r0).noalias() = A.middleRows(r0, r1 - r0) * B;
    });
    return P;
  }
  /// An orthonormal basis of the range of the sketch S (columns with singular values below
  /// kRangeFloor x the largest left out: they cannot matter at any tolerance above it), from its
  /// Gram matrix twice (the second pass restores orthonormality; tall-block GEMMs instead of a
  /// Householder QR, which would run on one thread at the top levels).
  static ColMat rangeBasis(const ColMat& S, bool parallel) {
    Eigen::SelfAdjointEigenSolver<ColMat> es(gram(S, parallel));
    const Eigen::VectorXd& ev = es.eigenvalues();
    const double top = ev.size() ? ev(ev.size() - 1) : 0.0;
    std::vector<int> keep;
    for (int j = static_cast<int>(ev.size()) - 1; j >= 0; --j)
      if (ev(j) > kRangeFloor * kRangeFloor * top && ev(j) > 0) keep.push_back(j);
    ColMat R(S.cols(), keep.size());
    for (std::size_t j = 0; j < keep.size(); ++j) R.col(j) = es.eigenvectors().col(keep[j]) / std::sqrt(ev(keep[j]));
    ColMat Q = product(S, R, parallel);
    // second pass (Q^T Q is now near I: a Cholesky factor suffices)
    Eigen::LLT<ColMat> llt(gram(Q, parallel));
    if (llt.info() != Eigen::Success) return Q;
    const ColMat Linv = llt.matrixL().solve(ColMat::Identity(Q.cols(), Q.cols()));
    return product(Q, Linv.transpose(), parallel);
  }
  /// 1 if the node (of level l) lies in a first child of a cluster of level `below`, 2 if in a second.
  int sideOf(const Node& nd, int l, int below) const {
    const i64 t = ClusterTree::levelBegin(l) + node_index_[l][&nd - levels_[l].data()];
    const i64 anc = ((t + 1) >> (l - below - 1)) - 1;  // its ancestor on level below + 1
    return anc % 2 == 1 ? 1 : 2;                        // (children 2p + 1, 2p + 2)
  }
  /// Y = L_{>l}^{-1} X (the leaves and the levels below l; l = -1: all of L).  side 1 / 2: only
  /// the subtrees of the first / second children of level l's clusters (the rows a pass reads).
  void lowerSolve(const CMV& X, const MV& Y, int l, int side = 0) const {
    leaves_->apply(X, Y);
    for (int lev = static_cast<int>(levels_.size()) - 1; lev > l; --lev) middleLevel(lev, Y, l, side);
  }
  /// Y = L_{>l}^{-T} X; X is overwritten.  side: as above (the rows a pass's input lives on).
  void upperSolve(const MV& X, const MV& Y, int l, int side = 0) const {
    for (int lev = l + 1; lev < static_cast<int>(levels_.size()); ++lev) middleLevel(lev, X, l, side);
    leaves_->apply(X, Y);
  }

  /// One round of level l's two passes with k samples for the nodes not yet done.
  void factorLevel(const H2Matrix<Device>& K, double scale, int l, int k, const HierarchicalFactorizationParams& p,
                   std::vector<Node>& nodes, std::vector<char>& done) {
    const i64 N = n_;
    const i64 nn = static_cast<i64>(nodes.size());
    std::vector<int> kt(nn);
    for (i64 i = 0; i < nn; ++i) kt[i] = static_cast<int>(std::min<i64>(k, nodes[i].n1));
    MV Om("frach2::hfact::omega", N, k), Z("frach2::hfact::z", N, k), Y("frach2::hfact::y", N, k);
    // the sibling blocks through the factors below: Y = L^{-1} scale K_sib L^{-T} Om (Om is overwritten)
    auto scaledProduct = [&](int side_in, int side_out) {
      double t0 = clock();
      upperSolve(Om, Z, l, side_in);
      st_.seconds_solves += clock() - t0;
      t0 = clock();
      K.applySiblingBlocks(Z, Om, l);
      st_.seconds_products += clock() - t0;
      st_.product_columns += k;
      t0 = clock();
      auto s = scale;
      for (int v = 0; v < k; ++v)
        for (i64 i = 0; i < N; ++i) Om(i, v) *= s;
      lowerSolve(Om, Y, l, side_out);
      st_.seconds_solves += clock() - t0;
    };
    // pass 1: Gaussian on the rows of c2 (an exact identity where c1 is no larger than k)
    // (a generator per node and column: the same numbers however the work is split)
    std::vector<std::pair<i64, int>> cols;
    for (i64 i = 0; i < nn; ++i)
      if (!done[i])
        for (int v = 0; v < kt[i]; ++v) cols.emplace_back(i, v);
    detail::hostParallelFor(0, static_cast<i64>(cols.size()), [&](i64 q) {
      const Node& nd = nodes[cols[q].first];
      const int v = cols[q].second;
      std::mt19937_64 gen(p.seed + 1000003ull * static_cast<unsigned long long>(nd.b2 + 1) +
                          7919ull * static_cast<unsigned long long>(k) + 104729ull * static_cast<unsigned long long>(v));
      std::normal_distribution<double> g;
      for (i64 r = 0; r < nd.n2; ++r) Om(nd.b2 + r, v) = g(gen);
    });
    scaledProduct(2, 1);
    const double ta = clock();
    std::vector<ColMat> Q(nn);
    // (few nodes, the top levels: one at a time with the GEMMs on the host threads; else a node per thread)
    i64 level_rows = 0;
    for (const Node& nd : nodes) level_rows += nd.n1 + nd.n2;
    const bool wide = nn < detail::hostThreads() || (detail::haveSystemBlas() && level_rows >= kBlasNode * nn);
    auto eachNode = [&](const auto& f) {
      if (wide)
        for (i64 i = 0; i < nn; ++i) f(i);
      else
        detail::hostParallelFor(0, nn, f);
    };
    eachNode([&](i64 i) {
      if (done[i]) return;
      const Node& nd = nodes[i];
      if (kt[i] >= nd.n1) {
        Q[i] = ColMat::Identity(nd.n1, nd.n1);
        return;
      }
      Q[i] = rangeBasis(rows(Y, nd.b1, nd.n1).leftCols(kt[i]), wide);
    });
    // pass 2: Q1 on the rows of c1 -> C^T Q1 on the rows of c2
    Kokkos::deep_copy(Om, 0.0);
    detail::hostParallelFor(0, nn, [&](i64 i) {
      if (done[i]) return;
      const Node& nd = nodes[i];
      rows(Om, nd.b1, nd.n1).leftCols(Q[i].cols()) = Q[i];
    });
    st_.seconds_algebra += clock() - ta;
    scaledProduct(1, 2);
    const double tb = clock();
    int clamped = 0;
    double largest = 0;
    std::vector<int> cl(nn, 0), capped(nn, 0);
    std::vector<double> lg(nn, 0.0);
    eachNode([&](i64 i) {
      if (done[i]) return;
      Node& nd = nodes[i];
      const int q = static_cast<int>(Q[i].cols());
      const ColMat Bt = rows(Y, nd.b2, nd.n2).leftCols(q);  // (Q1^T C)^T = C^T Q1, n2 x q
      // its SVD from the q x q Gram matrix: Bt = Ub S Vb^T, Vb its eigenvectors (the kept values,
      // above the tolerance, are well above the Gram matrix's rounding)
      Eigen::SelfAdjointEigenSolver<ColMat> es(gram(Bt, wide));
      const Eigen::VectorXd ev = es.eigenvalues().reverse().cwiseMax(0.0);
      const ColMat Vb = es.eigenvectors().rowwise().reverse();
      const Eigen::VectorXd s = ev.cwiseSqrt();
      int r = 0;
      while (r < s.size() && r < p.max_rank && s(r) > p.tolerance) ++r;
      lg[i] = s.size() > 0 ? s(0) : 0.0;
      // enough samples: the rank leaves the oversampling, or the sketch was exact (q = n1)
      const bool exact = kt[i] >= nd.n1;
      // (a range basis narrower than the sketch: the block's numerical rank was below it)
      const bool captured = exact || q < kt[i] || r <= q - p.oversampling;
      // done: captured, or no more samples to come (at the rank cap, or at the most samples):
      // then kept as it is and counted as capped
      if (captured) {
        done[i] = 1;
      } else if (r >= p.max_rank || k >= p.max_rank + p.oversampling) {
        done[i] = 1;
        capped[i] = 1;
      }
      if (r > 0) {
        nd.V = product(Bt, Vb.leftCols(r) * s.head(r).cwiseInverse().asDiagonal(), wide);
        nd.U = product(Q[i], Vb.leftCols(r), wide);
      } else {
        nd.V.resize(nd.n2, 0);
        nd.U.resize(nd.n1, 0);
      }
      // COMPENSATION (see the top of the file): delta = the largest dropped value of the sketch
      // (0 without compensation)
      const double delta = !p.compensate ? 0.0 : (r < s.size() ? s(r) : 0.0);
      nd.gamma = 1.0 / std::sqrt(1.0 + delta);
      nd.a.resize(r);
      nd.b.resize(r);
      const double smax = p.compensate ? kMaxCompensatedValue : kMaxScaledSingularValue;
      for (int j = 0; j < r; ++j) {
        double sj = s(j);
        if (sj >= smax) {
          sj = smax;
          ++cl[i];
        }
        const double gp = std::sqrt((1.0 + delta) / (1.0 + sj)) - 1.0, gm = std::sqrt((1.0 + delta) / (1.0 - sj)) - 1.0;
        nd.a(j) = 0.5 * (gp + gm);
        nd.b(j) = 0.5 * (gp - gm);
      }
    });
    for (i64 i = 0; i < nn; ++i) {
      clamped += cl[i];
      largest = std::max(largest, lg[i]);
      st_.capped_nodes += capped[i];
    }
    st_.seconds_algebra += clock() - tb;
    st_.clamped_values += clamped;
    st_.largest_scaled_value = std::max(st_.largest_scaled_value, largest);
  }

  std::shared_ptr<const ClusterTree> tree_;
  i64 n_ = 0;
  std::vector<i64> perm_;
  std::unique_ptr<detail::LeafBlockScaling<Device>> leaves_;
  std::vector<std::vector<Node>> levels_;  ///< per level (below the leaves), the clusters with two children
  std::vector<std::vector<i64>> node_index_;  ///< their positions on the level
  HierarchicalFactorizationStats st_;
};

}  // namespace frach2

#endif
