// FracH2_H2MatrixHost.cpp -- the host's H2 matrix (Kokkos' default host execution space), compiled
// once into libfrach2_core: applications and the adapters link it (FracH2_H2Matrix.hpp declares it
// extern), so that the apply's kernels and thread pool stay out of the installed headers.
#include "FracH2_H2Matrix_def.hpp"

namespace frach2 {
template class H2Matrix<Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>>;
template void requireFiniteValues(
    const H2Matrix<Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>>& A, const std::string& what);
}  // namespace frach2
