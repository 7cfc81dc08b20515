/// \file
/// FracH2_KernelOperator_def.hpp -- createKernelOperator's build (FracH2_KernelOperator.hpp):
/// the engine's interpolation and compression of one kernel type, the automatic m, the
/// warnings.  Not installed: instantiated in FracH2_KernelOperatorDD.cpp (the DD kernel) and
/// FracH2_KernelOperatorAny.cpp (AnyKernel, i.e. every other kernel).
#pragma once

#include "FracH2_KernelOperator.hpp"
#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Operator_decl.hpp"

#include <chrono>
#include <memory>
#include <sstream>
#include <string>

namespace frach2 {
namespace detail {

template <class Kernel>
KernelOperator buildKernelOperator(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                   const Kernel& kernel, double lengthScale, const Teuchos::ParameterList& h2List,
                                   bool automaticM) {
  detail::checkKernelOperatorInput(map, particles, kernel.dim(), lengthScale);
  Teuchos::TimeMonitor monitor(*frach2Timer("H2 build"));
  Teuchos::ParameterList hp(h2List);
  try {
    hp.validateParametersAndSetDefaults(*H2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters());
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string("createKernelOperator: H2: ") + e.what());
  }
  requireH2Placement(hp, *map->getComm());  // (before the build: a refusal costs nothing)
  const auto& comm = *map->getComm();
  prepareStageAgreement(comm);  // (a failure on one rank in a stage stops all)
  H2Params h2 = h2ParamsFromList(hp, lengthScale);
  const double eps = hp.get<double>("Compression tolerance");
  KernelOperator op;
  op.compressed = eps > 0;
  const bool oneRank = comm.getSize() == 1;
  const double* x = particles.coords.data();
  const std::int64_t n = particles.size();
  const int d = particles.dim;
  const auto t0 = std::chrono::steady_clock::now();
  std::shared_ptr<const H2Matrix<HostDevice>> K;
  auto build = [&] {
    K.reset();
    collectiveStage(comm, "compression", [&] {
      CommPartExchange exchange(map->getComm());
      if (op.compressed) {
        CompressionParams cp;
        cp.eps = eps;
        cp.weights = CompressionParams::weightsFromName(hp.get<std::string>("Compression weights"));
        cp.print_warning = false;  // (the caller gets op.warnings)
        // A part of a non-symmetric kernel cannot refine its ranks without the other parts' blocks
        // (buildCompressedH2MatrixPart refuses it): the one-pass truncation, still within eps.
        if (!oneRank && !detail::kernel_is_symmetric<Kernel>::value) cp.max_refinement_passes = 0;
        op.compression = CompressionStats();
        K = std::make_shared<const H2Matrix<HostDevice>>(
            oneRank ? buildCompressedH2Matrix<HostDevice>(x, n, d, kernel, h2, cp, &op.compression)
                    : buildCompressedH2MatrixPart<HostDevice>(x, n, d, kernel, h2, cp, exchange, &op.compression));
        op.sampledError = op.compression.measured_error;
      } else if (oneRank) {
        K = std::make_shared<const H2Matrix<HostDevice>>(buildH2Matrix<HostDevice>(x, n, d, kernel, h2));
        op.sampledError = measureRelativeError(*K, kernel, x, n, d, 64).first;
      } else {
        const int P = comm.getSize();
        K = std::make_shared<const H2Matrix<HostDevice>>(
            buildH2MatrixPart<HostDevice>(x, n, d, kernel, h2, P, comm.getRank()));
        op.sampledError =
            measureRelativeErrorPart(*K, partitionTree(K->clusterTree(), P), exchange, kernel, x, n, d, 64).first;
      }
    });
  };
  build();
  // The promise of a Compression tolerance is a measured error below it: on irregular clouds
  // m = 10 can miss it (ARCHITECTURE.md §9 "Accuracy"), so rebuild with m + 2 while it is missed.
  const bool ruleApplies = op.compressed && eps >= kAutomaticMMinTolerance;
  if (ruleApplies && automaticM) {
    const int m0 = h2.cheb_points;
    for (int tries = 0; tries < kAutomaticMTries && op.sampledError > kAutomaticMMargin * eps; ++tries) {
      std::ostringstream note;
      note << "m = " << h2.cheb_points << " measured " << op.sampledError << " > " << kAutomaticMMargin << " x eps; ";
      op.automaticMNote += note.str();
      h2.cheb_points += 2;
      build();
    }
    if (h2.cheb_points != m0) {
      std::ostringstream note;
      note << "rebuilt with m = " << h2.cheb_points << ": " << op.sampledError << " (Automatic m)";
      op.automaticMNote += note.str();
    }
  }
  op.chebyshevPoints = h2.cheb_points;
  if ((ruleApplies && op.sampledError > eps) || (op.compressed && !op.compression.tolerance_reached)) {
    std::ostringstream w;
    w << "the H2 operator's measured relative error " << op.sampledError << " (64 rows against direct kernel sums) "
      << "exceeds its Compression tolerance " << eps << ": raise H2/Chebyshev points per dimension (now "
      << h2.cheb_points << ") or loosen the tolerance";
    op.warnings.push_back(w.str());
  }
  op.A = Teuchos::rcp(new KernelOperator::h2_operator_type(map, K, particles.volumes));
  K.reset();  // (the operator keeps this rank's part)
  collectiveStage(comm, "device", [&] {
    const auto place = h2PlacementFromList(hp);
    op.A->setExecutionSpace(place.first, place.second);
  });
  op.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return op;
}

}  // namespace detail
}  // namespace frach2
