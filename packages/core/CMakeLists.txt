# packages/core: the H^2 engine on Kokkos (no Tpetra).  Target FracH2::core.
# A static library for the host-only parts (trees, block tree, PNG, memory queries,
# statistics); the device code (H2Matrix apply, interpolation build) is header-only
# templates on the Kokkos device so that the same headers compile with nvcc.
set(FRACH2_CORE_SOURCES
  src/FracH2_ClusterTree.cpp
  src/FracH2_BlockTree.cpp
  src/FracH2_Png.cpp
  src/FracH2_H2Stats.cpp
  src/FracH2_H2Matrix.cpp
  src/FracH2_H2MatrixHost.cpp
  src/FracH2_Memory.cpp
  src/FracH2_DeviceMatrix.cpp
  src/FracH2_TreePartition.cpp
  src/FracH2_HostParallel.cpp
  src/FracH2_HostBlas.cpp)
add_library(frach2_core STATIC ${FRACH2_CORE_SOURCES})
# The FFT operator on uniform grids (host only, Eigen's FFT; not part of the device library).
target_sources(frach2_core PRIVATE src/FracH2_ToeplitzGridOperator.cpp)
# Its circulant preconditioner (Preconditioner = Circulant): the same grids, the same FFT passes.
target_sources(frach2_core PRIVATE src/FracH2_CirculantPreconditioner.cpp)
target_include_directories(frach2_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/frach2>)
target_link_libraries(frach2_core PUBLIC frach2_kokkos Eigen3::Eigen ${CMAKE_DL_LIBS})  # (dl: loadDeviceMatrix)
add_library(FracH2::core ALIAS frach2_core)
set_target_properties(frach2_core PROPERTIES EXPORT_NAME core)
install(TARGETS frach2_core EXPORT FracH2Targets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
file(GLOB FRACH2_CORE_HEADERS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.hpp)
# Installed under include/frach2/ (#include <frach2/FracH2_...hpp>; include/frach2 is on the
# targets' path too): the headers the public API needs; not the implementation-only ones
# (test install_and_find_package checks the layout and builds an application against it).
# Not installed: the member definitions and kernels of the apply (compiled into this library for
# the host), the interpolation and compression builders (compiled into libfrach2_tpetra for the DD
# kernel and AnyKernel), the sampling and the iteration of the approximate inverse.
list(FILTER FRACH2_CORE_HEADERS EXCLUDE REGEX
     "FracH2_(H2Matrix_def|H2Apply|H2ApplyHost|H2BatchedApply|H2BlockKernels|H2Build|H2Compress|Compress(Core|Device|Distributed|Orthogonalize|Projection|Refinement|Truncation|Weights|Workspace)|BuildCompressedH2|CongruentBlocks|H2ErrorMeasurement|H2Slice|Chebyshev|H2Sampling[A-Za-z]*|Sampling[A-Za-z]*|Hyperpower|HierarchicalFactorization|LeafBlockScaling)\\.hpp$")
install(FILES ${FRACH2_CORE_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/frach2)

# Core tests may use the fracdiff kernels once that package provides them.
set(FRACH2_CORE_TEST_LIBS frach2_core)
# (packages/fracdiff is configured after core, so test for its sources, not its target.)
set(FRACH2_CORE_HAVE_FRACDIFF OFF)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/../fracdiff/src/FracH2_DDKernel.hpp AND
   EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/../fracdiff/src/FracH2_Kernels.hpp)
  file(READ ${CMAKE_CURRENT_SOURCE_DIR}/../fracdiff/CMakeLists.txt _fd_cmake)
  if(_fd_cmake MATCHES "add_library\\(frach2_fracdiff")
    list(APPEND FRACH2_CORE_TEST_LIBS frach2_fracdiff)
    set(FRACH2_CORE_HAVE_FRACDIFF ON)
  endif()
endif()
option(FRACH2_CORE_TESTS_USE_FRACDIFF "Core tests use fracdiff's DDKernel when available" ON)
if(NOT FRACH2_CORE_TESTS_USE_FRACDIFF)
  set(FRACH2_CORE_HAVE_FRACDIFF OFF)
  set(FRACH2_CORE_TEST_LIBS frach2_core)
endif()
find_package(ZLIB QUIET)

if(FRACH2_ENABLE_TESTS AND FRACH2_ENABLE_TRILINOS)
  # The CUDA operator library's source built against this (host) Kokkos, as a module for dlopen:
  # test/ runs frach2's Execution space = Cuda path through it (FracH2_DeviceMatrix.hpp) without
  # a GPU.  The engine's sources are compiled in (position-independent, hidden, like the real one).
  add_library(frach2_host_device_library MODULE gpu/FracH2_CudaOperatorLibrary.cpp ${FRACH2_CORE_SOURCES})
  target_include_directories(frach2_host_device_library PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(frach2_host_device_library PRIVATE frach2_kokkos Eigen3::Eigen ${CMAKE_DL_LIBS})
  set_target_properties(frach2_host_device_library PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
  target_link_options(frach2_host_device_library PRIVATE "-Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/gpu/cuda_operator.map")
endif()

if(FRACH2_ENABLE_TESTS)
  foreach(t core_tree core_host_parallel core_h2_apply core_h2_batched_apply core_h2_accuracy core_bad_input)
    frach2_add_gtest(${t} SOURCES test/${t}.cpp LIBS ${FRACH2_CORE_TEST_LIBS} LABELS core)
    target_include_directories(${t} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/test)
    if(FRACH2_CORE_HAVE_FRACDIFF)
      target_compile_definitions(${t} PRIVATE FRACH2_CORE_HAVE_FRACDIFF=1)
    endif()
  endforeach()
  # More pool threads than this machine's cores: the pool's scheduling, not the hardware's.
  set_tests_properties(core_host_parallel PROPERTIES ENVIRONMENT FRACH2_HOST_THREADS=3 TIMEOUT 120)
  # The same apply tests with the host's runtime ISA dispatch off (the baseline SSE2
  # kernels), so that both host paths are checked on a machine with AVX2/FMA.
  add_test(NAME core_h2_apply_generic_isa COMMAND core_h2_apply)
  set_tests_properties(core_h2_apply_generic_isa PROPERTIES LABELS core ENVIRONMENT FRACH2_HOST_ISA=generic)
  # ... and with AVX2 but not AVX-512 (the 256-bit panel kernels on a CPU that has both).
  add_test(NAME core_h2_apply_avx2_isa COMMAND core_h2_apply)
  set_tests_properties(core_h2_apply_avx2_isa PROPERTIES LABELS core ENVIRONMENT "FRACH2_HOST_ISA=avx2;FRACH2_HOST_THREADS=2")
  # The same apply tests through the apply's device (GPU) branches, run on the host.
  frach2_add_gtest(core_h2_apply_device_paths SOURCES test/core_h2_apply.cpp LIBS ${FRACH2_CORE_TEST_LIBS} LABELS core)
  target_include_directories(core_h2_apply_device_paths PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/test)
  target_compile_definitions(core_h2_apply_device_paths PRIVATE FRACH2_DEVICE_PATHS_ON_HOST=1)
  if(FRACH2_CORE_HAVE_FRACDIFF)
    target_compile_definitions(core_h2_apply_device_paths PRIVATE FRACH2_CORE_HAVE_FRACDIFF=1)
    frach2_add_gtest(core_h2_kernels SOURCES test/core_h2_kernels.cpp LIBS ${FRACH2_CORE_TEST_LIBS} LABELS core)
    target_include_directories(core_h2_kernels PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/test)
    target_compile_definitions(core_h2_kernels PRIVATE FRACH2_CORE_HAVE_FRACDIFF=1)
    # The FFT operator on uniform grids against the dense product and the H2 operator against it.
    frach2_add_gtest(core_toeplitz_grid SOURCES test/core_toeplitz_grid.cpp LIBS ${FRACH2_CORE_TEST_LIBS} LABELS core)
    target_include_directories(core_toeplitz_grid PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/test)
    # The circulant preconditioner against the dense circulant (Eigen), and its refusals.
    frach2_add_gtest(core_circulant SOURCES test/core_circulant.cpp LIBS ${FRACH2_CORE_TEST_LIBS} LABELS core)
    target_include_directories(core_circulant PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/test)
  endif()
  if(ZLIB_FOUND)
    target_link_libraries(core_tree PRIVATE ZLIB::ZLIB)
    target_compile_definitions(core_tree PRIVATE FRACH2_TEST_HAVE_ZLIB=1)
  endif()
endif()

if(FRACH2_ENABLE_BENCHMARKS)
  add_executable(frach2_bench_h2 bench/bench_h2.cpp)
  target_link_libraries(frach2_bench_h2 PRIVATE ${FRACH2_CORE_TEST_LIBS})
  target_include_directories(frach2_bench_h2 PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/test)
  if(FRACH2_CORE_HAVE_FRACDIFF)
    target_compile_definitions(frach2_bench_h2 PRIVATE FRACH2_CORE_HAVE_FRACDIFF=1)
    # The FFT operator beside the compressed H2 operator (benchmarks/fft.md).
    add_executable(frach2_bench_fft bench/bench_fft.cpp)
    target_link_libraries(frach2_bench_fft PRIVATE ${FRACH2_CORE_TEST_LIBS})
    # Circulant preconditioners of Case 2 steady with the exact FFT operator (benchmarks/circulant.md).
    add_executable(frach2_bench_circulant_preconditioner bench/bench_circulant_preconditioner.cpp)
    target_link_libraries(frach2_bench_circulant_preconditioner PRIVATE ${FRACH2_CORE_TEST_LIBS})
  endif()
endif()

# ---- The algebraic compression and the approximate inverse: tests and benchmarks.
# The tests are compiled as the library ships (no -march=native: the header-only compression
# and the inverse's Eigen code are instantiated in the user's translation units with the user's
# flags, so the tests check that build).  The benchmarks may use -march=native to show what a
# build for the machine gains (FRACH2_BENCH_NATIVE).
option(FRACH2_BENCH_NATIVE "Compile the compression/inverse benchmarks with -march=native" ON)
function(frach2_compress_target_options tgt)
  target_include_directories(${tgt} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/test)
  if(FRACH2_CORE_HAVE_FRACDIFF)
    target_compile_definitions(${tgt} PRIVATE FRACH2_CORE_HAVE_FRACDIFF=1)
  endif()
endfunction()
function(frach2_bench_native tgt)
  if(FRACH2_BENCH_NATIVE AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${tgt} PRIVATE -march=native)
  endif()
endfunction()
if(FRACH2_ENABLE_TESTS)
  frach2_add_gtest(core_h2_compress SOURCES test/core_h2_compress.cpp LIBS ${FRACH2_CORE_TEST_LIBS} LABELS core)
  frach2_compress_target_options(core_h2_compress)
  frach2_add_gtest(core_h2_sampling SOURCES test/core_h2_sampling.cpp LIBS ${FRACH2_CORE_TEST_LIBS} LABELS core)
  frach2_compress_target_options(core_h2_sampling)
  frach2_add_gtest(core_hyperpower SOURCES test/core_hyperpower.cpp LIBS ${FRACH2_CORE_TEST_LIBS} LABELS core)
  frach2_compress_target_options(core_hyperpower)
  frach2_add_gtest(core_hierarchical_factorization SOURCES test/core_hierarchical_factorization.cpp
                   LIBS ${FRACH2_CORE_TEST_LIBS} LABELS core)
  frach2_compress_target_options(core_hierarchical_factorization)
  frach2_add_gtest(core_skeleton_factorization SOURCES test/core_skeleton_factorization.cpp
                   LIBS ${FRACH2_CORE_TEST_LIBS} LABELS core)
  frach2_compress_target_options(core_skeleton_factorization)
endif()
if(FRACH2_ENABLE_BENCHMARKS AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_compress.cpp)
  add_executable(frach2_bench_compress bench/bench_compress.cpp)
  target_link_libraries(frach2_bench_compress PRIVATE ${FRACH2_CORE_TEST_LIBS})
  frach2_compress_target_options(frach2_bench_compress)
  frach2_bench_native(frach2_bench_compress)
  add_executable(frach2_bench_inverse bench/bench_inverse.cpp)
  target_link_libraries(frach2_bench_inverse PRIVATE ${FRACH2_CORE_TEST_LIBS} ${CMAKE_DL_LIBS})
  frach2_compress_target_options(frach2_bench_inverse)
  frach2_bench_native(frach2_bench_inverse)
endif()
