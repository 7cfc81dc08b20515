// FracH2_H2Apply.hpp -- the apply phases of H2Matrix (layout and phases: FracH2_H2Matrix.hpp):
// multiplyClusterOrder (upsweeps, coupling, downsweep, leaves + dense near field), combine,
// apply (input order) and applyClusterOrder.  Included at the end of FracH2_H2Matrix_def.hpp.
#ifndef FRACH2_H2APPLY_HPP
#define FRACH2_H2APPLY_HPP

#include "FracH2_H2Matrix.hpp"
#include "FracH2_H2BlockKernels.hpp"
#include "FracH2_H2ApplyHost.hpp"
#include "FracH2_H2BatchedApply.hpp"

#include <cstdlib>
#include <cstring>

namespace frach2 {

template <class Device>
bool H2Matrix<Device>::usesBatchedApply(int nv) const {
#if defined(KOKKOS_ENABLE_CUDA)
  if constexpr (std::is_same<execution_space, Kokkos::Cuda>::value) {
    if (!share_.whole() || nv <= 0 || !tree_) return false;
    const char* e = std::getenv("FRACH2_APPLY_ENGINE");
    if (e != nullptr && std::strcmp(e, "kernels") == 0) return false;
    if (e != nullptr && std::strcmp(e, "batched") == 0) return true;
    return nv >= kBatchedMinVectors;
  }
#endif
  (void)nv;
  return false;
}

template <class Device>
void H2Matrix<Device>::multiplyClusterOrder(const const_multivector_type& Xc,
                                            const multivector_type& Z) const {
  if (!share_.whole())
    throw std::logic_error("frach2::H2Matrix: a part of a distributed matrix needs the x^ exchange in its apply");
  multiplyClusterOrder(Xc, Z, HatExchange());
}

// A part of a distributed matrix (share_, FracH2_H2Slice.hpp) runs the same phases over its
// rows of every level; a pair (t, s) is read once only if both rows are its own (ownsRow),
// and `exchange` brings in the x^ of other parts' nodes after the upsweep of its subtrees,
// before the shared levels above the split (computed by every part alike) and the couplings.
template <class Device>
void H2Matrix<Device>::multiplyClusterOrder(const const_multivector_type& Xc, const multivector_type& Z,
                                            const HatExchange& exchange) const {
  const int nv = static_cast<int>(Xc.extent(1));
  if (usesBatchedApply(nv)) {  // the whole matrix as batched vendor GEMMs (FracH2_H2BatchedApply.hpp)
    ensureWorkspace(nv, false);
    if (!batched_) batched_ = std::make_shared<H2BatchedApply<Device>>(*this);
    batched_->multiplyClusterOrder(Xc, Z, xhat_, yhat_);
    return;
  }
  ensureWorkspace(nv);
  const ClusterTree& T = *tree_;
  const int L = T.leafLevel();
  const TreeShare& sh = share_;
  const index_type lb = sh.row_begin[L];
  const index_type nleaves = sh.numRows(L);
  const bool distributed = !sh.whole();
  auto xhat = xhat_;
  auto yhat = yhat_;
  auto W = w_;  // pair buffer of the single-read apply of symmetric pairs
  const std::ptrdiff_t ldw = static_cast<std::ptrdiff_t>(W.stride(1));
  auto rank = rank_;
  auto hoff = hat_off_;
  auto nbeg = node_begin_;
  auto nend = node_end_;
  auto U = basis_;
  auto uoff = basis_off_;
  const int top = top_;
  // FRACH2_DEVICE_PATHS_ON_HOST (tests only): take the GPU branches on the host too, so
  // that their logic is checked against the dense product on a machine without a GPU
  // (test core_h2_apply_device_paths).
#if defined(FRACH2_DEVICE_PATHS_ON_HOST) && FRACH2_DEVICE_PATHS_ON_HOST
  constexpr bool kHost = false;
#else
  constexpr bool kHost = std::is_same<execution_space, Kokkos::DefaultHostExecutionSpace>::value;
#endif
#if defined(FRACH2_HOST_AVX2_DISPATCH)
  // Host with AVX2/FMA: >= 2 kVecBlock vectors and more than one host thread, column ranges
  // on the host threads; fewer vectors (one: CG, time steps, power iterations), the loops
  // over clusters on the host threads (FracH2_H2ApplyHost.hpp says why).  Debian's Serial
  // Kokkos would run the kernels below on one core (benchmarks/paper/README.md, Case 1).
  if constexpr (kHost) {
    if (detail::hostHasAvx2Fma()) {
      if (distributed) {  // one set of panels (the exchange is one call per apply)
        multiplyClusterOrderHost(Xc, Z, 0, nv, true, &exchange);
        return;
      }
      if (nv >= 2 * detail::kVecBlock && detail::hostThreads() > 1) {
        detail::hostColumnThreads(nv, detail::hostThreads(),
                                  [&](int v0, int v1) { multiplyClusterOrderHost(Xc, Z, v0, v1, false); });
        return;
      }
      if (nv > 0 && nv < 2 * detail::kVecBlock) {
        multiplyClusterOrderHost(Xc, Z, 0, nv, true);
        return;
      }
    }
  }
#endif
  // Column strides of the LayoutLeft multivectors (column v of x^ starts at &xhat(0, v)).
  // (View::stride, not element addresses: this runs on the host for device Views too.)
  const std::ptrdiff_t ldh = static_cast<std::ptrdiff_t>(xhat.stride(1));
  const std::ptrdiff_t ldx = static_cast<std::ptrdiff_t>(Xc.stride(1));
  // Host multi-vector path: per-team scratch for one transposed block of x (max over ranks
  // and cluster sizes) x kVecBlock.
  const bool use_scratch = kHost && nv >= detail::kVecBlock;
  const std::size_t scratch_bytes =
      use_scratch ? sizeof(double) * detail::kVecBlock *
                        static_cast<std::size_t>(std::max<index_type>(max_rank_, max_leaf_))
                  : 0;
  // Vector lanes of the coupling, downsweep and near-field teams (setTeamVectorLength; the
  // upsweeps keep one lane: their threads own output rows and write outside vector ranges).
  const int lanes =
      std::is_same<execution_space, Kokkos::DefaultHostExecutionSpace>::value ? 1 : vector_length_;
  const int leaf_lanes =
      std::is_same<execution_space, Kokkos::DefaultHostExecutionSpace>::value ? 1 : leafTeamVectorLength();
  auto withScratch = [&](team_policy pol, std::size_t extra = 0) {
    if (use_scratch) pol.set_scratch_size(0, Kokkos::PerTeam(scratch_bytes + extra));
    return pol;
  };
  // ... and, for a symmetric matrix, one transposed dense / coupling block.
  const bool pairs_once = symmetric_;  // (t, s), s < t: stored as the block (s, t), read transposed
  const std::size_t dense_scratch_bytes =
      use_scratch && pairs_once ? sizeof(double) * static_cast<std::size_t>(max_leaf_ * max_leaf_) : 0;
  const std::size_t coupling_scratch_bytes =
      use_scratch && pairs_once ? sizeof(double) * static_cast<std::size_t>(max_rank_ * max_rank_) : 0;

  // Host, >= kVecBlock vectors, CPU with AVX2/FMA: the basis and transfer products of the
  // sweeps as block products too (detail::addBlockProduct: kVecBlock vectors per pass over
  // each matrix, compute-bound); otherwise one vector at a time (an axpy or dot per row).
#if defined(FRACH2_HOST_AVX2_DISPATCH)
  const bool sweep_blocks = use_scratch && detail::hostHasAvx2Fma();
#else
  const bool sweep_blocks = false;
#endif

  // While detail::applyProfileEnabled() (benchmarks): a fence and a clock after each phase
  detail::ApplyPhaseClock profile;
  // (this path reads the halo points only in its last phase but fetches them first: no overlap)
  if (distributed && exchange.halo_points) exchange.halo_points();
  if (top >= 0) {
    // 1. leaf upsweep: x^_t = U_t^T x_t
    Kokkos::parallel_for(
        "frach2::upsweep_leaves", withScratch(team_policy(nleaves, Kokkos::AUTO)),
        KOKKOS_LAMBDA(const member_type& team) {
          const index_type i = team.league_rank();
          const index_type t = lb + i;
          const int r = rank(t);
          const index_type o = hoff(t), b = nbeg(t);
          const int n = static_cast<int>(nend(t) - b);
          const double* Ut = U.data() + uoff(i);
          (void)kHost; (void)sweep_blocks; (void)scratch_bytes; (void)ldx; (void)ldh; (void)nv; (void)xhat; (void)Xc;
          // (nvcc: no first capture inside if constexpr)
          if constexpr (kHost) {
            if (sweep_blocks && team.team_size() == 1) {  // U_t is n x r row-major: U_t^T is its transpose, read in place
              double* XT = static_cast<double*>(team.team_shmem().get_shmem(scratch_bytes));
              for (int v = 0; v < nv; ++v)
                for (int k = 0; k < r; ++k) xhat(o + k, v) = 0.0;
              detail::addBlockProduct<kHost>(team, Ut, true, r, n, &Xc(b, 0), ldx, nv, &xhat(o, 0), ldh, XT, nullptr);
              return;
            }
          }
          // A thread per coefficient k sums in a register and writes x^_t(k) once (it was a
          // read-modify-write of x^ per point); the threads of a team read each row of U_t
          // (row-major) coalesced.  Same order of the sums as before: the same numbers.
          for (int v = 0; v < nv; ++v)
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, r), [&](const int k) {
              double acc = 0.0;
              for (int p = 0; p < n; ++p) acc += Ut[static_cast<index_type>(p) * r + k] * Xc(b + p, v);
              xhat(o + k, v) = acc;
            });
        });
    profile.phase(detail::ApplyPhase::UpsweepLeaves);
    // 2. transfer upsweep: x^_t = sum_c E_c^T x^_c (a part: its subtrees, the exchange, the shared levels)
    bool exchanged = !distributed;
    auto exchangeOnce = [&]() {
      if (exchanged) return;
      if (!exchange.receive)
        throw std::logic_error("frach2::H2Matrix: a part of a distributed matrix needs an x^ exchange");
      Kokkos::fence();
      if (exchange.post) exchange.post(xhat, nv);
      exchange.receive(xhat, nv);
      exchanged = true;
    };
    for (int l = L - 1; l >= top; --l) {
      if (l < sh.split) exchangeOnce();
      auto E = transfer_[l + 1];
      auto eoff = transfer_off_[l + 1];
      const index_type b0 = sh.row_begin[l], bc = sh.transfer_begin[l + 1];
      Kokkos::parallel_for(
          "frach2::upsweep_transfer", withScratch(team_policy(sh.numRows(l), Kokkos::AUTO)),
          KOKKOS_LAMBDA(const member_type& team) {
            const index_type t = b0 + team.league_rank();
            const int r = rank(t);
            const index_type o = hoff(t);
            (void)kHost; (void)sweep_blocks; (void)scratch_bytes; (void)ldh; (void)nv; (void)xhat; (void)E;
            (void)eoff; (void)bc; (void)hoff; (void)rank;  // nvcc: no first capture inside if constexpr
            if constexpr (kHost) {
              if (sweep_blocks && team.team_size() == 1) {  // E_c is r_c x r row-major: E_c^T read in place
                double* XT = static_cast<double*>(team.team_shmem().get_shmem(scratch_bytes));
                for (int v = 0; v < nv; ++v)
                  for (int j = 0; j < r; ++j) xhat(o + j, v) = 0.0;
                for (int c = 0; c < 2; ++c) {
                  const index_type ch = 2 * t + 1 + c;
                  detail::addBlockProduct<kHost>(team, E.data() + eoff(ch - bc), true, r, rank(ch),
                                                 &xhat(hoff(ch), 0), ldh, nv, &xhat(o, 0), ldh, XT, nullptr);
                }
                return;
              }
            }
            // (as in the leaf upsweep: a register sum per coefficient j, one write)
            for (int v = 0; v < nv; ++v)
              Kokkos::parallel_for(Kokkos::TeamThreadRange(team, r), [&](const int j) {
                double acc = 0.0;
                for (int c = 0; c < 2; ++c) {
                  const index_type ch = 2 * t + 1 + c;
                  const int rc = rank(ch);
                  const index_type oc = hoff(ch);
                  const double* Ec = E.data() + eoff(ch - bc);
                  for (int kc = 0; kc < rc; ++kc) acc += Ec[static_cast<index_type>(kc) * r + j] * xhat(oc + kc, v);
                }
                xhat(o + j, v) = acc;
              });
          });
    }
    profile.phase(detail::ApplyPhase::UpsweepTransfers);
    exchangeOnce();
    // 3. coupling: y^_t = sum_s S_ts x^_s, one team per block row
    for (int l = top; l <= L; ++l) {
      auto S = coupling_[l];
      auto ptr = cpl_ptr_[l];
      auto col = cpl_col_[l];
      auto off = cpl_off_[l];
      auto wslot = cpl_wslot_[l];
      const index_type b0 = sh.row_begin[l], e0 = sh.row_end[l];  // (also the paired columns)
      Kokkos::parallel_for(
          "frach2::coupling",
          withScratch(team_policy(sh.numRows(l), Kokkos::AUTO, lanes), coupling_scratch_bytes),
          KOKKOS_LAMBDA(const member_type& team) {
            const index_type i = team.league_rank();
            const index_type t = b0 + i;
            const int r = rank(t);
            const index_type o = hoff(t);
            const index_type bb0 = ptr(i), bb1 = ptr(i + 1);
            double* XT = nullptr;  // host multi-vector scratch (acquired once per team)
            double* ST = nullptr;  // host scratch for one transposed coupling block
            (void)kHost; (void)use_scratch; (void)scratch_bytes; (void)coupling_scratch_bytes; (void)xhat; (void)ldh;
            (void)W; (void)wslot; (void)ldw;  // nvcc: no first capture inside if constexpr
            if constexpr (kHost) {
              if (use_scratch) XT = static_cast<double*>(team.team_shmem().get_shmem(scratch_bytes));
              if (coupling_scratch_bytes > 0)
                ST = static_cast<double*>(team.team_shmem().get_shmem(coupling_scratch_bytes));
            }
            // Block-major: each block's rows are streamed in order (one sequential stream
            // per block, good for prefetching); every thread owns the same rows a in
            // every block, so the accumulation into y^_t needs no barrier.
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, r), [&](const int a) {
              for (int v = 0; v < nv; ++v)
                Kokkos::single(Kokkos::PerThread(team), [&]() { yhat(o + a, v) = 0.0; });
            });
            for (index_type bb = bb0; bb < bb1; ++bb) {
              const index_type s = col(bb);
              const bool paired = pairs_once && s >= b0 && s < e0;
              if (paired && s < t) continue;  // the pair (s, t) was read by row s: gathered below
              const double* Sb = S.data() + off(bb);
              const int rs = rank(s);
              if constexpr (kHost) {
                if (nv < detail::kVecBlock && team.team_size() == 1) {  // few vectors: one pass per block and vector
                  const bool pair = paired && s > t;
                  detail::blockProducts(Sb, r, rs, &xhat(hoff(s), 0), ldh, &yhat(o, 0), ldh, nv,
                                        pair ? &xhat(o, 0) : nullptr, pair ? &W(wslot(bb), 0) : nullptr, ldw);
                  continue;
                }
              }
              detail::addBlockProduct<kHost>(team, Sb, false, r, rs, &xhat(hoff(s), 0), ldh, nv, &yhat(o, 0), ldh,
                                             XT, ST);
              if (paired && s > t)  // the same block (still in cache) for row s, into its slot
                detail::setTransposedBlockProduct<kHost>(team, Sb, rs, r, &xhat(o, 0), ldh, nv, &W(wslot(bb), 0),
                                                         ldw, XT, ST);
            }
          });
      // Gather: y^_t += the slot of every pair (s, t), s < t, written by row s above
      // (rows of y^_t: hoff(t) .. hoff(t + 1)).
      if (pairs_once && cpl_wsize_[l] > 0)
        detail::gatherPairSlots<execution_space>(
            "frach2::coupling_pairs", sh.numRows(l), b0, ptr, col, wslot, hoff,
            Kokkos::subview(hoff, std::make_pair(index_type(1), static_cast<index_type>(hoff.extent(0)))), W, yhat,
            nv);
    }
    profile.phase(detail::ApplyPhase::Coupling);
    // 4. downsweep: y^_c += E_c y^_parent
    for (int l = top + 1; l <= L; ++l) {
      auto E = transfer_[l];
      auto eoff = transfer_off_[l];
      const index_type b0 = sh.row_begin[l], tb = sh.transfer_begin[l];
      Kokkos::parallel_for(
          "frach2::downsweep", withScratch(team_policy(sh.numRows(l), Kokkos::AUTO, lanes)),
          KOKKOS_LAMBDA(const member_type& team) {
            const index_type c = b0 + team.league_rank();
            const index_type p = (c - 1) / 2;
            const int rc = rank(c), rp = rank(p);
            const index_type oc = hoff(c), op = hoff(p);
            const double* Ec = E.data() + eoff(c - tb);
            (void)kHost; (void)sweep_blocks; (void)scratch_bytes; (void)ldh; (void)nv; (void)yhat;
            // (nvcc: no first capture inside if constexpr)
            if constexpr (kHost) {
              if (sweep_blocks && team.team_size() == 1) {  // y^_c += E_c y^_p, E_c: r_c x r_p row-major
                double* XT = static_cast<double*>(team.team_shmem().get_shmem(scratch_bytes));
                detail::addBlockProduct<kHost>(team, Ec, false, rc, rp, &yhat(op, 0), ldh, nv, &yhat(oc, 0), ldh, XT,
                                               nullptr);
                return;
              }
            }
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, rc), [&](const int k) {
              const double* row = Ec + static_cast<index_type>(k) * rp;
              for (int v = 0; v < nv; ++v) {
                const double part = detail::threadDot<kHost>(team, row, &yhat(op, v), rp);
                Kokkos::single(Kokkos::PerThread(team), [&]() { yhat(oc + k, v) += part; });
              }
            });
          });
    }
  }
  if (top >= 0) profile.phase(detail::ApplyPhase::Downsweep);
  // 5. leaves: z_t = U_t y^_t + sum_s D_ts x_s
  {
    auto D = dense_;
    auto dptr = dense_ptr_;
    auto dcol = dense_col_;
    auto doff = dense_off_;
    auto dwslot = dense_wslot_;
    const bool lowrank = top >= 0;
    const index_type le = sh.row_end[L];  // (lb .. le: the paired columns)
    const std::ptrdiff_t ldz = static_cast<std::ptrdiff_t>(Z.stride(1));
    Kokkos::parallel_for(
        "frach2::leaves_dense", withScratch(team_policy(nleaves, Kokkos::AUTO, leaf_lanes), dense_scratch_bytes),
        KOKKOS_LAMBDA(const member_type& team) {
          const index_type i = team.league_rank();
          const index_type t = lb + i;
          const index_type b = nbeg(t);
          const int n = static_cast<int>(nend(t) - b);
          const int r = rank(t);
          const index_type o = hoff(t);
          const double* Ut = U.data() + uoff(i);
          const index_type bb0 = dptr(i), bb1 = dptr(i + 1);
          double* XT = nullptr;  // host multi-vector scratch (acquired once per team)
          double* DT = nullptr;  // host scratch for one transposed dense block (multi-vector)
          (void)kHost; (void)use_scratch; (void)scratch_bytes; (void)dense_scratch_bytes; (void)Xc; (void)ldx;
          (void)W; (void)dwslot; (void)ldw; (void)ldz;  // nvcc: no first capture inside if constexpr
          if constexpr (kHost) {
            if (use_scratch) XT = static_cast<double*>(team.team_shmem().get_shmem(scratch_bytes));
            if (dense_scratch_bytes > 0)
              DT = static_cast<double*>(team.team_shmem().get_shmem(dense_scratch_bytes));
          }
          (void)XT;
          (void)DT;
          (void)sweep_blocks; (void)ldh; (void)nv; (void)Z; (void)lowrank; (void)yhat;  // nvcc: as above
          bool leaf_done = false;
          if constexpr (kHost) {
            if (sweep_blocks && team.team_size() == 1) {  // z_t = U_t y^_t, U_t: n x r row-major
              for (int v = 0; v < nv; ++v)
                for (int p = 0; p < n; ++p) Z(b + p, v) = 0.0;
              if (lowrank)
                detail::addBlockProduct<kHost>(team, Ut, false, n, r, &yhat(o, 0), ldh, nv, &Z(b, 0), ldz, XT, nullptr);
              leaf_done = true;
            }
          }
          if (!leaf_done) {
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, n), [&](const int p) {
              const double* row = Ut + static_cast<index_type>(p) * r;
              for (int v = 0; v < nv; ++v) {
                const double z = lowrank ? detail::threadDot<kHost>(team, row, &yhat(o, v), r) : 0.0;
                Kokkos::single(Kokkos::PerThread(team), [&]() { Z(b + p, v) = z; });
              }
            });
          }
          // Dense blocks block-major (sequential streams), each stored block read once.
          for (index_type bb = bb0; bb < bb1; ++bb) {
            const index_type s = dcol(bb);
            const bool paired = pairs_once && s >= lb && s < le;
            if (paired && s < t) continue;  // read by row s: gathered below
            const double* Db = D.data() + doff(bb);
            const int ns = static_cast<int>(nend(s) - nbeg(s));
            if constexpr (kHost) {
              if (nv < detail::kVecBlock && team.team_size() == 1) {  // few vectors: one pass per block and vector
                const bool pair = paired && s > t;
                detail::blockProducts(Db, n, ns, &Xc(nbeg(s), 0), ldx, &Z(b, 0), ldz, nv, pair ? &Xc(b, 0) : nullptr,
                                      pair ? &W(dwslot(bb), 0) : nullptr, ldw);
                continue;
              }
            }
            detail::addBlockProduct<kHost>(team, Db, false, n, ns, &Xc(nbeg(s), 0), ldx, nv, &Z(b, 0), ldz, XT, DT);
            if (paired && s > t)  // the same block (still in cache) for row s, into its slot
              detail::setTransposedBlockProduct<kHost>(team, Db, ns, n, &Xc(b, 0), ldx, nv, &W(dwslot(bb), 0),
                                                       ldw, XT, DT);
          }
        });
    // Gather: z_t += the slot of every pair (s, t), s < t, written by row s above.
    if (pairs_once && dense_wsize_ > 0)
      detail::gatherPairSlots<execution_space>("frach2::dense_pairs", nleaves, lb, dptr, dcol, dwslot, nbeg, nend,
                                               W, Z, nv);
  }
  profile.phase(detail::ApplyPhase::Leaves);
}

