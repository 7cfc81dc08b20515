// FracH2_H2BlockKernels.hpp -- the block micro-kernels of the H^2 apply: dot products with
// independent partial sums, few- and many-vector block products (the host's run-time
// AVX2/FMA choice), the pair-slot gather of symmetric storage, small host->device helpers.
// Free functions in frach2::detail, used by FracH2_H2Apply.hpp; no H2Matrix here.
#ifndef FRACH2_H2BLOCKKERNELS_HPP
#define FRACH2_H2BLOCKKERNELS_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>
#include <chrono>
#include <cstdlib>

#include <Kokkos_Core.hpp>
#include "FracH2_BlockTree.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Stats.hpp"
#include "FracH2_Memory.hpp"

namespace frach2 {

namespace detail {

/// The phases of the Kokkos-kernel apply (multiplyClusterOrder's numbered steps).
enum class ApplyPhase { UpsweepLeaves, UpsweepTransfers, Coupling, Downsweep, Leaves, Count };
/// Seconds per phase summed over the applies since the last reset, while applyProfileEnabled()
/// (benchmarks: h2_gpu_check --profile prints them).  The fences it adds make the apply itself slower
/// (no overlap of one phase's tail with the next's launch), so timings are taken without it.
struct ApplyProfile {
  double seconds[static_cast<int>(ApplyPhase::Count)] = {};
  long applies = 0;
  static const char* name(int p) {
    static const char* n[] = {"upsweep leaves", "upsweep transfers", "coupling", "downsweep", "leaves + dense"};
    return n[p];
  }
};
/// Off; a benchmark switches it on for one pass (h2_gpu_check --profile) and off again.
inline bool& applyProfileEnabled() {
  static bool on = false;
  return on;
}
inline ApplyProfile& applyProfile() {
  static ApplyProfile p;
  return p;
}
/// One apply's clock: phase(p) fences and adds the time since the previous mark to phase p.
struct ApplyPhaseClock {
  bool on = applyProfileEnabled();
  std::chrono::steady_clock::time_point last;
  ApplyPhaseClock() {
    if (!on) return;
    Kokkos::fence();
    last = std::chrono::steady_clock::now();
    ++applyProfile().applies;
  }
  void phase(ApplyPhase p) {
    if (!on) return;
    Kokkos::fence();
    const auto now = std::chrono::steady_clock::now();
    applyProfile().seconds[static_cast<int>(p)] += std::chrono::duration<double>(now - last).count();
    last = now;
  }
};
/// Dot product with 8 independent partial sums: no long dependency chain (the compiler
/// may not reassociate a plain reduction), so the host apply is bandwidth- not
/// latency-bound.
KOKKOS_INLINE_FUNCTION double dot8(const double* a, const double* b, int n) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0, s4 = 0, s5 = 0, s6 = 0, s7 = 0;
  int j = 0;
  for (; j + 8 <= n; j += 8) {
    s0 += a[j] * b[j];
    s1 += a[j + 1] * b[j + 1];
    s2 += a[j + 2] * b[j + 2];
    s3 += a[j + 3] * b[j + 3];
    s4 += a[j + 4] * b[j + 4];
    s5 += a[j + 5] * b[j + 5];
    s6 += a[j + 6] * b[j + 6];
    s7 += a[j + 7] * b[j + 7];
  }
  for (; j < n; ++j) s0 += a[j] * b[j];
  return ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7));
}

/// Dot product of contiguous a[0..n) and b[0..n) by the calling thread of a team:
/// on host execution spaces the unrolled loop above, elsewhere a ThreadVectorRange
/// reduction over the vector lanes.  The result is valid on every lane.
template <bool HostExec, class Member>
KOKKOS_INLINE_FUNCTION double threadDot(const Member& team, const double* a, const double* b,
                                        int n) {
  if constexpr (HostExec) {
    (void)team;
    return dot8(a, b, n);
  } else {
    double r = 0.0;
    Kokkos::parallel_reduce(
        Kokkos::ThreadVectorRange(team, n), [&](const int j, double& acc) { acc += a[j] * b[j]; },
        r);
    return r;
  }
}

