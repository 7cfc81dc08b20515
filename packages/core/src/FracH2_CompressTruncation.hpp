// FracH2_CompressTruncation.hpp -- stage 3 of the compression (CompressCore::truncate) and the
// rank criterion that chooses its threshold (CompressCore::chooseRanks): the new, truncated
// bases are the leading singular vectors of each node's weighted far field, and one global
// threshold makes the dropped singular values a bound on the error.
//
//  3 Truncation (upsweep).  Leaf: SVD Z_t = P S W^T; the new basis is Q_t P(:,1:k).
//    Parent: Ehat_p = [G_c1 E'_c1; G_c2 E'_c2] (G_c = new child basis^T x old child basis),
//    SVD of Ehat_p Z_p = P S W^T; the new transfers are the row blocks of P(:,1:k) and
//    G_p = P(:,1:k)^T Ehat_p.  Every new basis is orthonormal and nested.
//
// RANK CRITERION (exact, documented; CompressionStats reports every number):
//   Keep the singular values sigma > tau at every node (a global absolute threshold), with
//       tau^2 = budget / (kappa * N_b),   budget = eps^2 ||A||_F^2 / c,
//   c = 2 for symmetric matrices (the row and the column projection both err), c = 1 for
//   non-symmetric ones (the weights hold rows and columns), N_b = number of nodes carrying a
//   basis (levels top..L), kappa = CompressionParams::kappa (8), ||A||_F the Frobenius norm of the input H^2 matrix
//   (dense part exact, far field exact from the S~_ts in orthonormal bases).
//   With orthonormal nested bases (Börm, "Efficient numerical methods for non-local
//   operators", ch. 6) the truncation error is bounded by the dropped singular values:
//       ||A - A_c||_F^2 <= c * D,   D = sum over nodes of the dropped sigma^2.
//   After the upsweep D is known exactly; if c D > eps^2 ||A||_F^2 tau is lowered
//   (tau <- 0.9 tau sqrt(budget / D), at most 8 times, then the strict tau^2 = budget / sum_t r1_t
//   which guarantees it) and the upsweep (cheap: small SVDs) is repeated.  Hence always
//       ||A - A_c||_F <= eps ||A||_F            (CompressionStats::error_bound = sqrt(cD)/||A||_F).
//   A relative apply error measured with a random vector estimates ||E||_F/||A||_F, so the
//   measured error of the compressed operator against the exact kernel is at most
//   eps + (interpolation error), i.e. <= 2 eps whenever the interpolation (m) reaches eps.
//   buildCompressedH2Matrix measures it on CompressionParams::check_rows sampled rows against
//   direct kernel sums and, if it exceeds 2 eps, sets tolerance_reached = false, fills
//   `warning` (with the measured error; usually m is too small for eps) and prints it.
//
// Refinement passes at the same threshold: FracH2_CompressRefinement.hpp.
#ifndef FRACH2_COMPRESS_TRUNCATION_HPP
#define FRACH2_COMPRESS_TRUNCATION_HPP

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include <Eigen/Dense>

#include "FracH2_CompressCore.hpp"
#include "FracH2_CompressDistributed.hpp"  // exchangeNeeded, gatherOwned
#include "FracH2_HostParallel.hpp"
#include "FracH2_Memory.hpp"

