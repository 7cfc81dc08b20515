// FracH2_CompressDevice.hpp -- the compression's batched small products as Kokkos team kernels
// (the compression's linear algebra on the device).
//
// buildCompressedH2Matrix (FracH2_BuildCompressedH2.hpp) spends most of its linear algebra in two
// batches of small dense products, one matrix per node or per block:
//   gramRowsOnDevice      the Gram weights of a level's rows,
//                           G_t = E'_t G_parent E'_t^T + sum of the class products S~ S~^T,
//                         each G a lower triangle by rows in one pool (CompressCore::Zg's layout);
//   projectBlocksOnDevice the projection of the coupling blocks, S'_ts = H_t S_ts H_s^T.
// Both run one team per node / block in Device's execution space, so that on a GPU the
// products never cross to the host (the class products, O(classes) small, and the projectors
// H go up once; the couplings are written in place in the output matrix).  On a host build
// they run in the host execution space: CompressionParams::linear_algebra = Device there is how
// the tests check them against the host path (Eigen).
//
// Memory access (why the loops are ordered as they are): within a team, consecutive threads
// take consecutive output columns, so in the inner products the operand that varies with the
// column is read contiguously (coalesced on a GPU) and the other is the same address for the
// whole row (a broadcast); the O(r^2) set-up loops (unpacking, transposing) are strided.  The
// Gram rows' second operands (the parent's G unpacked; F = G_p E'^T, F(c, i) at c * rt + i) are
// per-row work arrays in Device memory; the projection's H_s^T and S H_s^T live in team scratch
// (on-chip) when they fit in 40 kB, else in a work array too.  Work arrays are bounded by
// work_bytes per launch (rows / blocks launched in sub-batches that fit).
#ifndef FRACH2_COMPRESS_DEVICE_HPP
#define FRACH2_COMPRESS_DEVICE_HPP

#include <Kokkos_Core.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "FracH2_H2BlockKernels.hpp"  // toDevice
#include "FracH2_H2Matrix_def.hpp"        // isDeviceOnlyMemory
#include "FracH2_Memory.hpp"          // checkDeviceErrors, isDeviceOnlyMemory