/// Four dot products of a[0..n) with b + q*ld (q = 0..3), two partial sums each:
/// a is loaded once for four vectors (register blocking for multi-vector applies).
KOKKOS_INLINE_FUNCTION void dot4(const double* a, const double* b, std::ptrdiff_t ld, int n,
                                 double* out) {
  const double* b0 = b;
  const double* b1 = b + ld;
  const double* b2 = b + 2 * ld;
  const double* b3 = b + 3 * ld;
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0, t0 = 0, t1 = 0, t2 = 0, t3 = 0;
  int j = 0;
  for (; j + 2 <= n; j += 2) {
    const double x = a[j], y = a[j + 1];
    s0 += x * b0[j];
    t0 += y * b0[j + 1];
    s1 += x * b1[j];
    t1 += y * b1[j + 1];
    s2 += x * b2[j];
    t2 += y * b2[j + 1];
    s3 += x * b3[j];
    t3 += y * b3[j + 1];
  }
  if (j < n) {
    s0 += a[j] * b0[j];
    s1 += a[j] * b1[j];
    s2 += a[j] * b2[j];
    s3 += a[j] * b3[j];
  }
  out[0] = s0 + t0;
  out[1] = s1 + t1;
  out[2] = s2 + t2;
  out[3] = s3 + t3;
}

/// For v < nv: add(v, dot(row[0..n), x + v*ldx)), by the calling thread of a team.
/// Host: blocks of four vectors (dot4), then dot8; device: one lane reduction per vector,
/// add() called once per thread (Kokkos::single PerThread).
template <bool HostExec, class Member, class Add>
KOKKOS_INLINE_FUNCTION void rowDots(const Member& team, const double* row, int n,
                                    const double* x, std::ptrdiff_t ldx, int nv, const Add& add) {
  if constexpr (HostExec) {
    (void)team;
    int v = 0;
    for (; v + 4 <= nv; v += 4) {
      double r4[4];
      dot4(row, x + v * ldx, ldx, n, r4);
      add(v, r4[0]);
      add(v + 1, r4[1]);
      add(v + 2, r4[2]);
      add(v + 3, r4[3]);
    }
    for (; v < nv; ++v) add(v, dot8(row, x + v * ldx, n));
  } else {
    for (int v = 0; v < nv; ++v) {
      const double* xv = x + v * ldx;
      double r = 0.0;
      Kokkos::parallel_reduce(
          Kokkos::ThreadVectorRange(team, n), [&](const int j, double& acc) { acc += row[j] * xv[j]; },
          r);
      Kokkos::single(Kokkos::PerThread(team), [&]() { add(v, r); });
    }
  }
}

/// Number of vectors handled together by the host multi-vector kernel below.
constexpr int kVecBlock = 8;

#if defined(__GNUC__) && !defined(__CUDACC__) && defined(__x86_64__)
#define FRACH2_HOST_AVX2_DISPATCH 1
/// Does the CPU running this have AVX2 and FMA (checked once; FRACH2_HOST_ISA=generic in the
/// environment says no, FRACH2_HOST_ISA=avx2 keeps AVX2 but not AVX-512, for comparisons and
/// tests)?  The library is compiled for baseline
/// x86-64 (SSE2, no FMA) so that one build runs everywhere; the many-vector product is
/// compute-bound (each loaded block element feeds 8 vectors), so it picks its ISA at run time.
/// (Inline and cached: it is asked once per block product.)
bool detectHostAvx2Fma();
inline bool hostHasAvx2Fma() {
  static const bool yes = detectHostAvx2Fma();
  return yes;
}
/// out[a + q*ldo] += sum_j M(a, j) XT[j*kVecBlock + q] for a < nr, j < nc, q < kVecBlock,
/// with M(a, j) = B[a*rs + j*cs] (rs = nc, cs = 1: the stored row-major block; rs = 1,
/// cs = nr: its transpose, the mirror of a symmetric pair, read in place): the product of
/// blockTimesVectors8 below, compiled for AVX2/FMA (FracH2_H2Matrix.cpp), four rows of M
/// at a time so that each load of XT feeds four rows (8 FMA accumulators).
/// Call only if hostHasAvx2Fma().
void blockTimesVectors8Avx2(const double* B, std::ptrdiff_t rs, std::ptrdiff_t cs, int nr, int nc,
                            const double* XT, double* out, std::ptrdiff_t ldo);