namespace frach2 {
namespace detail {

inline double CompressCore::truncate(double tau) {
  k.assign(nn, 0);
  if (top < 0) return 0.0;
  // A previous try's factors go first: G and P are never held twice.
  std::vector<std::vector<double>>(nn).swap(Gn);
  std::vector<std::vector<double>>(nn).swap(Pn);
  releaseFreedHeap();
  std::vector<double> drop(nn, 0.0);
  const double tau2 = tau * tau;
  // A part: before the shared levels, every node's rank and the split level's G from its owner.
  bool exchanged = false;
  auto exchangeK = [&] {
    exchanged = true;
    gatherOwned(k);
    const int split = splitLevel();
    exchangeNeeded([&](i64 t) { return i64(k[t]) * r1[t]; },
                   [&](i64 t) { return Gn[t].data(); },
                   [&](i64 t) {
                     Gn[t].assign(std::size_t(k[t]) * r1[t], 0.0);
                     return Gn[t].data();
                   },
                   [&](i64 t) { return ClusterTree::levelOf(t) == split; });
  };
  for (int l = L; l >= top; --l) {
    if (distributed() && l + 1 == splitLevel()) exchangeK();
    hostParallelFor(rowBegin(l), rowEnd(l),
        [&](const i64 t) {
          const int rt = r1[t], wt = w[t];
          if (rt == 0) return;
          RowMat Ehat;  // (rows x rt): old orthonormal coords of t -> new child coords
          int m1 = 0, m2 = 0;
          if (l == L) {
            Ehat = RowMat::Identity(rt, rt);
          } else {
            const i64 c1 = 2 * t + 1, c2 = 2 * t + 2;
            m1 = k[c1];
            m2 = k[c2];
            Ehat.resize(m1 + m2, rt);
            if (m1 > 0)
              Ehat.topRows(m1) = CMapM(Gn[c1].data(), m1, r1[c1]) * CMapM(E1.data() + E1_off[c1], r1[c1], rt);
            if (m2 > 0)
              Ehat.bottomRows(m2) = CMapM(Gn[c2].data(), m2, r1[c2]) * CMapM(E1.data() + E1_off[c2], r1[c2], rt);
          }
          const int mrows = static_cast<int>(Ehat.rows());
          int kt = 0;
          Eigen::MatrixXd Ukeep;
          if (wt > 0 && mrows > 0 && gram) {
            // The left singular vectors and sigma^2 of Ehat Z_t: the eigenpairs of Ehat G_t Ehat^T
            // (ascending; negative rounding noise counts as 0).
            double* Gt = scratch(2, std::size_t(rt) * rt);
            unpackGram(t, Gt);
            Eigen::MatrixXd C;
            if (l == L) {  // (Ehat = I)
              C = CMapM(Gt, rt, rt);
            } else {
              MapM EG(scratch(1, std::size_t(mrows) * rt), mrows, rt);  // (scratch: see S~)
              EG.noalias() = Ehat * CMapM(Gt, rt, rt);
              C.noalias() = EG * Ehat.transpose();
            }
            Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(C);
            const auto& ev = es.eigenvalues();
            const int kmax = std::min(wt, mrows);  // (rank(Ehat Z_t) <= w_t)
            double d = 0;
            for (int i = mrows - 1; i >= 0; --i) {
              const double lam = std::max(ev(i), 0.0);
              if (std::sqrt(lam) > tau && kt == mrows - 1 - i && kt < kmax) ++kt;
              else d += lam;
            }
            drop[t] = d;
            Ukeep = es.eigenvectors().rightCols(kt).rowwise().reverse();
          } else if (wt > 0 && mrows > 0) {
            Eigen::MatrixXd W = Ehat * CMapM(Zn[t].data(), rt, wt);
            Eigen::BDCSVD<Eigen::MatrixXd> svd(W, Eigen::ComputeThinU);
            const auto& sv = svd.singularValues();
            double d = 0;
            for (int i = 0; i < sv.size(); ++i) {
              if (sv(i) > tau) kt = i + 1;
              else d += sv(i) * sv(i);
            }
            // sigma sorted decreasingly: kt = number above tau.
            drop[t] = d;
            Ukeep = svd.matrixU().leftCols(kt);
          } else {
            // No weight: nothing of this node is ever used; rank 0, nothing dropped.
            drop[t] = 0.0;
          }
          (void)tau2;
          k[t] = kt;
          Gn[t].assign(std::size_t(kt) * rt, 0.0);
          if (kt > 0) MapM(Gn[t].data(), kt, rt) = Ukeep.transpose() * Ehat;
          if (l < L) {
            Pn[t].assign(std::size_t(m1 + m2) * kt, 0.0);
            if (kt > 0) MapM(Pn[t].data(), m1 + m2, kt) = Ukeep;
          }
        });
  }
  if (distributed() && !exchanged) exchangeK();
  double D = 0;
  for (i64 t = 0; t < nn; ++t) D += countsLevel(ClusterTree::levelOf(t)) ? drop[t] : 0.0;
  return distributed() ? exchange->sumAll(D) : D;
}

inline void CompressCore::chooseRanks(double eps, CompressionStats& st, double tau_fixed, double norm2_fixed) {
  const double c = symmetric ? 2.0 : 1.0;
  if (tau_fixed > 0) {  // refinement pass: the first pass's threshold and norm
    const double D = truncate(tau_fixed);
    st.threshold = tau_fixed;
    st.dropped = D;
    st.threshold_tries = 1;
    st.norm_fro = std::sqrt(norm2_fixed);
    st.error_bound = norm2_fixed > 0 ? std::sqrt(c * D / norm2_fixed) : 0.0;
    return;
  }
  const double norm2 = norm2_far + norm2_dense;
  const double budget = eps * eps * norm2 / c;
  i64 nb = 0;
  double sum_r1 = 0;
  for (i64 t = 0; t < nn; ++t)
    if (active(t) && r1[t] > 0) { ++nb; sum_r1 += r1[t]; }
  double tau = nb > 0 ? std::sqrt(budget / (kappa * double(nb))) : 0.0;
  double D = truncate(tau);
  int tries = 1;
  while (c * D > eps * eps * norm2 && tries < 9) {
    tau *= 0.9 * std::sqrt(budget / D);
    D = truncate(tau);
    ++tries;
  }
  if (c * D > eps * eps * norm2) {  // strict threshold: D <= sum_t r1_t tau^2 = budget
    tau = std::sqrt(budget / std::max(sum_r1, 1.0));
    D = truncate(tau);
    ++tries;
  }
  st.threshold = tau;
  st.dropped = D;
  st.threshold_tries = tries;
  st.norm_fro = std::sqrt(norm2);
  st.norm_fro_dense = std::sqrt(norm2_dense);
  st.error_bound = norm2 > 0 ? std::sqrt(c * D / norm2) : 0.0;
}

}  // namespace detail
}  // namespace frach2

#endif
