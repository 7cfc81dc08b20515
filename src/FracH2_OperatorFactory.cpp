#include "FracH2_OperatorFactory.hpp"

#include "FracH2_Collective.hpp"
#include "FracH2_CommPartExchange.hpp"
#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_FFTOperator_decl.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_ParticleSet.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Map.hpp>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <cstdlib>
#include <sstream>
#include <stdexcept>

namespace frach2 {
namespace app {

/// Operator/Automatic m: rebuild with m + 2 while the measured error > this x eps, at most
/// this many times (m = 10 -> 14).
constexpr double kAutomaticMMargin = 0.8;
constexpr int kAutomaticMTries = 2;
/// ... for eps >= this only: the steady rule's 1e-10 operator (m = 14) measures ~1.5e-10, within
/// the library's 2 eps, and is not rebuilt (there the 64-row estimate and the kernel's rounding
/// are at the level of eps).
constexpr double kAutomaticMMinTolerance = 1e-9;

OperatorBundle makeOperator(const Teuchos::ParameterList& params, const ParticleSet& particles, int dim,
                            double alpha, double s, const Teuchos::RCP<const map_type>& rowMap) {
  const std::string type = params.sublist("Operator").get<std::string>("Type");
  const auto& comm = *rowMap->getComm();
  const DDKernel<> kernel(dim, alpha, s);
  OperatorBundle b;
  const ParticleSet* ps = &particles;
  b.diagonal = [kernel, ps, dim](GlobalOrdinal i) {
    const double* x = ps->coords.data() + i * dim;
    return kernel(x, x) * ps->volumes[i];
  };
  if (type == "Dense") {
    using Dense = DenseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
    const std::int64_t n = particles.size();
    auto dense = collectively(comm, "build", [&] {
      return Teuchos::rcp(new Dense(rowMap, [&](GlobalOrdinal i, double* row) {
        const double* xi = particles.coords.data() + i * dim;
        for (std::int64_t j = 0; j < n; ++j)
          row[j] = kernel(xi, particles.coords.data() + j * dim) * particles.volumes[j];
      }));
    });
    std::size_t local = dense->localMemoryBytes(), global = 0;
    Teuchos::reduceAll(comm, Teuchos::REDUCE_SUM, local, Teuchos::outArg(global));
    b.A = dense;
    b.name = "Dense (exact N x N)";
    b.memoryBytes = global;
    b.describe = [global](JsonObject& j) { j.set("type", "Dense").set("dense_bytes", static_cast<long long>(global)); };
    return b;
  }
  if (type == "FFT") {
    // The whole spectrum on every rank (built alike on each; an error is every rank's).
    auto engine = collectively(comm, "build", [&] {
      try {
        return std::make_shared<const ToeplitzGridOperator>(particles.coords.data(), particles.volumes.data(),
                                                            particles.size(), dim, kernel, "Operator/Type = FFT");
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(std::string(e.what()) + "; the particle set is " + particles.description +
                                    ": Operator/Type = FFT needs a uniform grid of equal volumes (Discretization/"
                                    "Particles = Grid, or a file of such points); use Dense or H2 for other particle sets");
      }
    });
    using FFT = FFTOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
    auto op = Teuchos::rcp(new FFT(rowMap, engine));
    const std::size_t local = op->localMemoryBytes();
    std::size_t global = 0;
    Teuchos::reduceAll(comm, Teuchos::REDUCE_SUM, local, Teuchos::outArg(global));
    const auto& m = engine->fftSize();
    std::string sizes;
    for (int k = 0; k < dim; ++k) sizes += (k ? " x " : "") + std::to_string(m[k]);
    b.A = op;
    b.name = "FFT (exact, " + engine->grid().describe() + ", circulant " + sizes + ")";
    b.memoryBytes = global;
    auto mb = [](std::size_t bytes) {
      std::ostringstream os;
      os << std::setprecision(3) << bytes / 1e6 << " MB";
      return os.str();
    };
    b.memoryDetail = " (spectrum and point positions " + mb(engine->memoryBytes()) +
                     (comm.getSize() > 1 ? " on each of the " + std::to_string(comm.getSize()) + " ranks" : std::string()) +
                     "; each apply allocates " + mb(engine->applyWorkBytes()) + ")";
    const long long work = static_cast<long long>(engine->applyWorkBytes());
    const bool realSpectrum = engine->realSpectrum();
    b.describe = [local, sizes, work, realSpectrum](JsonObject& j) {
      j.set("type", "FFT").set("fft_size", sizes).set("bytes_per_rank", static_cast<long long>(local))
          .set("apply_work_bytes", work).set("real_spectrum", realSpectrum);
    };
    return b;
  }
  if (type == "H2") {
    const auto& hp = params.sublist("Operator").sublist("H2");
    H2Params h2 = h2ParamsFromList(hp, s);
    // Execution space = Cuda that cannot work is refused before the build (one rank, the library)
    collectively(comm, "parameters", [&] { requireH2Placement(hp, comm); });
    const double eps = hp.isParameter("Compression tolerance") ? hp.get<double>("Compression tolerance") : 0.0;
    const bool compressed = eps > 0;
    // The operator is a DistributedH2Operator: each rank keeps the block rows of its subtrees
    // (on one rank, the whole matrix).  On more than one rank each rank builds (and compresses)
    // only its part (buildCompressedH2MatrixPart, buildH2MatrixPart): no rank holds the whole.
    const bool distributed = comm.getSize() > 1;
    const bool builtAsParts = distributed;
    CommPartExchange exchange(rowMap->getComm());
    const bool automaticM = compressed && eps >= kAutomaticMMinTolerance;  // the rule applies (warns)
    auto cstats = std::make_shared<CompressionStats>();
    auto build = [&] {
      return collectively(comm, "compression", [&] {
        if (!compressed && builtAsParts)
          return std::make_shared<const H2Matrix<HostDevice>>(buildH2MatrixPart<HostDevice>(
              particles.coords.data(), particles.size(), dim, kernel, h2, comm.getSize(), comm.getRank()));
        if (!compressed)
          return std::make_shared<const H2Matrix<HostDevice>>(
              buildH2Matrix<HostDevice>(particles.coords.data(), particles.size(), dim, kernel, h2));
        CompressionParams cp;
        cp.eps = eps;
        if (hp.isParameter("Compression weights"))
          cp.weights = CompressionParams::weightsFromName(hp.get<std::string>("Compression weights"));
        cp.print_warning = false;  // reported once, below, by rank 0
        if (builtAsParts)
          return std::make_shared<const H2Matrix<HostDevice>>(buildCompressedH2MatrixPart<HostDevice>(
              particles.coords.data(), particles.size(), dim, kernel, h2, cp, exchange, cstats.get()));
        return std::make_shared<const H2Matrix<HostDevice>>(buildCompressedH2Matrix<HostDevice>(
            particles.coords.data(), particles.size(), dim, kernel, h2, cp, cstats.get()));
      });
    };
    auto K = build();
    // The promise of a Compression tolerance eps is a measured error <= eps (the library
    // guarantees the compression's share, eps, and reports the sum with the interpolation's).
    // On irregular clouds m = 10 can miss it (a 20,000-point cloud of clusters 1e-4 ... 1 wide:
    // 1.11e-6 at eps = 1e-6; m = 12: 7.2e-7), so with Operator/Automatic m the build is
    // repeated with m + 2 while the error measured on 64 rows exceeds kAutomaticMMargin eps
    // (the 64-row estimate is within ~20 % of a 1,000-row one; measured).
    if (automaticM && params.sublist("Operator").get<bool>("Automatic m")) {
      const int m0 = h2.cheb_points;
      for (int tries = 0; tries < kAutomaticMTries && cstats->measured_error > kAutomaticMMargin * eps; ++tries) {
        std::ostringstream note;
        note << "m = " << h2.cheb_points << " measured " << std::setprecision(3) << cstats->measured_error
             << " > " << kAutomaticMMargin << " x eps; ";
        b.mNote += note.str();
        h2.cheb_points += 2;
        K.reset();
        K = build();
      }
      if (h2.cheb_points != m0) {
        std::ostringstream note;
        note << "rebuilt with m = " << h2.cheb_points << ": " << std::setprecision(3) << cstats->measured_error
             << " (Operator/Automatic m)";
        b.mNote += note.str();
      }
    }
    if (automaticM && cstats->measured_error > eps && comm.getRank() == 0)
      std::cerr << "frach2: warning: the H2 operator's measured relative error " << cstats->measured_error
                << " exceeds Operator/H2/Compression tolerance = " << eps
                << " (m = " << h2.cheb_points << "): raise Operator/H2/Chebyshev points per dimension"
                << (params.sublist("Operator").get<bool>("Automatic m") ? "" : " or set Operator/Automatic m = true")
                << std::endl;
    else if (compressed && !cstats->tolerance_reached && comm.getRank() == 0)
      std::cerr << "frach2: warning: " << cstats->warning << std::endl;
    auto st = K->structure();
    if (builtAsParts) {  // no rank has the whole matrix: its parts' sizes, added
      std::vector<double> m = {double(st.memory.dense_bytes), double(st.memory.basis_bytes),
                               double(st.memory.transfer_bytes), double(st.memory.coupling_bytes),
                               double(st.memory.index_bytes), double(st.num_dense_stored_blocks)};
      exchange.sumAll(m);
      st.num_dense_stored_blocks = static_cast<std::int64_t>(m[5]);  // (stored in all parts together)
      st.memory.dense_bytes = static_cast<std::int64_t>(m[0]);
      st.memory.basis_bytes = static_cast<std::int64_t>(m[1]);
      st.memory.transfer_bytes = static_cast<std::int64_t>(m[2]);
      st.memory.coupling_bytes = static_cast<std::int64_t>(m[3]);
      st.memory.index_bytes = static_cast<std::int64_t>(m[4]);
    }
    // FRACH2_TRACE_COMPRESSION=1: the compression's own report (ranks per level, the phases'
    // seconds, blocks evaluated) on stderr, rank 0 (benchmarks/paper/README.md uses it).
    if (compressed && comm.getRank() == 0) {
      const char* trace = std::getenv("FRACH2_TRACE_COMPRESSION");
      if (trace != nullptr && std::string(trace) == "1") std::cerr << cstats->summary();
    }
    // Measured on 64 sampled rows (the compressed build measures it itself).
    b.sampledRelativeError =
        compressed     ? cstats->measured_error
        : builtAsParts ? measureRelativeErrorPart(*K, partitionTree(K->clusterTree(), comm.getSize()), exchange, kernel,
                                                  particles.coords.data(), particles.size(), dim, 64).first
                       : measureRelativeError(*K, kernel, particles.coords.data(), particles.size(), dim, 64).first;
    const std::string png = hp.get<std::string>("Block structure PNG");
    // Rank 0 writes, every rank learns the outcome (a failed write must not leave the
    // other ranks waiting in the next collective).
    collectively(comm, "output", [&] {
      if (!png.empty() && comm.getRank() == 0) writeBlockStructurePNG(K->clusterTree(), K->blockTree(), png);
    });
    std::string partNote;
    double largestPart = 0;
    // This rank keeps its part (built here; one rank: the whole K).
    using DistOp = DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
    auto D = Teuchos::rcp(new DistOp(rowMap, K, particles.volumes));
    // Operator/H2/Execution space = Cuda: the whole matrix to the GPU (one rank; every rank
    // learns a refusal)
    collectively(comm, "device", [&] {
      const auto place = h2PlacementFromList(hp);
      D->setExecutionSpace(place.first, place.second);
    });
    if (D->deviceMatrix() && comm.getRank() == 0) std::cout << "  operator on the device: " << D->deviceMatrix()->description() << "\n";
    b.A = D;
    if (distributed) {
      double mine = static_cast<double>(D->exchangeStats().stored_bytes), largest = 0;
      Teuchos::reduceAll(comm, Teuchos::REDUCE_MAX, 1, &mine, &largest);
      largestPart = largest;
      std::ostringstream os;
      os << "; distributed over " << comm.getSize() << " ranks: largest part " << std::fixed << std::setprecision(1)
         << largest / 1e6 << " MB";
      partNote = os.str();
    }
    std::ostringstream epsText;
    if (compressed) epsText << "compressed to eps = " << eps << ", ";
    b.name = "H2 (" + epsText.str() + "Chebyshev m = " + std::to_string(h2.cheb_points) + ", eta = " + std::to_string(h2.eta).substr(0, 4) +
             ", leaf " + std::to_string(h2.leaf_size) + ", " + std::to_string(st.num_levels) + " levels)";
    b.memoryBytes = static_cast<std::size_t>(st.memory.totalBytes());
    b.memoryDetail = " (dense " + std::to_string(st.memory.dense_bytes / 1000000) + " MB in " +
                     std::to_string(st.num_dense_stored_blocks) + " stored of " + std::to_string(st.num_dense_blocks) +
                     " blocks, low rank " +
                     std::to_string(st.memory.lowRankBytes() / 1000000) + " MB: bases " +
                     std::to_string(st.memory.basis_bytes / 1000000) + ", transfers " +
                     std::to_string(st.memory.transfer_bytes / 1000000) + ", couplings " +
                     std::to_string(st.memory.coupling_bytes / 1000000) + (builtAsParts ? "; the " + std::to_string(comm.getSize()) + " parts added (built on their ranks)"
                                  : "") +
                     (compressed ? "; low rank before compression " +
                                       std::to_string(cstats->before.lowRankBytes() / 1000000) + " MB, max rank " +
                                       std::to_string(*std::max_element(cstats->rank_max.begin(), cstats->rank_max.end()))
                                 : std::string()) + partNote + ")";
    const double sampled = b.sampledRelativeError;
    const int ranks = comm.getSize();
    const std::string device = D->deviceMatrix() ? D->deviceMatrix()->description() : std::string();
    b.describe = [st, compressed, cstats, sampled, distributed, largestPart, ranks, device](JsonObject& j) {
      j.set("type", "H2").set("sampled_relative_error", sampled)
          .set("execution_space", device.empty() ? "Host" : "Cuda");
      if (!device.empty()) j.set("device", device);
      j
          .set("ranks", static_cast<long long>(ranks))
          .set("largest_part_bytes", distributed ? largestPart : static_cast<double>(st.memory.totalBytes())).set("levels", st.num_levels).set("leaves", static_cast<long long>(st.num_leaves))
          .set("chebyshev_points", st.cheb_points).set("eta", st.eta)
          .set("coupling_blocks", static_cast<long long>(st.num_coupling_blocks))
          .set("dense_blocks", static_cast<long long>(st.num_dense_blocks))
          .set("dense_stored_blocks", static_cast<long long>(st.num_dense_stored_blocks))
          .set("sparsity_constant", static_cast<long long>(st.sparsity_constant))
          .set("dense_bytes", static_cast<long long>(st.memory.dense_bytes))
          .set("basis_bytes", static_cast<long long>(st.memory.basis_bytes))
          .set("transfer_bytes", static_cast<long long>(st.memory.transfer_bytes))
          .set("coupling_bytes", static_cast<long long>(st.memory.coupling_bytes))
          .set("low_rank_bytes", static_cast<long long>(st.memory.lowRankBytes()));
      if (!compressed) return;
      auto& c = j.object("compression");
      c.set("tolerance", cstats->eps).set("error_bound", cstats->error_bound)
          .set("weights", std::string(cstats->gram_weights ? "Gram" : "QR"))
          .set("measured_error", cstats->measured_error).set("tolerance_reached", cstats->tolerance_reached)
          .set("low_rank_bytes_before", static_cast<long long>(cstats->before.lowRankBytes()))
          .set("low_rank_bytes_after", static_cast<long long>(cstats->after.lowRankBytes()))
          .set("interpolation_seconds", cstats->interpolationSeconds())
          .set("compression_seconds", cstats->compressionSeconds());
      std::string mx, mn, mean;
      for (std::size_t l = 0; l < cstats->rank_max.size(); ++l) {
        mx += (l ? " " : "") + std::to_string(cstats->rank_max[l]);
        mn += (l ? " " : "") + std::to_string(cstats->rank_min[l]);
        mean += (l ? " " : "") + std::to_string(static_cast<int>(std::lround(cstats->rank_mean[l])));
      }
      c.set("rank_max_per_level", mx).set("rank_min_per_level", mn).set("rank_mean_per_level", mean);
    };
    return b;
  }
  throw std::invalid_argument("Operator/Type = \"" + type + "\" is not available in this build");
}

}  // namespace app
}  // namespace frach2