/// The same product in the ROW-MAJOR layout of the host many-vector apply
/// (FracH2_H2ApplyHost.hpp), np * kVecBlock vectors taken kVecBlock at a time:
///   OP[a*old + k*kVecBlock + q] += sum_j M(a, j) XP[j*xld + k*kVecBlock + q],  k < np,
/// so no transposition and contiguous loads and stores.
void blockTimesPanelsAvx2(const double* B, std::ptrdiff_t rs, std::ptrdiff_t cs, int nr, int nc,
                          const double* XP, std::ptrdiff_t xld, double* OP, std::ptrdiff_t old, int np);
/// Does the CPU have AVX-512F (checked once; FRACH2_HOST_ISA=avx2 or generic says no)?
bool detectHostAvx512();
inline bool hostHasAvx512() {
  static const bool yes = hostHasAvx2Fma() && detectHostAvx512();
  return yes;
}
/// blockTimesPanelsAvx2's product with 512-bit registers: four rows of M times 32 vectors
/// (four panels, 16 accumulators) at a time, then 16 and 8: faster than the 256-bit kernel
/// both in cache and streaming from memory (benchmarks/inverse.md).
/// Call only if hostHasAvx512().
void blockTimesPanelsAvx512(const double* B, std::ptrdiff_t rs, std::ptrdiff_t cs, int nr, int nc,
                            const double* XP, std::ptrdiff_t xld, double* OP, std::ptrdiff_t old, int np);
/// y[a] += sum_j M(a, j) x[j], M(a, j) = B[a*rs + j*cs]: the one-vector product of the host
/// apply (FracH2_H2ApplyHost.hpp), for the stored block (cs = 1: four dot products at a time)
/// and its transpose read in place (rs = 1: axpys into 16 outputs held in registers).  A
/// one-vector apply is bandwidth-bound on blocks streamed from memory; this keeps it so for
/// blocks in cache too.  Call only if hostHasAvx2Fma().
void blockTimesVectorAvx2(const double* B, std::ptrdiff_t rs, std::ptrdiff_t cs, int nr, int nc, const double* x,
                          double* y);
#endif
/// blockTimesVectorAvx2's product in plain loops (any CPU; the reference in tests).
inline void blockTimesVectorGeneric(const double* B, std::ptrdiff_t rs, std::ptrdiff_t cs, int nr, int nc,
                                    const double* x, double* y) {
  for (int a = 0; a < nr; ++a) {
    double s = 0.0;
    for (int j = 0; j < nc; ++j) s += B[a * rs + j * cs] * x[j];
    y[a] += s;
  }
}