template <class Device>
void H2Matrix<Device>::combine(const multivector_type& Z, const multivector_type& Y,
                               double alpha, double beta, bool permute) const {
  const int nv = static_cast<int>(Y.extent(1));
  auto perm = perm_;
  const bool zero_beta = (beta == 0.0);
  const bool zero_alpha = (alpha == 0.0);
  Kokkos::parallel_for(
      "frach2::combine", Kokkos::RangePolicy<execution_space>(0, numRows()),
      KOKKOS_LAMBDA(const index_type c) {
        const index_type dst = permute ? perm(c) : c;
        for (int v = 0; v < nv; ++v) {
          const double az = zero_alpha ? 0.0 : alpha * Z(c, v);
          Y(dst, v) = zero_beta ? az : beta * Y(dst, v) + az;
        }
      });
}

template <class Device>
void H2Matrix<Device>::apply(const const_multivector_type& X, const multivector_type& Y,
                             double alpha, double beta) const {
  checkShapes(X, Y);
  const int nv = static_cast<int>(X.extent(1));
  if (nv == 0) return;
  ensureWorkspace(nv, !usesBatchedApply(nv));
  auto xc = Kokkos::subview(xc_, Kokkos::ALL(), std::make_pair(0, nv));
  auto z = Kokkos::subview(z_, Kokkos::ALL(), std::make_pair(0, nv));
  if (alpha != 0.0) {
    auto perm = perm_;
    Kokkos::parallel_for(
        "frach2::permute_in", Kokkos::RangePolicy<execution_space>(0, numRows()),
        KOKKOS_LAMBDA(const index_type c) {
          const index_type src = perm(c);
          for (int v = 0; v < nv; ++v) xc(c, v) = X(src, v);
        });
    multiplyClusterOrder(xc, z);
  }
  combine(z, Y, alpha, beta, true);
  // (no synchronisation: a failed launch is reported now, a failed execution at the next fence)
  if (isDeviceOnlyMemory<memory_space>()) checkDeviceErrors("frach2::H2Matrix::apply");
}

template <class Device>
void H2Matrix<Device>::applyClusterOrder(const const_multivector_type& X,
                                         const multivector_type& Y, double alpha,
                                         double beta) const {
  checkShapes(X, Y);
  const int nv = static_cast<int>(X.extent(1));
  if (nv == 0) return;
  ensureWorkspace(nv, !usesBatchedApply(nv));
  auto z = Kokkos::subview(z_, Kokkos::ALL(), std::make_pair(0, nv));
  if (alpha != 0.0) multiplyClusterOrder(X, z);
  combine(z, Y, alpha, beta, false);
  if (isDeviceOnlyMemory<memory_space>()) checkDeviceErrors("frach2::H2Matrix::applyClusterOrder");
}

}  // namespace frach2

#endif
