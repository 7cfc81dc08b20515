# packages/fracdiff: kernels, particle sets, fundamental solution.  Target FracH2::fracdiff.
#
# The kernel headers (FracH2_Kernels.hpp, FracH2_DDKernel.hpp) are device-callable and compile
# against any Kokkos (engine-only CUDA build included); the .cpp files are host code.
add_library(frach2_fracdiff STATIC
  src/FracH2_DDKernel.cpp
  src/FracH2_Kernels.cpp
  src/FracH2_FundamentalSolution.cpp
  src/FracH2_ParticleSet.cpp)
target_include_directories(frach2_fracdiff PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/frach2>)
target_link_libraries(frach2_fracdiff PUBLIC frach2_kokkos)
add_library(FracH2::fracdiff ALIAS frach2_fracdiff)
set_target_properties(frach2_fracdiff PROPERTIES EXPORT_NAME fracdiff)
install(TARGETS frach2_fracdiff EXPORT FracH2Targets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
file(GLOB FRACH2_FRACDIFF_HEADERS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.hpp)
# Installed under include/frach2/ (#include <frach2/FracH2_...hpp>; include/frach2 is on the
# targets' path too): the headers the public API needs; not the implementation-only ones
# (test install_and_find_package checks the layout and builds an application against it).
list(FILTER FRACH2_FRACDIFF_HEADERS EXCLUDE REGEX "FracH2_FormatNumber\\.hpp$")
install(FILES ${FRACH2_FRACDIFF_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/frach2)

if(FRACH2_ENABLE_TESTS)
  # GSL (optional) is only an independent cross-check of M(a, b, -x) in d = 1 and 3.
  find_package(GSL QUIET)
  frach2_add_gtest(fracdiff_kernels_test
    SOURCES test/fracdiff_kernels_test.cpp
    LIBS frach2_fracdiff Eigen3::Eigen $<$<BOOL:${GSL_FOUND}>:GSL::gsl>
    LABELS fracdiff)
  if(GSL_FOUND)
    target_compile_definitions(fracdiff_kernels_test PRIVATE FRACH2_HAVE_GSL=1)
  endif()
  frach2_add_gtest(fracdiff_fundamental_test
    SOURCES test/fracdiff_fundamental_test.cpp
    LIBS frach2_fracdiff
    LABELS fracdiff)
  frach2_add_gtest(fracdiff_particles_test
    SOURCES test/fracdiff_particles_test.cpp
    LIBS frach2_fracdiff
    LABELS fracdiff)
endif()

if(FRACH2_ENABLE_BENCHMARKS)
  add_executable(frach2_bench_kernel bench/bench_kernel.cpp)
  target_link_libraries(frach2_bench_kernel PRIVATE frach2_fracdiff)
endif()