/// Host multi-vector block product, columns [v0, v0 + kVecBlock):
///   out(a, v) += sum_j B[a*nc + j] * x[j + v*ldx]      for a < nr,
/// where out(a, v) is `add(a, v, value)`.  x is first transposed into the team scratch
/// XT (nc x kVecBlock, vectors contiguous), so the inner loop is an axpy over the
/// kVecBlock vectors (vectorisable, one broadcast of B per kVecBlock multiply-adds)
/// instead of kVecBlock separate dot products.  Any team size (barriers around XT).
template <class Member, class Add>
KOKKOS_INLINE_FUNCTION void blockTimesVectors8(const Member& team, const double* B, int nr, int nc,
                                               const double* x, std::ptrdiff_t ldx, int v0,
                                               double* XT, const Add& add) {
  team.team_barrier();
  Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nc), [&](const int j) {
    for (int q = 0; q < kVecBlock; ++q) XT[j * kVecBlock + q] = x[j + (v0 + q) * ldx];
  });
  team.team_barrier();
  Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nr), [&](const int a) {
    double acc[kVecBlock];
    const double* row = B + static_cast<std::ptrdiff_t>(a) * nc;
#if defined(__GNUC__) && !defined(__CUDACC__) && !defined(__clang__)
    // GCC vector extension (host compilers only): without it GCC vectorises the j loop
    // (with in-order scalar adds) instead of the 8 independent vector lanes.
    typedef double v2d __attribute__((vector_size(16)));
    v2d c0 = {0, 0}, c1 = {0, 0}, c2 = {0, 0}, c3 = {0, 0};
    for (int j = 0; j < nc; ++j) {
      const v2d b = {row[j], row[j]};
      v2d x0, x1, x2, x3;
      __builtin_memcpy(&x0, XT + j * kVecBlock, 16);
      __builtin_memcpy(&x1, XT + j * kVecBlock + 2, 16);
      __builtin_memcpy(&x2, XT + j * kVecBlock + 4, 16);
      __builtin_memcpy(&x3, XT + j * kVecBlock + 6, 16);
      c0 += b * x0;
      c1 += b * x1;
      c2 += b * x2;
      c3 += b * x3;
    }
    for (int q = 0; q < 2; ++q) {
      acc[q] = c0[q];
      acc[q + 2] = c1[q];
      acc[q + 4] = c2[q];
      acc[q + 6] = c3[q];
    }
#else
    for (int q = 0; q < kVecBlock; ++q) acc[q] = 0.0;
    for (int j = 0; j < nc; ++j) {
      const double b = row[j];
      const double* xt = XT + j * kVecBlock;
      for (int q = 0; q < kVecBlock; ++q) acc[q] += b * xt[q];
    }
#endif
    for (int q = 0; q < kVecBlock; ++q) add(a, v0 + q, acc[q]);
  });
}

/// Device: out[a + v*ldo] (+)= sum_j Mp[j*nr + a] x[j + v*ldx] for a < nr, v < nv: the
/// transposed product of the nc x nr row-major block at Mp, one (thread, lane) of the team
/// per output row a (TeamVectorRange), so that consecutive lanes read consecutive entries
/// of every block row j whatever the vector length; no reduction, no atomics.  Add false
/// overwrites out (a pair slot).
template <bool Add, class Member>
KOKKOS_INLINE_FUNCTION void transposedBlockProductLanes(const Member& team, const double* Mp, int nr, int nc,
                                                        const double* x, std::ptrdiff_t ldx, int nv, double* out,
                                                        std::ptrdiff_t ldo) {
  Kokkos::parallel_for(Kokkos::TeamVectorRange(team, nr), [&](const int a) {
    for (int v = 0; v < nv; ++v) {
      const double* xv = x + v * ldx;
      double acc = 0.0;
      for (int j = 0; j < nc; ++j) acc += Mp[static_cast<std::ptrdiff_t>(j) * nr + a] * xv[j];
      if (Add)
        out[a + v * ldo] += acc;
      else
        out[a + v * ldo] = acc;
    }
  });
}

