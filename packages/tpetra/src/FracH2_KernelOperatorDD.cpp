// FracH2_KernelOperatorDD.cpp -- createKernelOperator of the DD kernel (createFractionalSystem's,
// frach2's), compiled with the kernel inlined into the engine's build.
#include "FracH2_KernelOperator_def.hpp"

namespace frach2 {
KernelOperator createKernelOperator(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                    const DDKernel<>& kernel, double lengthScale, const Teuchos::ParameterList& h2List,
                                    bool automaticM) {
  return detail::buildKernelOperator(map, particles, kernel, lengthScale, h2List, automaticM);
}
}  // namespace frach2
