cmake_minimum_required(VERSION 3.18)
project(FracH2 VERSION 0.1.0 LANGUAGES CXX)

# ---------------------------------------------------------------------------
# Options
# ---------------------------------------------------------------------------
option(FRACH2_ENABLE_TRILINOS "Build the Tpetra/Belos adapters and the frach2 application (needs Trilinos)" ON)
option(FRACH2_ENABLE_TESTS "Build the test suite (ctest)" ON)
option(FRACH2_ENABLE_BENCHMARKS "Build the benchmark programs" ON)
option(FRACH2_ENABLE_MPI_TESTS "Run the MPI tests on 1 and 2 ranks" ON)
option(FRACH2_ENABLE_CUDA "Engine-only mode: the standalone Kokkos has CUDA (ARCHITECTURE.md §7)" OFF)
option(FRACH2_ENABLE_GPU_CHECK "Engine-only mode: build packages/core/gpu (GPU vs host check)" OFF)
set(FRACH2_MPIEXEC_EXTRA_FLAGS "--allow-run-as-root;--oversubscribe" CACHE STRING
    "Extra flags passed to mpiexec by the MPI tests")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

include(GNUInstallDirs)
set(FRACH2_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/FracH2)
set(FRACH2_SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR})
# Where the high-precision reference CSVs live (tests read them at run time).
set(FRACH2_REFERENCE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/test/reference" CACHE PATH
    "Folder with the reference CSV files (kernel_G_reference.csv, ...)")

# ---------------------------------------------------------------------------
# Dependencies.  Kokkos comes from Trilinos (Debian: Serial backend) or, for the
# engine-only build (FRACH2_ENABLE_TRILINOS=OFF, e.g. CUDA), from a standalone Kokkos.
# ---------------------------------------------------------------------------
include(cmake/FracH2Dependencies.cmake)

if(FRACH2_ENABLE_TESTS)
  enable_testing()
  include(cmake/FracH2Testing.cmake)
endif()

add_subdirectory(packages/core)
add_subdirectory(packages/fracdiff)
if(NOT FRACH2_ENABLE_TRILINOS AND FRACH2_ENABLE_GPU_CHECK)
  add_subdirectory(packages/core/gpu)
endif()
if(FRACH2_ENABLE_TRILINOS)
  add_subdirectory(packages/tpetra)
  add_subdirectory(src)
  add_subdirectory(examples)
  add_subdirectory(docs)
  if(FRACH2_ENABLE_TESTS)
    add_subdirectory(test)
  endif()
endif()

# ---------------------------------------------------------------------------
# Package config: find_package(FracH2) from an outside project.
# ---------------------------------------------------------------------------
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/FracH2Config.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/FracH2Config.cmake
  INSTALL_DESTINATION ${FRACH2_INSTALL_CMAKEDIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/FracH2ConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(EXPORT FracH2Targets NAMESPACE FracH2:: DESTINATION ${FRACH2_INSTALL_CMAKEDIR})
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/FracH2Config.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/FracH2ConfigVersion.cmake
        DESTINATION ${FRACH2_INSTALL_CMAKEDIR})
