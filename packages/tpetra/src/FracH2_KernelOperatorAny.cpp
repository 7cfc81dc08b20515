// FracH2_KernelOperatorAny.cpp -- createKernelOperator of every other kernel, behind AnyKernel
// (symmetric or not): an application's kernel runs this compiled build.
#include "FracH2_KernelOperator_def.hpp"

namespace frach2 {
KernelOperator createKernelOperator(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                    const AnyKernel<true>& kernel, double lengthScale,
                                    const Teuchos::ParameterList& h2List, bool automaticM) {
  return detail::buildKernelOperator(map, particles, kernel, lengthScale, h2List, automaticM);
}
KernelOperator createKernelOperator(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                    const AnyKernel<false>& kernel, double lengthScale,
                                    const Teuchos::ParameterList& h2List, bool automaticM) {
  return detail::buildKernelOperator(map, particles, kernel, lengthScale, h2List, automaticM);
}
}  // namespace frach2