/// out[a + v*ldo] += sum_j M(a, j) x[j + v*ldx] for a < nr, v < nv: the product of one
/// stored block with nv vectors, by a whole team, no atomics.  M is the nr x nc row-major
/// block at Mp, or (transposed) the TRANSPOSE of the nc x nr row-major block at Mp -- the
/// mirror of a symmetric pair stored once.  XT: host scratch of nc x kVecBlock (or null),
/// MT: host scratch of nr x nc for a transposed block (or null).
template <bool HostExec, class Member>
KOKKOS_INLINE_FUNCTION void addBlockProduct(const Member& team, const double* Mp, bool transposed, int nr,
                                            int nc, const double* x, std::ptrdiff_t ldx, int nv, double* out,
                                            std::ptrdiff_t ldo, double* XT, double* MT) {
  using idx = std::ptrdiff_t;
#if defined(FRACH2_HOST_AVX2_DISPATCH)
  if constexpr (HostExec) {
    if (XT != nullptr && nv >= kVecBlock && team.team_size() == 1 && hostHasAvx2Fma()) {
      // Blocks of kVecBlock vectors by the AVX2/FMA kernel (a transposed block read in
      // place, no scratch transpose); the nv % kVecBlock left over by the paths below.
      int v0 = 0;
      for (; v0 + kVecBlock <= nv; v0 += kVecBlock) {
        const double* xv = x + v0 * ldx;
        for (int j = 0; j < nc; ++j)
          for (int q = 0; q < kVecBlock; ++q) XT[j * kVecBlock + q] = xv[j + q * ldx];
        blockTimesVectors8Avx2(Mp, transposed ? 1 : nc, transposed ? nr : 1, nr, nc, XT, out + v0 * ldo, ldo);
      }
      if (v0 == nv) return;
      x += v0 * ldx;
      out += v0 * ldo;
      nv -= v0;
    }
  }
#endif
  if (transposed) {
    if constexpr (HostExec) {
      if (MT != nullptr && XT != nullptr && nv >= kVecBlock) {
        // Many vectors: transpose the block into scratch (from cache; cheap next to nv
        // products) and take the register-blocked direct path below.
        team.team_barrier();
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nr), [&](const int a) {
          for (int j = 0; j < nc; ++j) MT[static_cast<idx>(a) * nc + j] = Mp[static_cast<idx>(j) * nr + a];
        });
        team.team_barrier();
        Mp = MT;
        transposed = false;
      } else {
        // Few vectors: column sums of the stored block in register blocks of 8 output
        // rows (one contiguous 8-wide load per row of the block and 8 accumulators; no
        // stores until the end), one thread per vector.
        team.team_barrier();
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nv), [&](const int v) {
          double* z = out + v * ldo;
          const double* xv = x + v * ldx;
          int a0 = 0;
          for (; a0 + 8 <= nr; a0 += 8) {
            double c0 = 0, c1 = 0, c2 = 0, c3 = 0, c4 = 0, c5 = 0, c6 = 0, c7 = 0;
            const double* col = Mp + a0;
            for (int j = 0; j < nc; ++j) {
              const double xj = xv[j];
              const double* m = col + static_cast<idx>(j) * nr;
              c0 += m[0] * xj;
              c1 += m[1] * xj;
              c2 += m[2] * xj;
              c3 += m[3] * xj;
              c4 += m[4] * xj;
              c5 += m[5] * xj;
              c6 += m[6] * xj;
              c7 += m[7] * xj;
            }
            z[a0] += c0;
            z[a0 + 1] += c1;
            z[a0 + 2] += c2;
            z[a0 + 3] += c3;
            z[a0 + 4] += c4;
            z[a0 + 5] += c5;
            z[a0 + 6] += c6;
            z[a0 + 7] += c7;
          }
          for (int a = a0; a < nr; ++a) {
            double c = 0;
            for (int j = 0; j < nc; ++j) c += Mp[static_cast<idx>(j) * nr + a] * xv[j];
            z[a] += c;
          }
        });
        team.team_barrier();
        return;
      }
    } else {
      transposedBlockProductLanes<true>(team, Mp, nr, nc, x, ldx, nv, out, ldo);
      return;
    }
  }
  (void)MT;
  int v0 = 0;
  if constexpr (HostExec) {
    if (XT != nullptr)
      for (; v0 + kVecBlock <= nv; v0 += kVecBlock)
        blockTimesVectors8(team, Mp, nr, nc, x, ldx, v0, XT,
                           [&](const int a, const int v, const double val) { out[a + v * ldo] += val; });
  }
  if (v0 < nv) {
    Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nr), [&](const int a) {
      const double* row = Mp + static_cast<idx>(a) * nc;
      rowDots<HostExec>(team, row, nc, x + v0 * ldx, ldx, nv - v0,
                        [&](const int v, const double val) { out[a + (v0 + v) * ldo] += val; });
    });
  }
}

#if defined(__GNUC__) && !defined(__CUDACC__)
#define FRACH2_HOST_VECTOR_EXTENSIONS 1  // GCC/Clang vector types in the host kernels below
#endif

/// Software prefetch distance of the host block kernel: 8 KB ahead of the stream (the
/// best distance of a micro-benchmark sweep, benchmarks/h2.md).
constexpr int kPrefetchDoubles = 1024;

