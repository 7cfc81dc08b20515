// FracH2_BuildCompressedH2.hpp -- the production build, interpolate and compress in one:
// buildCompressedH2Matrix (what frach2 calls) and buildCompressedH2MatrixPart (a part of the
// same matrix on each MPI rank).
//
// buildCompressedH2Matrix never holds the uncompressed couplings: it generates the Chebyshev
// grids, leaf bases and transfers, and regenerates the coupling blocks S_ts from the kernel
// (KernelBlockSource, a working buffer of CompressionParams::chunk_bytes at a time) twice: once
// for the block-row weights, once for the projection onto the truncated bases.  For a kernel of
// x - y on congruent subtrees (a grid) it evaluates, and in the weights transforms, one coupling
// block per class of translates (CongruentBlocks): on a uniform grid a level's thousands of
// blocks are a few hundred classes.  The four stages are CompressCore's (FracH2_CompressCore.hpp),
// the refinement passes compress(A)'s (FracH2_CompressRefinement.hpp), the measured error
// FracH2_H2ErrorMeasurement.hpp's.
#ifndef FRACH2_BUILD_COMPRESSED_H2_HPP
#define FRACH2_BUILD_COMPRESSED_H2_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <memory>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <Kokkos_Core.hpp>

#include "FracH2_BlockTree.hpp"
#include "FracH2_Chebyshev.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_CompressCore.hpp"
#include "FracH2_CompressDistributed.hpp"
#include "FracH2_CompressOrthogonalize.hpp"
#include "FracH2_CompressProjection.hpp"
#include "FracH2_CompressRefinement.hpp"
#include "FracH2_CompressTruncation.hpp"
#include "FracH2_CompressWeights.hpp"
#include "FracH2_CompressWorkspace.hpp"
#include "FracH2_CompressionParams.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2ErrorMeasurement.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_PartExchange.hpp"
#include "FracH2_TreePartition.hpp"