namespace frach2 {
namespace detail {

/// (i, j), j <= i, of entry p of a lower triangle stored by rows.
KOKKOS_INLINE_FUNCTION void packedIndex(std::int64_t p, int& i, int& j) {
  int r = static_cast<int>((::sqrt(8.0 * double(p) + 1.0) - 1.0) * 0.5);
  while (std::int64_t(r) * (r + 1) / 2 > p) --r;
  while (std::int64_t(r + 1) * (r + 2) / 2 <= p) ++r;
  i = r;
  j = static_cast<int>(p - std::int64_t(r) * (r + 1) / 2);
}

/// The rows of one Gram batch (host side; copied to Device per call).
struct GramRowBatch {
  std::vector<std::int64_t> g_off;   ///< the row's triangle in the pool
  std::vector<std::int64_t> gp_off;  ///< the parent's triangle, or -1: no parent weight
  std::vector<std::int64_t> e_off;   ///< E'_t (rt x rp, row-major) in E1
  std::vector<std::int64_t> rt, rp;  ///< r1_t, r1_parent (rp unused when gp_off < 0)
  std::vector<std::int64_t> c_ptr{0};  ///< CSR of the class products each row adds
  std::vector<std::int64_t> c_off;   ///< offsets of those products (rt x rt, row-major) in prod
  std::size_t size() const { return g_off.size(); }
  void clear() {
    g_off.clear();
    gp_off.clear();
    e_off.clear();
    rt.clear();
    rp.clear();
    c_ptr.assign(1, 0);
    c_off.clear();
  }
};

/// Rows [q0, q1) of a batch whose work (woff: prefix sums, in doubles) fits in cap doubles
/// (at least one row).
inline std::int64_t subBatchEnd(const std::vector<std::int64_t>& woff, std::int64_t q0, std::int64_t cap) {
  const std::int64_t n = static_cast<std::int64_t>(woff.size()) - 1;
  std::int64_t q1 = q0 + 1;
  while (q1 < n && woff[q1 + 1] - woff[q0] <= cap) ++q1;
  return q1;
}

/// work (Device memory) grown to at least `need` doubles; the kernels that used it have been
/// fenced by the caller.
template <class Mem>
void growDeviceWork(Kokkos::View<double*, Mem>& work, std::int64_t need, const char* label) {
  if (static_cast<std::int64_t>(work.extent(0)) >= need) return;
  work = Kokkos::View<double*, Mem>();
  work = Kokkos::View<double*, Mem>(Kokkos::view_alloc(std::string(label), Kokkos::WithoutInitializing), need);
}

/// G_t for the rows of `b` into the pool Zg (Device memory).  E1: the transfers E'; prod: the
/// class products.  work: grown as needed, at most ~work_bytes per launch (rows are launched
/// in sub-batches that fit; a single row larger than that gets its own).
template <class Device>
void gramRowsOnDevice(const Kokkos::View<double*, typename Device::memory_space>& Zg,
                      const Kokkos::View<double*, typename Device::memory_space>& E1,
                      const Kokkos::View<double*, typename Device::memory_space>& prod, const GramRowBatch& b,
                      Kokkos::View<double*, typename Device::memory_space>& work, double work_bytes = 256e6) {
  using exec = typename Device::execution_space;
  using mem = typename Device::memory_space;
  using i64 = std::int64_t;
  using member_type = typename Kokkos::TeamPolicy<exec>::member_type;
  const i64 nr = static_cast<i64>(b.size());
  if (nr == 0) return;
  // Per-row work: the parent's G unpacked (rp x rp) and F^T (rp x rt).
  std::vector<i64> woff(nr + 1, 0);
  for (i64 q = 0; q < nr; ++q) woff[q + 1] = woff[q] + (b.gp_off[q] >= 0 ? b.rp[q] * b.rp[q] + b.rp[q] * b.rt[q] : 0);
  auto g_off = toDevice<mem>(b.g_off, "frach2::compress::gram_g_off");
  auto gp_off = toDevice<mem>(b.gp_off, "frach2::compress::gram_gp_off");
  auto e_off = toDevice<mem>(b.e_off, "frach2::compress::gram_e_off");
  auto rtv = toDevice<mem>(b.rt, "frach2::compress::gram_rt");
  auto rpv = toDevice<mem>(b.rp, "frach2::compress::gram_rp");
  auto c_ptr = toDevice<mem>(b.c_ptr, "frach2::compress::gram_c_ptr");
  auto c_off = toDevice<mem>(b.c_off, "frach2::compress::gram_c_off");
  auto w_off = toDevice<mem>(woff, "frach2::compress::gram_w_off");
  const i64 cap = std::max<i64>(1, static_cast<i64>(work_bytes / 8.0));
  i64 q0 = 0;
  while (q0 < nr) {
    const i64 q1 = subBatchEnd(woff, q0, cap);
    Kokkos::fence();  // (the previous sub-batch may still use work)
    growDeviceWork(work, woff[q1] - woff[q0], "frach2::compress::gram_work");
    auto Z = Zg;
    auto E = E1;
    auto P = prod;
    auto W = work;
    const i64 base = woff[q0], first = q0;
    Kokkos::parallel_for(
        "frach2::compress::gram_rows", Kokkos::TeamPolicy<exec>(q1 - q0, Kokkos::AUTO),
        KOKKOS_LAMBDA(const member_type& team) {
          const i64 q = first + team.league_rank();
          const int rt = static_cast<int>(rtv(q));
          const i64 np = i64(rt) * (rt + 1) / 2;
          double* G = Z.data() + g_off(q);
          const i64 c0 = c_ptr(q), c1 = c_ptr(q + 1);
          if (gp_off(q) < 0) {  // no parent weight: the products alone
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, np), [&](const i64 p) {
              int i, j;
              packedIndex(p, i, j);
              double acc = 0;
              for (i64 c = c0; c < c1; ++c) acc += P(c_off(c) + i64(i) * rt + j);
              G[p] = acc;
            });
            return;
          }
          const int rp = static_cast<int>(rpv(q));
          const double* gp = Z.data() + gp_off(q);
          const double* Et = E.data() + e_off(q);
          double* Gf = W.data() + (w_off(q) - base);
          double* FT = Gf + i64(rp) * rp;
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, i64(rp) * rp), [&](const i64 x) {
            const i64 a = x / rp, c = x - a * rp;
            Gf[x] = a >= c ? gp[a * (a + 1) / 2 + c] : gp[c * (c + 1) / 2 + a];
          });
          team.team_barrier();
          // F = G_p E'^T (rp x rt): F(c, i) = sum_a G_p(c, a) E'(i, a) at FT[c * rt + i]
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, i64(rt) * rp), [&](const i64 x) {
            const i64 i = x / rp, c = x - i * rp;
            const double* ei = Et + i * rp;
            double acc = 0;
            for (int a = 0; a < rp; ++a) acc += ei[a] * Gf[i64(a) * rp + c];
            FT[c * rt + i] = acc;
          });
          team.team_barrier();
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, np), [&](const i64 p) {
            int i, j;
            packedIndex(p, i, j);
            const double* ei = Et + i64(i) * rp;
            double acc = 0;
            for (int c = 0; c < rp; ++c) acc += ei[c] * FT[i64(c) * rt + j];
            for (i64 u = c0; u < c1; ++u) acc += P(c_off(u) + i64(i) * rt + j);
            G[p] = acc;
          });
        });
    q0 = q1;
  }
  Kokkos::fence();
  if (isDeviceOnlyMemory<mem>()) checkDeviceErrors("frach2::buildCompressedH2Matrix (the Gram weights on the device)");
}