/// Host, one vector, one pass over a stored block (M: nr x nc, row-major, at Mp):
///   y[a] += sum_j M(a, j) xc[j]        (a < nr: the direct product)
/// and, if WithTranspose (the stored block of a symmetric pair (t, s): row s needs M^T),
///   w[j]  = sum_a M(a, j) xr[a]        (j < nc: the transposed product, overwritten).
/// Why: the two-pass form (direct dots, then column sums of the same block from cache) was
/// latency-bound, well below the memory stream (benchmarks/h2.md); here every loaded element
/// of M feeds both products, four rows at a time (w loaded and stored once per four rows, four
/// vector accumulators for the direct product), and the stream is prefetched ahead.
template <bool WithTranspose>
KOKKOS_INLINE_FUNCTION void blockProduct1(const double* Mp, int nr, int nc, const double* xc, double* y,
                                          const double* xr = nullptr, double* w = nullptr) {
  using idx = std::ptrdiff_t;
  if constexpr (WithTranspose)
    for (int j = 0; j < nc; ++j) w[j] = 0.0;
  int a = 0;
#if defined(FRACH2_HOST_VECTOR_EXTENSIONS)
#if defined(__AVX__)
  constexpr int VW = 4;
#else
  constexpr int VW = 2;
#endif
  typedef double vd __attribute__((vector_size(8 * VW)));
  const int ncv = nc - nc % VW;
  auto load = [](const double* p) {
    vd v;
    __builtin_memcpy(&v, p, sizeof(vd));
    return v;
  };
  auto splat = [](const double x) {
    vd v;
    for (int q = 0; q < VW; ++q) v[q] = x;
    return v;
  };
  auto hsum = [](const vd& v) {
    double r = 0;
    for (int q = 0; q < VW; ++q) r += v[q];
    return r;
  };
  for (; a + 4 <= nr; a += 4) {
    const double* m0 = Mp + static_cast<idx>(a) * nc;
    const double* m1 = m0 + nc;
    const double* m2 = m1 + nc;
    const double* m3 = m2 + nc;
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    if constexpr (WithTranspose) {
      s0 = xr[a];
      s1 = xr[a + 1];
      s2 = xr[a + 2];
      s3 = xr[a + 3];
    }
    const vd b0 = splat(s0), b1 = splat(s1), b2 = splat(s2), b3 = splat(s3);
    vd c0 = splat(0.0), c1 = c0, c2 = c0, c3 = c0;
    int j = 0;
    // Software prefetch of the stream kPrefetchDoubles ahead of these four rows (one
    // request per 64-byte line: an iteration reads 4*VW doubles): the hardware prefetcher
    // alone leaves the single-core product at ~40 % of the streaming bandwidth.
    const double* pf = m0 + kPrefetchDoubles;
    for (; j < ncv; j += VW) {
      for (int q = 0; q < 4 * VW; q += 8) __builtin_prefetch(pf + 4 * j + q);  // every 64-byte line
      const vd x = load(xc + j);
      const vd r0 = load(m0 + j), r1 = load(m1 + j), r2 = load(m2 + j), r3 = load(m3 + j);
      c0 += r0 * x;
      c1 += r1 * x;
      c2 += r2 * x;
      c3 += r3 * x;
      if constexpr (WithTranspose) {
        vd wv = load(w + j);
        wv += (r0 * b0 + r1 * b1) + (r2 * b2 + r3 * b3);
        __builtin_memcpy(w + j, &wv, sizeof(vd));
      }
    }
    double d0 = hsum(c0), d1 = hsum(c1), d2 = hsum(c2), d3 = hsum(c3);
    for (; j < nc; ++j) {
      const double x = xc[j];
      d0 += m0[j] * x;
      d1 += m1[j] * x;
      d2 += m2[j] * x;
      d3 += m3[j] * x;
      if constexpr (WithTranspose) w[j] += (m0[j] * s0 + m1[j] * s1) + (m2[j] * s2 + m3[j] * s3);
    }
    y[a] += d0;
    y[a + 1] += d1;
    y[a + 2] += d2;
    y[a + 3] += d3;
  }
#endif
  for (; a < nr; ++a) {
    const double* m = Mp + static_cast<idx>(a) * nc;
    if constexpr (WithTranspose) {
      const double s = xr[a];
      for (int j = 0; j < nc; ++j) w[j] += m[j] * s;
    }
    y[a] += dot8(m, xc, nc);
  }
}

