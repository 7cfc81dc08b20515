// frach2_bench_mpi -- the distributed H2 operator (DistributedH2Operator) on P MPI ranks against
// the replicated one (H2Operator): memory per rank, the exchange per apply, apply time.
//
//   mpirun -np P frach2_bench_mpi [--n-side 1024] [--eps 1e-6] [--reps 10] [--vectors 1] [--no-replicated]
//                                 [--build parts|whole]
//
// Case: a uniform n x n grid on [-1, 1]^2 (N = n^2; 1024: N = 1,048,576), the 2D DD kernel,
// alpha = 1.5, s = 2h, the operator compressed to eps (frach2's defaults: leaf 64, eta 0.8,
// minimum gap 4 s, m = 10).  --build parts (default): each rank builds and compresses only its
// part (buildCompressedH2MatrixPart: the distributed construction; no replicated reference then);
// --build whole: every rank builds the whole matrix, the distributed operator keeps its part, the
// whole matrix is then released.  Each rank reports: its build time and peak resident memory, the
// bytes of its part, its resident memory after the build, its halo (points and x^ coefficients
// received per apply of one vector, and from how many ranks), and the median apply time of the
// distributed and (--build whole, unless --no-replicated) the replicated operator.  One line
// "RANK r ..." per rank, then "SUMMARY ...".  Run with FRACH2_HOST_THREADS=1 when P ranks share
// P cores.
#include "FracH2_CommPartExchange.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_ParticleSet.hpp"
#include "FracH2_TreeMap.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

using namespace frach2;

