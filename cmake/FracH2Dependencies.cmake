# Finds FracH2's dependencies and defines the interface target FracH2::kokkos
# (Kokkos core + containers, with include directories that exist).
#
# Trilinos mode (default): Debian's Trilinos 13.2.  Its Kokkos::kokkos target points at
# a non-existent include directory (ARCHITECTURE.md §6), so we wrap the trilinos_kokkos*
# libraries ourselves and add ${Trilinos_INCLUDE_DIRS}.
# Engine-only mode (FRACH2_ENABLE_TRILINOS=OFF): a standalone Kokkos (e.g. CUDA) found
# with find_package(Kokkos); CUDAToolkit first, as CMake >= 4 needs (ARCHITECTURE.md §7).

find_package(Eigen3 3.3 REQUIRED NO_MODULE)

add_library(frach2_kokkos INTERFACE)
if(FRACH2_ENABLE_TRILINOS)
  find_package(MPI REQUIRED COMPONENTS CXX)
  # (No KokkosKernels: FracH2 calls none of it; the engine also builds on the GPU machine against a
  # standalone Kokkos core, where there is none.  Tpetra brings it for its own use.)
  find_package(Trilinos REQUIRED COMPONENTS Teuchos Kokkos Tpetra Belos Ifpack2 MueLu)
  message(STATUS "FracH2: Trilinos ${Trilinos_VERSION} from ${Trilinos_DIR}")
  target_include_directories(frach2_kokkos SYSTEM INTERFACE ${Trilinos_INCLUDE_DIRS})
  target_link_libraries(frach2_kokkos INTERFACE trilinos_kokkoscontainers trilinos_kokkoscore)
  # The Tpetra/Belos stack used by packages/tpetra and src/.
  add_library(frach2_trilinos INTERFACE)
  target_include_directories(frach2_trilinos SYSTEM INTERFACE ${Trilinos_INCLUDE_DIRS})
  target_link_libraries(frach2_trilinos INTERFACE ${Trilinos_LIBRARIES} MPI::MPI_CXX frach2_kokkos)
  install(TARGETS frach2_trilinos EXPORT FracH2Targets)
else()
  if(FRACH2_ENABLE_CUDA)
    # Before Kokkos: Kokkos 3.4's config needs CUDA::cuda_driver etc. under CMake >= 4.
    find_package(CUDAToolkit REQUIRED)
  endif()
  find_package(Kokkos REQUIRED)
  message(STATUS "FracH2: standalone Kokkos ${Kokkos_VERSION} from ${Kokkos_DIR}")
  if(FRACH2_ENABLE_CUDA)
    kokkos_check(DEVICES CUDA)  # fails at configure time if this Kokkos has no CUDA
    if(NOT CMAKE_CXX_COMPILER MATCHES "nvcc_wrapper")
      message(WARNING "FracH2: a CUDA Kokkos wants CMAKE_CXX_COMPILER=<kokkos>/bin/nvcc_wrapper "
                      "(now ${CMAKE_CXX_COMPILER})")
    endif()
  endif()
  target_link_libraries(frach2_kokkos INTERFACE Kokkos::kokkos)
endif()
install(TARGETS frach2_kokkos EXPORT FracH2Targets)
add_library(FracH2::kokkos ALIAS frach2_kokkos)