/// Host, nv < kVecBlock vectors, team of one thread: blockProduct1 for each vector (the
/// block stays in cache after the first).  xr == nullptr: the direct product only; else
/// also the transposed product into the slot w (column strides ldx, ldy, ldw).
KOKKOS_INLINE_FUNCTION void blockProducts(const double* Mp, int nr, int nc, const double* xc, std::ptrdiff_t ldx,
                                          double* y, std::ptrdiff_t ldy, int nv, const double* xr = nullptr,
                                          double* w = nullptr, std::ptrdiff_t ldw = 0) {
  for (int v = 0; v < nv; ++v) {
    if (xr != nullptr)
      blockProduct1<true>(Mp, nr, nc, xc + v * ldx, y + v * ldy, xr + v * ldx, w + v * ldw);
    else
      blockProduct1<false>(Mp, nr, nc, xc + v * ldx, y + v * ldy);
  }
}

/// out = M^T x (overwritten, not added): the product one row team writes into a pair
/// slot for the other row of a symmetric pair (see addBlockProduct, transposed).
template <bool HostExec, class Member>
KOKKOS_INLINE_FUNCTION void setTransposedBlockProduct(const Member& team, const double* Mp, int nr, int nc,
                                                      const double* x, std::ptrdiff_t ldx, int nv, double* out,
                                                      std::ptrdiff_t ldo, double* XT, double* MT) {
  if constexpr (!HostExec) {
    // (one pass that overwrites: zeroing by threads and adding by (thread, lane) would map the
    // rows differently and race)
    (void)XT;
    (void)MT;
    transposedBlockProductLanes<false>(team, Mp, nr, nc, x, ldx, nv, out, ldo);
  } else {
    Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nr), [&](const int a) {
      for (int v = 0; v < nv; ++v) Kokkos::single(Kokkos::PerThread(team), [&]() { out[a + v * ldo] = 0.0; });
    });
    addBlockProduct<HostExec>(team, Mp, true, nr, nc, x, ldx, nv, out, ldo, XT, MT);
  }
}

/// Gather phase of the single-read apply: for every entry (t, s), s < t, of a block-row
/// CSR over rows row0, row0 + 1, ... (nrows of them), out(begin(t) + a, v) += W(wslot(b) + a, v)
/// for a < end(t) - begin(t).  One team per row: no atomics.
template <class ExecSpace, class Offsets, class Begin, class End, class MV>
void gatherPairSlots(const char* label, std::int64_t nrows, std::int64_t row0, const Offsets& ptr,
                     const Offsets& col, const Offsets& wslot, const Begin& begin, const End& end, const MV& W,
                     const MV& out, int nv) {
  using policy = Kokkos::TeamPolicy<ExecSpace>;
  Kokkos::parallel_for(
      label, policy(nrows, Kokkos::AUTO), KOKKOS_LAMBDA(const typename policy::member_type& team) {
        const std::int64_t i = team.league_rank();
        const std::int64_t t = row0 + i;
        const std::int64_t o = begin(t);
        const int n = static_cast<int>(end(t) - o);
        for (std::int64_t bb = ptr(i); bb < ptr(i + 1); ++bb) {
          if (col(bb) >= t || col(bb) < row0) continue;  // (below row0: another part's row, not paired)
          const std::int64_t ws = wslot(bb);
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, n), [&](const int a) {
            for (int v = 0; v < nv; ++v)
              Kokkos::single(Kokkos::PerThread(team), [&]() { out(o + a, v) += W(ws + a, v); });
          });
        }
      });
}

template <class MemSpace>
Kokkos::View<std::int64_t*, MemSpace> toDevice(const std::vector<std::int64_t>& v,
                                               const std::string& label) {
  Kokkos::View<std::int64_t*, MemSpace> d(Kokkos::view_alloc(label, Kokkos::WithoutInitializing),
                                          v.size());
  Kokkos::View<const std::int64_t*, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>>
      h(v.data(), v.size());
  Kokkos::deep_copy(d, h);
  return d;
}
}  // namespace detail

}  // namespace frach2

#endif