namespace {
double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

template <class Op>
double medianApply(const Op& A, const multivector_type& X, multivector_type& Y, int reps,
                   const Teuchos::Comm<int>& comm) {
  std::vector<double> t;
  A.apply(X, Y);  // warm-up (work arrays)
  for (int k = 0; k < reps; ++k) {
    comm.barrier();
    const double t0 = now();
    A.apply(X, Y);
    comm.barrier();
    t.push_back(now() - t0);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}
}  // namespace

int main(int argc, char** argv) {
  Tpetra::ScopeGuard guard(&argc, &argv);
  int nside = 1024, reps = 10, nv = 1;
  double eps = 1e-6;
  bool replicated = true, parts = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "frach2_bench_mpi: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--n-side") nside = std::atoi(next());
    else if (a == "--eps") eps = std::atof(next());
    else if (a == "--reps") reps = std::max(1, std::atoi(next()));
    else if (a == "--vectors") nv = std::max(1, std::atoi(next()));
    else if (a == "--no-replicated") replicated = false;
    else if (a == "--build") {
      const std::string b = next();
      if (b != "parts" && b != "whole") {
        std::fprintf(stderr, "frach2_bench_mpi: --build %s, expected parts or whole\n", b.c_str());
        return 2;
      }
      parts = b == "parts";
    }
    else {
      std::fprintf(stderr, "frach2_bench_mpi: unknown option %s\n", a.c_str());
      return 2;
    }
  }
  const auto comm = Tpetra::getDefaultComm();
  const int me = comm->getRank(), P = comm->getSize();
  const ParticleSet ps = makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {nside, nside, 1});
  const DDKernel<> k(2, 1.5, 2 * ps.spacing);
  H2Params hp;
  hp.min_gap = 4 * 2 * ps.spacing;
  comm->barrier();
  const double t0 = now();
  CompressionParams cp;
  cp.eps = eps;
  CommPartExchange exchange(comm);
  std::shared_ptr<const H2Matrix<HostDevice>> K;
  if (parts) {
    K = std::make_shared<const H2Matrix<HostDevice>>(
        buildCompressedH2MatrixPart<HostDevice>(ps.coords.data(), ps.size(), 2, k, hp, cp, exchange));
    replicated = false;
  } else {
    K = std::make_shared<const H2Matrix<HostDevice>>(
        buildCompressedH2Matrix<HostDevice>(ps.coords.data(), ps.size(), 2, k, hp, cp));
  }
  const double t_build = now() - t0;
  const double peak_build = static_cast<double>(peakResidentBytes());
  const double whole_bytes = static_cast<double>(K->memoryStats().totalBytes());
  double all_parts = whole_bytes;
  if (parts) all_parts = exchange.sumAll(whole_bytes);
  const double t1 = now();
  const auto treeMap = makeTreeMap<int, long long, Node>(K->clusterTree(), comm);
  // (on the tree Map: no Import / Export of X and A X inside apply)
  using DistOp = DistributedH2Operator<double, int, long long, Node>;
  auto dist = parts ? Teuchos::rcp(new DistOp(treeMap, K, ps.volumes)) : Teuchos::rcp(new DistOp(treeMap, *K, ps.volumes));
  const double t_slice = now() - t1;
  // The replicated reference (holds the whole matrix) on the same rows, then the distributed one alone.
  multivector_type X(treeMap, nv), Y(treeMap, nv), Yr(treeMap, nv);
  X.randomize();
  double t_rep = -1, diff = -1;
  if (replicated) {
    H2Operator<double, int, long long, Node> rep(treeMap, K, ps.volumes);
    t_rep = medianApply(rep, X, Yr, reps, *comm);
    dist->apply(X, Y);
    multivector_type d(Y, Teuchos::Copy);
    d.update(-1.0, Yr, 1.0);
    Teuchos::Array<double> nd(nv), nr(nv);
    d.norm2(nd());
    Yr.norm2(nr());
    diff = nd[0] / nr[0];
  }
  K.reset();  // only the part stays
  releaseFreedHeap();
  // Overlapped exchanges (the default) against blocking ones, one apply of each in turn (the
  // machine's drift hits both alike); medians.
  std::vector<double> tOver, tBlock;
  dist->apply(X, Y);  // warm-up (work arrays)
  for (int k = 0; k < reps; ++k)
    for (bool overlap : {true, false}) {
      dist->setOverlapExchanges(overlap);
      comm->barrier();
      const double ta = now();
      dist->apply(X, Y);
      comm->barrier();
      (overlap ? tOver : tBlock).push_back(now() - ta);
    }
  dist->setOverlapExchanges(true);
  auto median = [](std::vector<double> t) {
    std::sort(t.begin(), t.end());
    return t[t.size() / 2];
  };
  const double t_dist = median(tOver), t_block = median(tBlock);
  const auto& st = dist->exchangeStats();
  const double rss = static_cast<double>(currentResidentBytes());
  std::printf("RANK %d of %d: N %lld, points %zu, part %.1f MB (%s %.1f MB), RSS after release %.1f MB, peak RSS in the "
              "build %.1f MB, halo %lld points from %d ranks, %lld x^ values from %d ranks, apply %.4f s (replicated %.4f s), "
              "%s build %.1f s, operator set-up %.2f s\n",
              me, P, static_cast<long long>(ps.size()), treeMap->getNodeNumElements(), st.stored_bytes / 1e6,
              parts ? "all parts" : "whole", all_parts / 1e6, rss / 1e6, peak_build / 1e6,
              static_cast<long long>(st.halo_points), st.point_neighbours, static_cast<long long>(st.halo_coefficients),
              st.coefficient_neighbours, t_dist, t_rep, parts ? "part" : "whole", t_build, t_slice);
  std::fflush(stdout);
  double mx[5] = {static_cast<double>(st.stored_bytes), rss, static_cast<double>(st.halo_points + st.halo_coefficients),
                  peak_build, t_build};
  double gmax[5];
  Teuchos::reduceAll(*comm, Teuchos::REDUCE_MAX, 5, mx, gmax);
  double sum = static_cast<double>(st.halo_points + st.halo_coefficients), gsum = 0;
  Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, 1, &sum, &gsum);
  if (me == 0)
    std::printf("SUMMARY ranks %d N %lld eps %g vectors %d, %s build %.1f s (slowest rank), peak RSS %.1f MB (largest): "
                "largest part %.1f MB = %.3f x %s / P (%s %.1f MB), largest RSS %.1f MB, largest halo %.0f values, "
                "exchanged %.1f KB per apply in all, apply %.4f s (blocking exchanges: %.4f s), "
                "replicated %.4f s, difference %.2e\n",
                P, static_cast<long long>(ps.size()), eps, nv, parts ? "parts" : "whole", gmax[4], gmax[3] / 1e6,
                gmax[0] / 1e6, gmax[0] / (all_parts / P), parts ? "all parts" : "whole", parts ? "all parts" : "whole",
                all_parts / 1e6, gmax[1] / 1e6, gmax[2], gsum * 8.0 * nv / 1e3, t_dist, t_block, t_rep,
                diff);
  return 0;
}