namespace frach2 {
namespace detail {
/// Tensor Lagrange basis at reference point xi: out[q] = prod_k L_{q_k}(xi_k), q < m^d,
/// from the d x m one-dimensional values (m <= 64; larger m falls back to the product form).
KOKKOS_INLINE_FUNCTION void tensorLagrangeAll(const double* xi, int d, int m, const double* nodes,
                                              const double* weights, double* out) {
  const int r = d == 1 ? m : (d == 2 ? m * m : m * m * m);
  if (m > 64) {
    for (int q = 0; q < r; ++q) out[q] = cheb::tensorLagrange(q, xi, d, m, nodes, weights);
    return;
  }
  double Lv[3][64];
  for (int k = 0; k < d; ++k)
    for (int j = 0; j < m; ++j) Lv[k][j] = cheb::lagrange(j, xi[k], m, nodes, weights);
  if (d == 1) {
    for (int q = 0; q < m; ++q) out[q] = Lv[0][q];
  } else if (d == 2) {
    for (int j1 = 0; j1 < m; ++j1)
      for (int j0 = 0; j0 < m; ++j0) out[j0 + m * j1] = Lv[0][j0] * Lv[1][j1];
  } else {
    for (int j2 = 0; j2 < m; ++j2)
      for (int j1 = 0; j1 < m; ++j1)
        for (int j0 = 0; j0 < m; ++j0) out[j0 + m * (j1 + m * j2)] = Lv[0][j0] * Lv[1][j1] * Lv[2][j2];
  }
}

/// Kernel-generated raw coupling blocks S_ts = k(grid_t, grid_s) on Device, copied to host.
template <class Device, class Kernel>
struct KernelBlockSource {
  using exec = typename Device::execution_space;
  using mem = typename Device::memory_space;
  using member_type = typename Kokkos::TeamPolicy<exec>::member_type;
  Kernel kernel;
  int d = 0;
  Kokkos::View<double*, mem> grids;               // Chebyshev grids of all nodes
  Kokkos::View<std::int64_t*, mem> goff;          // grid offset (points) per node
  Kokkos::View<int*, mem> rank;                   // r0 per node
  std::vector<int> rank_host;
  Kokkos::View<double*, mem> buf;
  /// The raw blocks of reqs into buf (Device memory) at their .off; returns the entries used.
  i64 evaluate(const std::vector<BlockReq>& reqs) {
    const i64 nq = static_cast<i64>(reqs.size());
    if (nq == 0) return 0;
    std::vector<i64> rows(nq), cols(nq), offs(nq);
    for (i64 q = 0; q < nq; ++q) {
      rows[q] = reqs[q].row;
      cols[q] = reqs[q].col;
      offs[q] = reqs[q].off;
    }
    auto rv = toDevice<mem>(rows, "frach2::compress::req_row");
    auto cv = toDevice<mem>(cols, "frach2::compress::req_col");
    auto ov = toDevice<mem>(offs, "frach2::compress::req_off");
    // Buffer: offsets increase, the last block ends the buffer.
    const i64 last = nq - 1;
    const i64 need = reqs[last].off + i64(rank_host[reqs[last].row]) * rank_host[reqs[last].col];
    if (static_cast<i64>(buf.extent(0)) < need) {
      const i64 cap = std::max<i64>(need, static_cast<i64>(1.25 * double(buf.extent(0))));
      buf = Kokkos::View<double*, mem>();
      buf = Kokkos::View<double*, mem>(Kokkos::view_alloc("frach2::compress::blocks", Kokkos::WithoutInitializing), cap);
      if (std::is_same<mem, Kokkos::HostSpace>::value) adviseHugePages(buf.data(), buf.extent(0) * sizeof(double));
    }
    auto b = buf;
    auto g = grids;
    auto go = goff;
    auto rk = rank;
    auto kr = kernel;
    const int dd = d;
    Kokkos::parallel_for(
        "frach2::compress::gen_couplings", Kokkos::TeamPolicy<exec>(nq, Kokkos::AUTO),
        KOKKOS_LAMBDA(const member_type& team) {
          const i64 q = team.league_rank();
          const i64 t = rv(q), s = cv(q);
          const int rt = rk(t), rs = rk(s);
          const i64 ot = go(t), os = go(s);
          double* B = b.data() + ov(q);
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, rt), [&](const int a) {
            const double* xa = &g((ot + a) * dd);
            double* row = B + static_cast<i64>(a) * rs;
            for (int j = 0; j < rs; ++j) row[j] = kr(xa, &g((os + j) * dd));
          });
        });
    Kokkos::fence();
    if (isDeviceOnlyMemory<mem>()) checkDeviceErrors("frach2::buildCompressedH2Matrix (the coupling blocks' kernel)");
    return need;
  }
  /// The raw blocks of reqs, copied to the host at out + .off.
  void operator()(int /*l*/, const std::vector<BlockReq>& reqs, double* out) {
    const i64 need = evaluate(reqs);
    if (need == 0) return;
    Kokkos::View<double*, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>> hout(out, need);
    Kokkos::deep_copy(hout, Kokkos::subview(buf, std::make_pair(i64(0), need)));
  }
};

}  // namespace detail
namespace detail {
/// buildCompressedH2Matrix (ex == nullptr or one part) and buildCompressedH2MatrixPart.
template <class Device, class Kernel>
H2Matrix<Device> buildCompressed(const double* coords, std::int64_t n, int dim, const Kernel& kernel,
                                 const H2Params& hp, const CompressionParams& cp, CompressionStats* stats,
                                 PartExchange* ex, TreePartition* partition_out,
                                 PartitionRule rule = PartitionRule::Balanced) {
  using exec = typename Device::execution_space;
  using mem = typename Device::memory_space;
  using team_policy = Kokkos::TeamPolicy<exec>;
  using member_type = typename team_policy::member_type;
  checkCompressionTolerance(cp.eps);
  checkKappa(cp.kappa);
  checkRefinementPasses(cp.max_refinement_passes);
  checkChebPoints(hp.cheb_points);
  if (!(cp.device_work_bytes > 0) || !std::isfinite(cp.device_work_bytes)) {
    std::ostringstream os;
    os << "frach2::buildCompressedH2Matrix: CompressionParams::device_work_bytes = " << cp.device_work_bytes
       << ", expected a finite number > 0";
    throw std::invalid_argument(os.str());
  }
  if (!(hp.eta > 0.0) || !std::isfinite(hp.eta)) {
    std::ostringstream os;
    os << "frach2::buildCompressedH2Matrix: \"Eta\" = " << hp.eta << ", expected a finite number > 0";
    throw std::invalid_argument(os.str());
  }
  if (kernel.dim() != dim) {
    std::ostringstream os;
    os << "frach2::buildCompressedH2Matrix: kernel dimension " << kernel.dim()
       << " does not match the points' dimension, expected " << dim;
    throw std::invalid_argument(os.str());
  }
  constexpr bool symmetric = kernel_is_symmetric<Kernel>::value;
  CompressionStats st;
  st.eps = cp.eps;
  double t0 = compressClock();
  ClusterTreeParams tp;
  tp.leaf_size = hp.leaf_size;
  BlockTreeParams bp;
  bp.eta = hp.eta;
  bp.admissibility = hp.admissibility;
  bp.min_gap = hp.min_gap;
  auto tree = std::make_shared<const ClusterTree>(coords, n, dim, tp);
  auto blocks = std::make_shared<const BlockTree>(*tree, bp);
  const ClusterTree& T = *tree;
  const BlockTree& B = *blocks;
  // A part of a distributed matrix: the tree split into ex->parts() parts of whole subtrees
  // (every part computes the same split: the same points, the same tree).
  const bool part = ex != nullptr && ex->parts() > 1;
  TreePartition partition;
  if (part) partition = partitionTree(T, B, ex->parts(), rule);
  const TreeShare share = part ? shareOf(T, partition, ex->part()) : wholeTreeShare(T);
  const double part_fraction = part ? double(partition.numPoints(ex->part())) / double(T.numPoints()) : 1.0;
  // CompressionParams::linear_algebra (the whole matrix only: a part stays on the host threads)
  const bool device_la = !part && (cp.linear_algebra == CompressionParams::LinearAlgebra::Device ||
                                   (cp.linear_algebra == CompressionParams::LinearAlgebra::Auto &&
                                    isDeviceOnlyMemory<mem>()));
  st.t_tree = compressClock() - t0;
  traceMemory("trees");
  const int m = hp.cheb_points;
  const double rd = std::pow(double(m), dim);
  if (rd > 4096) {
    std::ostringstream os;
    os << "frach2::buildCompressedH2Matrix: \"Chebyshev points per dimension\" m = " << m << " gives rank " << rd
       << " (> 4096), expected a smaller m";
    throw std::invalid_argument(os.str());
  }
  const int r = static_cast<int>(rd);
  const i64 nn = T.numNodes();
  const int L = T.leafLevel();
  // Interpolation ranks: r, or |t| for a point node (|t| <= r: its own points are its grid;
  // FracH2_H2Build.hpp, POINT NODES).
  const std::vector<int> ranks0 = interpolationRanks(T, m);
  // The dense layout (congruent blocks shared where the kernel allows it); a part's: its rows'.
  const std::vector<i64> whole_dense_layout = denseLayoutFor(kernel, T, B, hp.share_congruent_dense);
  PartDenseLayout part_dense;
  if (part) part_dense = partDenseLayout(T, B, share, whole_dense_layout, symmetric);
  const std::vector<i64>& dense_layout = part ? part_dense.offsets : whole_dense_layout;
  // Interpolation bases depend on the geometry alone: congruent subtrees are orthogonalised
  // once (any kernel).  owned: the fraction of nodes that keep their own Q, R and E'.
  std::vector<i64> congruent = congruentNodes(T);
  if (!cp.share_congruent_bases) std::iota(congruent.begin(), congruent.end(), i64(0));
  double owned = 0;
  for (i64 t = 0; t < nn; ++t) owned += congruent[t] == t ? 1.0 : 0.0;
  owned /= std::max<double>(1.0, static_cast<double>(nn));
  // Memory: estimate of the uncompressed matrix ("before") and of this construction's peak.
  {
    auto est = estimateH2Memory(T, B, std::vector<double>(ranks0.begin(), ranks0.end()), symmetric);
    est.dense = 8.0 * static_cast<double>(dense_layout.back());
    st.before.dense_bytes = static_cast<i64>(est.dense);
    st.before.basis_bytes = static_cast<i64>(est.basis);
    st.before.transfer_bytes = static_cast<i64>(est.transfer);
    st.before.coupling_bytes = static_cast<i64>(est.coupling);
    st.before.index_bytes = static_cast<i64>(est.index);
    st.before_estimated = true;
    // Peak: during the truncation dense + Z (cut by z_drop: a fraction of the transfers on
    // grids, <= 1 x) + G + R, E' (each <= the transfers, times the fraction of nodes that own
    // theirs) + bases + block buffers; at the end dense twice (temporary and output) + the
    // compressed low-rank part (<= the bases).  The estimate against measured peaks:
    // benchmarks/NOTES.md and benchmarks/paper/README.md.
    // (Gram weights: G_t's triangle, r1_t (r1_t + 1) / 2 per node, <= 0.5 x the transfers, uncut)
    const double lowrank = ((cp.gramWeights() ? 0.9 : 0.8) + 2.0 * owned) * est.transfer + (1.0 + owned) * est.basis;
    const double peak = std::max(est.dense + lowrank + 3.0 * cp.chunk_bytes, 2.0 * est.dense + est.basis) +
                        est.workspace;
    // (a part: its share of the low-rank part, its own dense layout)
    const double dense_here = 8.0 * static_cast<double>(dense_layout.back());
    const double peak_here =
        part ? std::max(dense_here + part_fraction * lowrank + 3.0 * cp.chunk_bytes, 2.0 * dense_here + part_fraction * est.basis) +
                   part_fraction * est.workspace
             : peak;
    std::ostringstream what;
    what << "frach2::buildCompressedH2Matrix" << (part ? " (this part: dense " : " (dense ") << formatBytes(dense_here)
         << " twice while the output is assembled, bases/transfers/weights " << formatBytes(part_fraction * lowrank)
         << ")";
    std::string failure;
    try {
      requireHostMemory(peak_here, what.str(), "expected fewer points or a smaller \"Chebyshev points per dimension\"",
                        1.0, true);
      if (isDeviceOnlyMemory<typename Device::memory_space>()) {
        // On the GPU: the dense blocks twice at the end (the interpolation's and the output's),
        // the output's low-rank part (<= the interpolation's bases and transfers), the blocks'
        // buffer and the Chebyshev grids; the weights and the truncation stay on the host.
        double device_peak = 2.0 * dense_here + part_fraction * (est.basis + est.transfer + est.workspace) +
                             cp.chunk_bytes;
        // (device_la: during the projection also the projectors H (<= the transfers) and the work;
        // with Gram weights, during the weights the pool (<= 0.5 x the transfers), E' (<= the
        // transfers' owned fraction), the class products (in the chunk) and the work)
        if (device_la) {
          device_peak += est.transfer + cp.device_work_bytes;
          if (cp.gramWeights())
            device_peak = std::max(device_peak, dense_here + (0.5 + owned) * est.transfer + est.workspace +
                                                    2.0 * cp.chunk_bytes + cp.device_work_bytes);
        }
        requireDeviceMemory(device_peak, what.str(),
                            "expected fewer points or a smaller \"Chebyshev points per dimension\"", true);
      }
    } catch (const std::exception& e) {
      if (!part) throw;
      failure = e.what();
    }
    if (part && ex->anyFailed(!failure.empty()))  // every part throws, none waits for the others
      throw std::runtime_error(failure.empty() ? "frach2::buildCompressedH2MatrixPart: another part is out of memory"
                                               : failure);
  }
  traceMemory("layouts and estimate");
  CompressCore core;
  core.configure(cp, st);
  core.device_la = device_la;
  st.device_linear_algebra = device_la;
  core.init(T, B, symmetric, ranks0);
  // (a part: the coupling blocks' classes by every part's own node classes, computed before
  // congruent becomes this part's)
  std::vector<i64> part_block_classes;
  if (part) {
    core.setPartition(partition, ex->part(), ex);
    part_block_classes = core.blockCongruence(congruent);
    congruent = core.localCongruence(congruent);
  }
  const int top = core.top;

  // ---- Chebyshev grids, leaf bases, transfers (generated on Device).
  t0 = compressClock();
  const auto geometry = uploadInterpolationGeometry<mem>(T, m);
  // (plain Views for the kernels' captures)
  const auto nodes = geometry.nodes, weights = geometry.weights, lo = geometry.lo, hi = geometry.hi;
  const auto X = geometry.points;
  auto nbeg = toDevice<mem>(T.beginArray(), "frach2::node_begin");
  auto nend = toDevice<mem>(T.endArray(), "frach2::node_end");
  std::vector<i64> goff_h(nn + 1, 0);  // (a part: the grids of the nodes it stores factors of)
  for (i64 t = 0; t < nn; ++t) goff_h[t + 1] = goff_h[t] + (core.present[t] ? ranks0[t] : 0);
  auto goff = toDevice<mem>(goff_h, "frach2::grid_offset");
  Kokkos::View<int*, mem> rank0("frach2::compress::r0", nn);
  {
    auto h = Kokkos::create_mirror_view(rank0);
    for (i64 t = 0; t < nn; ++t) h(t) = ranks0[t];
    Kokkos::deep_copy(rank0, h);
  }
  Kokkos::View<double*, mem> grid(Kokkos::view_alloc("frach2::cheb_grids", Kokkos::WithoutInitializing),
                                  goff_h[nn] * dim);
  const int d = dim;
  Kokkos::parallel_for(
      "frach2::compress::grids", team_policy(nn, Kokkos::AUTO), KOKKOS_LAMBDA(const member_type& team) {
        const i64 t = team.league_rank();
        const i64 o = goff(t);
        const i64 b = nbeg(t);
        const bool pt = nend(t) - b <= r;  // a point node: its points are its grid
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, static_cast<int>(goff(t + 1) - o)), [&](const int q) {
          if (pt)
            for (int k = 0; k < d; ++k) grid((o + q) * d + k) = X((b + q) * d + k);
          else
            cheb::tensorNode(q, d, m, nodes.data(), &lo(3 * t), &hi(3 * t), &grid((o + q) * d));
        });
      });
  const i64 lb = ClusterTree::levelBegin(L), nl = T.numLeaves();
  // Leaf bases of the classes' representatives only (the others are never read).
  std::vector<i64> uoff_h(nl + 1, 0);
  for (i64 i = 0; i < nl; ++i)
    uoff_h[i + 1] = uoff_h[i] + (congruent[lb + i] == lb + i && core.isRow(lb + i) ? T.size(lb + i) * ranks0[lb + i] : 0);
  Kokkos::View<double*, mem> U;
  if (top >= 0) {
    auto uoff = toDevice<mem>(uoff_h, "frach2::compress::u_off");
    U = Kokkos::View<double*, mem>(Kokkos::view_alloc("frach2::compress::U", Kokkos::WithoutInitializing), uoff_h[nl]);
    if (std::is_same<mem, Kokkos::HostSpace>::value) adviseHugePages(U.data(), U.extent(0) * sizeof(double));
    auto Ud = U;
    Kokkos::parallel_for(
        "frach2::compress::bases", team_policy(nl, Kokkos::AUTO), KOKKOS_LAMBDA(const member_type& team) {
          const i64 i = team.league_rank();
          if (uoff(i + 1) == uoff(i)) return;  // shares a congruent leaf's basis (or empty)
          const i64 t = lb + i;
          const i64 b = nbeg(t);
          const int np = static_cast<int>(nend(t) - b);
          const int rt = rank0(t);
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, np), [&](const int p) {
            double* row = &Ud(uoff(i) + static_cast<i64>(p) * rt);
            if (np <= r) {  // a point node: U_t = I
              for (int k = 0; k < rt; ++k) row[k] = k == p ? 1.0 : 0.0;
              return;
            }
            double xi[3] = {0.0, 0.0, 0.0};
            cheb::toReference(&X((b + p) * d), d, &lo(3 * t), &hi(3 * t), xi);
            tensorLagrangeAll(xi, d, m, nodes.data(), weights.data(), row);
          });
        });
  }
  auto Uh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), U);
  Kokkos::fence();
  st.t_bases = compressClock() - t0;

  // ---- Dense near field into a temporary with the H2Matrix layout (also gives ||D||_F).
  t0 = compressClock();
  Kokkos::View<double*, mem> Dtmp;
  {
    const std::vector<i64>& off = dense_layout;
    Dtmp = Kokkos::View<double*, mem>(Kokkos::view_alloc("frach2::compress::dense", Kokkos::WithoutInitializing),
                                      off.back());
    if (std::is_same<mem, Kokkos::HostSpace>::value)
      adviseHugePages(Dtmp.data(), static_cast<std::size_t>(off.back()) * sizeof(double));
    if (part) {  // one block per run of the part's storage, in its orientation
      std::vector<i64> rows, cols, offs;
      for (const auto& run : part_dense.runs) {
        rows.push_back(run.row);
        cols.push_back(run.col);
        offs.push_back(run.at);
      }
      fillDenseBlockList<exec, mem>(kernel, dim, rows, cols, offs, X, nbeg, nend, Dtmp);
      core.norm2_dense = ex->sumAll(denseNormSquared<exec, mem>(T, B, off, Dtmp, share.row_begin[L], share.row_end[L]));
    } else {
      fillDenseBlocks<exec, mem>(kernel, T, B, symmetric, off, X, nbeg, nend, Dtmp);
      core.norm2_dense = denseNormSquared<exec, mem>(T, B, off, Dtmp);
    }
  }
  Kokkos::fence();
  st.t_dense = compressClock() - t0;
  traceMemory("bases and dense");

  // ---- Orthogonalise (transfers generated level by level, then dropped).
  t0 = compressClock();
  double t_gen = 0;
  Kokkos::View<double*, mem> Elev;
  typename Kokkos::View<double*, mem>::HostMirror Elev_h;
  std::vector<i64> elev_slot;  // level's child -> slot in Elev (-1: its parent shares a congruent one's)
  int elev_l = -1;
  auto prep = [&](int l) {
    const double tg = compressClock();
    const i64 b0 = ClusterTree::levelBegin(l), ns = ClusterTree::levelSize(l);
    // Transfers only of the children of representative parents (the only ones read).
    elev_slot.assign(ns, -1);
    std::vector<i64> gen;
    for (i64 i = 0; i < ns; ++i) {
      const i64 p = ClusterTree::parent(b0 + i);
      if (congruent[p] == p && core.isRow(p)) {
        elev_slot[i] = static_cast<i64>(gen.size());
        gen.push_back(b0 + i);
      }
    }
    const i64 ng = static_cast<i64>(gen.size());
    elev_l = l;
    if (ng == 0) return;
    auto genv = toDevice<mem>(gen, "frach2::compress::transfer_nodes");
    if (static_cast<i64>(Elev.extent(0)) < ng * r * r)
    {
      Elev = Kokkos::View<double*, mem>();
      Elev = Kokkos::View<double*, mem>(Kokkos::view_alloc("frach2::compress::E", Kokkos::WithoutInitializing),
                                        ng * r * r);
      if (std::is_same<mem, Kokkos::HostSpace>::value) adviseHugePages(Elev.data(), Elev.extent(0) * sizeof(double));
    }
    auto E = Elev;
    Kokkos::parallel_for(
        "frach2::compress::transfers", team_policy(ng, Kokkos::AUTO), KOKKOS_LAMBDA(const member_type& team) {
          const i64 c = genv(team.league_rank());
          const i64 p = (c - 1) / 2;
          const i64 oc = goff(c);
          const int rc = rank0(c), rp = rank0(p);  // E_c: rc x rp, row-major, in a slot of r x r
          const bool parent_pt = nend(p) - nbeg(p) <= r;
          const i64 shift = nbeg(c) - nbeg(p);  // the child's rows within the parent's
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, rc), [&](const int q) {
            double* row = &E(i64(team.league_rank()) * r * r + static_cast<i64>(q) * rp);
            if (parent_pt) {  // both point nodes: the selection of the child's rows
              for (int j = 0; j < rp; ++j) row[j] = j == shift + q ? 1.0 : 0.0;
              return;
            }
            double xi[3] = {0.0, 0.0, 0.0};
            cheb::toReference(&grid((oc + q) * d), d, &lo(3 * p), &hi(3 * p), xi);
            tensorLagrangeAll(xi, d, m, nodes.data(), weights.data(), row);
          });
        });
    Elev_h = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Elev);
    elev_l = l;
    t_gen += compressClock() - tg;
  };
  core.orthogonalize([&](i64 t) { return Uh.data() + uoff_h[t - lb]; }, prep,
                     [&](i64 c) { return Elev_h.data() + elev_slot[c - ClusterTree::levelBegin(elev_l)] * i64(r) * r; },
                     &congruent);
  st.congruent_nodes_shared = core.shared_nodes;
  // Congruent coupling blocks (translates of one another for a kernel of x - y) are evaluated,
  // and transformed in the weights, once per class (CongruentBlocks).  A part: the classes of
  // blockCongruence, which for its own rows are orthogonalize's (checked: the transform R S R^T
  // of a class is only right if its members' R are the same numbers).  (Without classes a part
  // evaluates every block: benchmarks/mpi/README.md, session 14.)
  if (kernelIsTranslationInvariant(kernel) && cp.share_congruent_bases) {
    if (part) {
      i64 mismatch = -1;
      for (i64 t = 0; t < i64(congruent.size()) && mismatch < 0; ++t) {
        const int l = ClusterTree::levelOf(t);
        if (l >= partition.level && share.ownsRow(l, t) && part_block_classes[t] != congruent[t]) mismatch = t;
      }
      // (agreed: the other parts would otherwise wait in the weights' sums)
      if (ex->anyFailed(mismatch >= 0))
        throw std::logic_error("frach2::buildCompressedH2MatrixPart: the block classes of a part's node (" +
                               (mismatch >= 0 ? "node " + std::to_string(mismatch) : std::string("another part's")) +
                               ") differ from its basis classes");
      core.block_congruence = &part_block_classes;
    } else {
      core.block_congruence = &congruent;
    }
  }
  Elev = Kokkos::View<double*, mem>();
  Elev_h = decltype(Elev_h)();
  U = Kokkos::View<double*, mem>();
  Uh = decltype(Uh)();
  st.t_ortho = compressClock() - t0 - t_gen;
  traceMemory("orthogonalised");
  st.t_bases += t_gen;

  // ---- Weights with regenerated couplings.
  KernelBlockSource<Device, Kernel> src{kernel, dim, grid, goff, Kokkos::View<int*, mem>(), core.r0, {}};
  {
    src.rank = rank0;
  }
  {
    // Every tau chooseRanks tries is >= 0.9 tau_strict (it lowers tau only while D > budget,
    // and D <= sum r1 tau^2), and tau_strict = sqrt(eps^2 ||A||_F^2 / (c sum r1)) >= the same
    // with the dense part's norm alone (known now): 1e-3 of that bound makes the weights'
    // truncation invisible next to tau (see CompressCore::z_drop).
    double sum_r1 = 0;
    for (i64 t = 0; t < nn; ++t)
      if (core.active(t)) sum_r1 += core.r1[t];
    const double c = symmetric ? 2.0 : 1.0;
    core.z_drop = sum_r1 > 0 ? 1e-3 * 0.9 * std::sqrt(cp.eps * cp.eps * core.norm2_dense / (c * sum_r1)) : 0.0;
  }
  core.weights<Device>(src, st.t_weights_kernel, st.t_weights_la);
  core.raw = core.til = core.gprod = HostVals();  // the block buffers are regrown by the projection
  traceMemory("weights");
  t0 = compressClock();
  core.chooseRanks(cp.eps, st);
  traceMemory("truncated");
  st.t_truncate = compressClock() - t0;
  core.releaseWeights();
  releaseFreedHeap();

  H2Matrix<Device> out1(tree, blocks, core.outputRanks(), symmetric, m, /*zero_fill=*/false, dense_layout, share);
  traceMemory("output allocated");
  core.fillOutput(out1, src, st.t_project_kernel, st.t_project_la,
                  [&](int, const std::vector<BlockReq>& reqs) {
                    src.evaluate(reqs);
                    return src.buf;
                  });
  st.coupling_blocks_requested = core.blocks_requested;
  st.coupling_blocks_evaluated = core.blocks_evaluated;
  traceMemory("projected");
  src.buf = Kokkos::View<double*, mem>();
  core.releaseWorkspace();  // before the refinement passes build their own
  core.rankStats(st);
  H2Matrix<Device> out =
      refineToFixedPoint(std::move(out1), cp, st, part ? &partition : nullptr, part ? ex : nullptr);
  traceMemory("refined");
  t0 = compressClock();
  Kokkos::deep_copy(out.dense(), Dtmp);
  Dtmp = Kokkos::View<double*, mem>();
  Kokkos::fence();
  st.t_dense += compressClock() - t0;
  traceMemory("dense copied");
  {  // input/orthonormal ranks of the first pass (refinement keeps the rank_* of the result)
    CompressionStats tmp;
    core.rankStats(tmp);
    st.input_rank_max = tmp.input_rank_max;
    st.ortho_rank_max = tmp.ortho_rank_max;
  }
  st.after = out.memoryStats();
  st.peak_rss_bytes = peakResidentBytes();
  if (cp.check_rows > 0) {
    t0 = compressClock();
    const auto me = part ? measureRelativeErrorPart(out, partition, *ex, kernel, coords, n, dim, cp.check_rows)
                         : measureRelativeError(out, kernel, coords, n, dim, cp.check_rows);
    st.measured_error = me.first;
    st.measured_rows = me.second;
    st.t_check = compressClock() - t0;
    if (!(st.measured_error <= 2.0 * cp.eps)) {
      st.tolerance_reached = false;
      std::ostringstream os;
      os << "\"Compression tolerance\" eps = " << cp.eps << " not reached: measured relative error "
         << st.measured_error << " on " << st.measured_rows << " sampled rows (> 2 eps; compression alone "
         << "contributes <= " << st.error_bound << "), so the interpolation with \"Chebyshev points per "
         << "dimension\" m = " << m << " is not accurate enough for this eps: increase m (or eta stricter)";
      st.warning = os.str();
      if (cp.print_warning) std::fprintf(stderr, "frach2 WARNING: %s\n", st.warning.c_str());
    }
  }
  traceMemory("error measured");
  requireFiniteValues(out, "the kernel (compressed build)");
  traceMemory("values checked");
  if (stats) *stats = st;
  if (partition_out) *partition_out = part ? partition : TreePartition{};
  return out;
}
}  // namespace detail