/// The blocks of one projection batch (host side).
struct ProjectBatch {
  std::vector<std::int64_t> ht_off, hs_off;  ///< H_t (kt x r0t), H_s (ks x r0s), row-major, in H
  std::vector<std::int64_t> raw_off;         ///< S (r0t x r0s, row-major) in the raw blocks
  std::vector<std::int64_t> out_off;         ///< S' (kt x ks, row-major) in the output level
  std::vector<std::int64_t> kt, ks, r0t, r0s;
  std::size_t size() const { return out_off.size(); }
};

/// S' = H_t S H_s^T for the blocks of `b`, written into `out` (Device memory).  work: for
/// blocks whose H_s^T and S H_s^T do not fit in 40 kB of team scratch (grown as needed, at most
/// ~work_bytes per launch).
template <class Device>
void projectBlocksOnDevice(const Kokkos::View<double*, typename Device::memory_space>& H,
                           const Kokkos::View<double*, typename Device::memory_space>& raw,
                           const Kokkos::View<double*, typename Device::memory_space>& out, const ProjectBatch& b,
                           Kokkos::View<double*, typename Device::memory_space>& work, double work_bytes = 256e6) {
  using exec = typename Device::execution_space;
  using mem = typename Device::memory_space;
  using i64 = std::int64_t;
  using policy = Kokkos::TeamPolicy<exec>;
  using member_type = typename policy::member_type;
  using scratch_view = Kokkos::View<double*, typename exec::scratch_memory_space, Kokkos::MemoryUnmanaged>;
  const i64 nb = static_cast<i64>(b.size());
  if (nb == 0) return;
  // Per block: H_s^T (r0s x ks) and S H_s^T (r0t x ks).  In team scratch (level 0, on-chip) if
  // every block's fit in 40 kB (2D, m 10: 100 x 18 x 2 doubles = 29 kB), else in `work` (level-1
  // scratch would be a pool of bytes x concurrent teams that Kokkos keeps until finalize).
  i64 most = 0;
  std::vector<i64> woff(nb + 1, 0);
  for (i64 q = 0; q < nb; ++q) {
    const i64 need = (b.kt[q] > 0 && b.ks[q] > 0) ? (b.r0s[q] + b.r0t[q]) * b.ks[q] : 0;
    most = std::max(most, need);
    woff[q + 1] = woff[q] + need;
  }
  auto ht = toDevice<mem>(b.ht_off, "frach2::compress::proj_ht");
  auto hs = toDevice<mem>(b.hs_off, "frach2::compress::proj_hs");
  auto ro = toDevice<mem>(b.raw_off, "frach2::compress::proj_raw");
  auto oo = toDevice<mem>(b.out_off, "frach2::compress::proj_out");
  auto ktv = toDevice<mem>(b.kt, "frach2::compress::proj_kt");
  auto ksv = toDevice<mem>(b.ks, "frach2::compress::proj_ks");
  auto rtv = toDevice<mem>(b.r0t, "frach2::compress::proj_r0t");
  auto rsv = toDevice<mem>(b.r0s, "frach2::compress::proj_r0s");
  const std::size_t bytes = scratch_view::shmem_size(static_cast<std::size_t>(most));
  const bool in_scratch = bytes <= 40000;
  auto wo = toDevice<mem>(woff, "frach2::compress::proj_work_off");
  const i64 cap = in_scratch ? nb : std::max<i64>(1, static_cast<i64>(work_bytes / 8.0));
  i64 q0 = 0;
  while (q0 < nb) {
    const i64 q1 = in_scratch ? nb : subBatchEnd(woff, q0, cap);
    if (!in_scratch) {
      Kokkos::fence();  // (the previous sub-batch may still use work)
      growDeviceWork(work, woff[q1] - woff[q0], "frach2::compress::project_work");
    }
    auto pol = policy(q1 - q0, Kokkos::AUTO);
    if (in_scratch) pol.set_scratch_size(0, Kokkos::PerTeam(bytes));
    auto Hv = H;
    auto Sv = raw;
    auto Ov = out;
    auto Wv = work;
    const i64 first = q0, base = woff[q0];
    Kokkos::parallel_for(
      "frach2::compress::project_blocks", pol, KOKKOS_LAMBDA(const member_type& team) {
        const i64 q = first + team.league_rank();
        const int kt = static_cast<int>(ktv(q)), ks = static_cast<int>(ksv(q));
        const int rt = static_cast<int>(rtv(q)), rs = static_cast<int>(rsv(q));
        if (kt == 0 || ks == 0) return;
        double* HsT;  // (rs x ks)
        if (in_scratch) {
          scratch_view sc(team.team_scratch(0), static_cast<std::size_t>(rs + rt) * ks);
          HsT = sc.data();
        } else {
          HsT = Wv.data() + (wo(q) - base);
        }
        double* T = HsT + i64(rs) * ks;  // S H_s^T (rt x ks)
        const double* Hs = Hv.data() + hs(q);
        const double* Ht = Hv.data() + ht(q);
        const double* S = Sv.data() + ro(q);
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, i64(rs) * ks), [&](const i64 x) {
          const i64 c = x / ks, j = x - c * ks;
          HsT[x] = Hs[j * rs + c];
        });
        team.team_barrier();
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, i64(rt) * ks), [&](const i64 x) {
          const i64 a = x / ks, j = x - a * ks;
          const double* sa = S + a * rs;
          double acc = 0;
          for (int c = 0; c < rs; ++c) acc += sa[c] * HsT[i64(c) * ks + j];
          T[x] = acc;
        });
        team.team_barrier();
        double* O = Ov.data() + oo(q);
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, i64(kt) * ks), [&](const i64 x) {
          const i64 i = x / ks, j = x - i * ks;
          const double* hi = Ht + i * rt;
          double acc = 0;
          for (int a = 0; a < rt; ++a) acc += hi[a] * T[i64(a) * ks + j];
          O[x] = acc;
        });
      });
    q0 = q1;
  }
  Kokkos::fence();
  if (isDeviceOnlyMemory<mem>()) checkDeviceErrors("frach2::buildCompressedH2Matrix (the projection on the device)");
}

}  // namespace detail
}  // namespace frach2

#endif
