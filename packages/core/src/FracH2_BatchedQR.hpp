// FracH2_BatchedQR.hpp -- Householder QR of many small dense matrices at once, one Kokkos team
// per matrix, in any execution space (the compression's per-node QRs on the device instead of
// Eigen on the host; not yet called by the compression).
//
//   batchedHouseholderQR<Exec>(batch, tau, tau_offset);   // in place, LAPACK dgeqrf's layout
//   batchedFormThinQ<Exec>(batch, tau, tau_offset, q, q_offset);
//
// A batch is one flat View of doubles holding matrix b column-major at data(offset(b)) with
// rows(b) x cols(b) entries and leading dimension rows(b) -- the engine's layout of its small
// per-node blocks (offsets into one allocation, FracH2_H2Matrix.hpp), so a level's stacked
// weights can be factored where they were assembled.  Sizes may differ from matrix to matrix
// (an empty matrix is allowed).
//
// After batchedHouseholderQR, matrix b holds R in its upper triangle (min(m, n) x n) and the
// Householder vectors v_k (v_k(k) = 1 implied) below the diagonal; tau(tau_offset(b) + k),
// k < min(m, n), are the reflectors' factors: H_k = I - tau_k v_k v_k^T, A = H_0 ... H_{p-1} R.
// The sign convention is LAPACK's (beta = -sign(alpha) ||x||), so R matches dgeqrf's and
// Eigen's HouseholderQR's to rounding; a zero column below the diagonal gives tau = 0 (H = I).
//
// Parallelism: a team per matrix; a step's column norm is a team reduction, its reflector is
// applied to the trailing columns with a team thread per column and the vector lanes over its
// rows (ThreadVectorRange: on a GPU a warp's lanes read a column's consecutive rows).
#ifndef FRACH2_BATCHEDQR_HPP
#define FRACH2_BATCHEDQR_HPP

#include <Kokkos_Core.hpp>

#include <cstdint>
#include <stdexcept>
#include <string>

namespace frach2 {

/// Many column-major matrices in one View (see the header).
template <class MemorySpace>
struct MatrixBatch {
  Kokkos::View<double*, MemorySpace> data;
  Kokkos::View<std::int64_t*, MemorySpace> offset;  ///< start of matrix b in data
  Kokkos::View<int*, MemorySpace> rows, cols;
  std::int64_t size() const { return static_cast<std::int64_t>(offset.extent(0)); }
};

namespace detail {
template <class MS>
void requireBatchShape(const MatrixBatch<MS>& batch, std::int64_t tau_offsets, const char* what) {
  const std::int64_t nb = batch.size();
  if (static_cast<std::int64_t>(batch.rows.extent(0)) != nb || static_cast<std::int64_t>(batch.cols.extent(0)) != nb ||
      tau_offsets != nb)
    throw std::invalid_argument(std::string("frach2::") + what + ": " + std::to_string(nb) + " offsets, " +
                                std::to_string(batch.rows.extent(0)) + " row counts, " +
                                std::to_string(batch.cols.extent(0)) + " column counts and " +
                                std::to_string(tau_offsets) + " tau offsets: expected one of each per matrix");
}

/// c(k:m) -= tk v (v^T c(k:m)) with v(k) = 1 implied and v(i > k) stored: the reflector H_k applied
/// to one column c by one team thread, its vector lanes over the rows.
template <class Member>
KOKKOS_INLINE_FUNCTION void applyReflector(const Member& team, const double* v, double tk, int k, int m, double* c) {
  const double ck = c[k];  // (read by every lane before the reduction: lane 0 writes it below)
  double w = 0;
  Kokkos::parallel_reduce(
      Kokkos::ThreadVectorRange(team, k + 1, m), [&](const int i, double& s) { s += v[i] * c[i]; }, w);
  w = tk * (w + ck);
  Kokkos::single(Kokkos::PerThread(team), [&]() { c[k] -= w; });
  Kokkos::parallel_for(Kokkos::ThreadVectorRange(team, k + 1, m), [&](const int i) { c[i] -= w * v[i]; });
}
}  // namespace detail

/// In-place Householder QR of every matrix of the batch (layout: see the header).
template <class ExecSpace, class MS>
void batchedHouseholderQR(const MatrixBatch<MS>& batch, const Kokkos::View<double*, MS>& tau,
                          const Kokkos::View<std::int64_t*, MS>& tau_offset) {
  detail::requireBatchShape(batch, static_cast<std::int64_t>(tau_offset.extent(0)), "batchedHouseholderQR");
  using policy = Kokkos::TeamPolicy<ExecSpace>;
  using member = typename policy::member_type;
  const auto A = batch.data;
  const auto off = batch.offset;
  const auto rows = batch.rows, cols = batch.cols;
  const auto T = tau;
  const auto toff = tau_offset;
  Kokkos::parallel_for(
      "frach2::batched_householder_qr", policy(batch.size(), Kokkos::AUTO),
      KOKKOS_LAMBDA(const member& team) {
        const std::int64_t b = team.league_rank();
        const int m = rows(b), n = cols(b);
        double* a = A.data() + off(b);
        double* t = T.data() + toff(b);
        const int p = m < n ? m : n;
        for (int k = 0; k < p; ++k) {
          double* ak = a + static_cast<std::int64_t>(k) * m;  // column k
          double xnorm2 = 0;
          Kokkos::parallel_reduce(
              Kokkos::TeamThreadRange(team, k + 1, m), [&](const int i, double& s) { s += ak[i] * ak[i]; }, xnorm2);
          const double alpha = ak[k];
          double tk = 0, scale = 0;
          if (xnorm2 > 0) {
            const double norm = Kokkos::Experimental::sqrt(alpha * alpha + xnorm2);
            const double beta = alpha >= 0 ? -norm : norm;
            tk = (beta - alpha) / beta;
            scale = 1.0 / (alpha - beta);
            team.team_barrier();  // (every thread has read alpha before it is overwritten)
            Kokkos::single(Kokkos::PerTeam(team), [&]() {
              ak[k] = beta;
              t[k] = tk;
            });
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, k + 1, m), [&](const int i) { ak[i] *= scale; });
          } else {
            Kokkos::single(Kokkos::PerTeam(team), [&]() { t[k] = 0.0; });
          }
          team.team_barrier();
          if (tk != 0.0) {
            // A(k:m, j) -= tau v (v^T A(k:m, j)) for the trailing columns j, one thread each.
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, k + 1, n), [&](const int j) {
              detail::applyReflector(team, ak, tk, k, m, a + static_cast<std::int64_t>(j) * m);
            });
          }
          team.team_barrier();
        }
      });
}

