# packages/tpetra: Tpetra::Operator adapters, preconditioners, Belos glue.
# Target FracH2::tpetra.  Tpetra/Belos headers stay in these few translation units.
add_library(frach2_tpetra
  src/FracH2_TpetraOperators.cpp
  src/FracH2_PreconditionerChoice.cpp
  src/FracH2_NearFieldPreconditioners.cpp
  src/FracH2_CollectiveStage.cpp
  src/FracH2_BelosSolve.cpp
  src/FracH2_KernelOperatorDD.cpp
  src/FracH2_KernelOperatorAny.cpp)
target_include_directories(frach2_tpetra PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/frach2>)
target_link_libraries(frach2_tpetra PUBLIC frach2_core frach2_fracdiff frach2_trilinos)
add_library(FracH2::tpetra ALIAS frach2_tpetra)
set_target_properties(frach2_tpetra PROPERTIES EXPORT_NAME tpetra)
install(TARGETS frach2_tpetra EXPORT FracH2Targets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
file(GLOB FRACH2_TPETRA_HEADERS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.hpp)
# Installed under include/frach2/ (#include <frach2/FracH2_...hpp>; include/frach2 is on the
# targets' path too): the headers the public API needs; not the implementation-only ones
# (test install_and_find_package checks the layout and builds an application against it).
list(FILTER FRACH2_TPETRA_HEADERS EXCLUDE REGEX "(_def|FracH2_BelosKokkos)\\.hpp$")
install(FILES ${FRACH2_TPETRA_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/frach2)

if(FRACH2_ENABLE_TESTS)
  add_subdirectory(test)
endif()
if(FRACH2_ENABLE_BENCHMARKS)
  # The distributed operator on P ranks (benchmarks/mpi/README.md).
  add_executable(frach2_bench_mpi bench/bench_mpi.cpp)
  target_link_libraries(frach2_bench_mpi PRIVATE frach2_tpetra)
  # Belos CG on the engine's Kokkos Views, the host side of frach2_belos_gpu_check.
  add_executable(frach2_bench_belos_kokkos bench/bench_belos_kokkos.cpp)
  target_link_libraries(frach2_bench_belos_kokkos PRIVATE frach2_tpetra)
endif()

# The FFT operator (Operator/Type = FFT) and the circulant preconditioner (Preconditioner =
# Circulant) on uniform grids: their one Tpetra adapter's instantiations.
target_sources(frach2_tpetra PRIVATE src/FracH2_GridFFTOperator.cpp)