/// Build the compressed H^2 matrix directly, never holding the uncompressed couplings
/// (memory-lean construction, see the top of the file).
template <class Device, class Kernel>
H2Matrix<Device> buildCompressedH2Matrix(const double* coords, std::int64_t n, int dim, const Kernel& kernel,
                                         const H2Params& hp, const CompressionParams& cp,
                                         CompressionStats* stats = nullptr) {
  return detail::buildCompressed<Device>(coords, n, dim, kernel, hp, cp, stats, nullptr, nullptr);
}

/// Part ex.part() of the same matrix distributed over ex.parts() parts (one per MPI rank; every
/// part calls this alike, with all n points): the tree split into parts of whole subtrees
/// (partitionTree by `rule`, returned in *partition), and only this part's share built and compressed
/// (TreeShare: the bases of its leaves, the transfers of its subtrees and of the shared levels,
/// the couplings of its block rows, the dense blocks of its leaves).  Every stage of the
/// compression runs on the part's rows; what crosses between parts (PartExchange) is the R
/// factors, ranks, truncation factors G (split level) and projectors H of the clusters its
/// coupling blocks need, the sums of the norm and of the dropped energy: per cluster, never a
/// block.  The result equals sliceH2Matrix(buildCompressedH2Matrix(...), *partition, part) (to
/// rounding: the same ranks, the same products), and its apply needs the same exchange as a
/// slice's (haloNodes(), haloPoints(); partHatExchange).  The tree and the block structure
/// (geometry and indices, O(N) small) are replicated on every part; matrix data is not.
/// One part (ex.parts() == 1): buildCompressedH2Matrix.  Non-symmetric kernels need
/// CompressionParams::max_refinement_passes = 0 (a clear error otherwise).
template <class Device, class Kernel>
H2Matrix<Device> buildCompressedH2MatrixPart(const double* coords, std::int64_t n, int dim, const Kernel& kernel,
                                             const H2Params& hp, const CompressionParams& cp, PartExchange& ex,
                                             CompressionStats* stats = nullptr, TreePartition* partition = nullptr,
                                             PartitionRule rule = PartitionRule::Balanced) {
  if (!detail::kernel_is_symmetric<Kernel>::value && cp.max_refinement_passes > 0 && ex.parts() > 1)
    throw std::invalid_argument(
        "frach2::buildCompressedH2MatrixPart: a non-symmetric kernel on more than one part needs \"Maximum "
        "refinement passes\" = 0 (the refinement of a part would need the other parts' blocks), got " +
        std::to_string(cp.max_refinement_passes));
  return detail::buildCompressed<Device>(coords, n, dim, kernel, hp, cp, stats, &ex, partition, rule);
}

}  // namespace frach2

#endif