/// The thin Q (rows(b) x min(rows(b), cols(b)), column-major, leading dimension rows(b)) of every
/// matrix factored by batchedHouseholderQR, into q at q_offset(b).
template <class ExecSpace, class MS>
void batchedFormThinQ(const MatrixBatch<MS>& factored, const Kokkos::View<double*, MS>& tau,
                      const Kokkos::View<std::int64_t*, MS>& tau_offset, const Kokkos::View<double*, MS>& q,
                      const Kokkos::View<std::int64_t*, MS>& q_offset) {
  detail::requireBatchShape(factored, static_cast<std::int64_t>(tau_offset.extent(0)), "batchedFormThinQ");
  if (q_offset.extent(0) != factored.offset.extent(0))
    throw std::invalid_argument("frach2::batchedFormThinQ: " + std::to_string(q_offset.extent(0)) +
                                " Q offsets for " + std::to_string(factored.size()) + " matrices");
  using policy = Kokkos::TeamPolicy<ExecSpace>;
  using member = typename policy::member_type;
  const auto A = factored.data;
  const auto off = factored.offset;
  const auto rows = factored.rows, cols = factored.cols;
  const auto T = tau;
  const auto toff = tau_offset;
  const auto Q = q;
  const auto qoff = q_offset;
  Kokkos::parallel_for(
      "frach2::batched_form_thin_q", policy(factored.size(), Kokkos::AUTO),
      KOKKOS_LAMBDA(const member& team) {
        const std::int64_t b = team.league_rank();
        const int m = rows(b), n = cols(b);
        const int p = m < n ? m : n;
        const double* a = A.data() + off(b);
        const double* t = T.data() + toff(b);
        double* qb = Q.data() + qoff(b);
        // Q = H_0 ... H_{p-1} I(:, 0:p), applied from the last reflector back (H_k touches
        // rows k.. and, acting on I's columns, only columns k..).
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, p), [&](const int j) {
          Kokkos::parallel_for(Kokkos::ThreadVectorRange(team, m),
                               [&](const int i) { qb[static_cast<std::int64_t>(j) * m + i] = i == j ? 1.0 : 0.0; });
        });
        team.team_barrier();
        for (int k = p - 1; k >= 0; --k) {
          const double tk = t[k];
          if (tk != 0.0) {
            const double* v = a + static_cast<std::int64_t>(k) * m;  // v(k) = 1, v(i > k) stored
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, k, p), [&](const int j) {
              detail::applyReflector(team, v, tk, k, m, qb + static_cast<std::int64_t>(j) * m);
            });
          }
          team.team_barrier();
        }
      });
}

}  // namespace frach2

#endif  // FRACH2_BATCHEDQR_HPP
