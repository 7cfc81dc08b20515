# packages/core/gpu: programs that run the engine on a CUDA Kokkos (engine-only mode,
# FRACH2_ENABLE_GPU_CHECK=ON; built by scripts/gpu/build-cuda.sh, ARCHITECTURE.md §7).
# CI compiles them (nvcc, no GPU); they run on the GPU machine through the device tool.
#
#   frach2_kokkos_cuda_smoke  the patched Kokkos itself (no FracH2 code)
#   frach2_h2_gpu_check       H2 construction + apply on Kokkos::Cuda vs Kokkos::Serial
#   frach2_belos_gpu_check    Belos CG on the engine's Kokkos Views in device memory (only with
#                             FRACH2_BELOS_DIR: a Teuchos + Belos built from the Trilinos source,
#                             scripts/gpu/build-belos.sh; Debian's links its own host Kokkos)

add_executable(frach2_kokkos_cuda_smoke kokkos_cuda_smoke.cpp)
target_link_libraries(frach2_kokkos_cuda_smoke PRIVATE frach2_kokkos)

# The H2 check needs the engine (packages/core) and the DD kernel (packages/fracdiff).
if(NOT TARGET frach2_core OR NOT TARGET frach2_fracdiff)
  message(FATAL_ERROR "FRACH2_ENABLE_GPU_CHECK: targets frach2_core and frach2_fracdiff are required")
endif()
# One binary, its programs in sources of their own (h2_gpu_check.cpp lists them): the GPU scripts
# carry and run the one prebuilt executable.
add_executable(frach2_h2_gpu_check h2_gpu_check.cpp h2_gpu_check_interpolation.cpp h2_gpu_check_lean.cpp
               h2_gpu_check_inverse.cpp h2_gpu_check_bad_input.cpp h2_gpu_check_batched.cpp)
target_link_libraries(frach2_h2_gpu_check PRIVATE frach2_core frach2_fracdiff)
# The batched-GEMM apply's vendor call (FracH2_H2BatchedApply.hpp: H2Matrix<Cuda>'s apply of >= 16
# vectors): cuBLAS, with a CUDA Kokkos only, in frach2_cublas, which every CUDA program of the
# engine links.  Dynamically (the toolkit has no static cuBLAS here): libcublas.so.13 comes from
# the GPU machine's toolkit at run time (scripts/gpu/run-prepared.sh and run-frach2.sh find it).
if(FRACH2_ENABLE_CUDA)
  find_package(CUDAToolkit REQUIRED)
  add_library(frach2_cublas STATIC FracH2_BatchedGemmCublas.cpp)
  target_link_libraries(frach2_cublas PUBLIC frach2_core CUDA::cublas)
  set_target_properties(frach2_cublas PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_link_libraries(frach2_h2_gpu_check PRIVATE frach2_cublas)
endif()

# The compression's small dense algebra runs on the host through Eigen, which vectorises for the
# ISA it is compiled for: nvcc's host pass targets plain x86-64 (SSE2) unless told, much slower
# per core than AVX2/AVX-512 (benchmarks/gpu/README.md).  FRACH2_GPU_HOST_MARCH = e.g. x86-64-v3
# (AVX2 + FMA) or x86-64-v4 (AVX-512) for the GPU machine's CPU; scripts/gpu/run-prepared.sh
# picks the binary the CPU can run.  Empty (default): portable.
set(FRACH2_GPU_HOST_MARCH "" CACHE STRING "Host ISA (-march=) of the GPU programs' host code, e.g. x86-64-v3; empty: portable")
function(frach2_gpu_host_arch tgt)
  if(FRACH2_GPU_HOST_MARCH)
    target_compile_options(${tgt} PRIVATE -march=${FRACH2_GPU_HOST_MARCH})
  endif()
endfunction()
frach2_gpu_host_arch(frach2_h2_gpu_check)

set(FRACH2_BELOS_DIR "" CACHE PATH "Install prefix of a Teuchos + Belos without Kokkos (scripts/gpu/build-belos.sh)")
if(FRACH2_BELOS_DIR)
  unset(Belos_DIR CACHE)  # FRACH2_BELOS_DIR decides, also when it changes in an existing build
  find_package(Belos REQUIRED CONFIG PATHS "${FRACH2_BELOS_DIR}" NO_DEFAULT_PATH)
  add_executable(frach2_belos_gpu_check ${FRACH2_SOURCE_DIR}/packages/tpetra/bench/bench_belos_kokkos.cpp)
  target_include_directories(frach2_belos_gpu_check PRIVATE ${FRACH2_SOURCE_DIR}/packages/tpetra/src
                             ${Belos_INCLUDE_DIRS} ${Belos_TPL_INCLUDE_DIRS})
  # The reference BLAS / LAPACK are Fortran: their runtime linked statically too, so that the
  # binary runs on the GPU machine without libgfortran (gcc -print-file-name finds the archives).
  set(_frach2_fortran_rt)
  foreach(_lib libgfortran.a libquadmath.a)
    execute_process(COMMAND gcc -print-file-name=${_lib} OUTPUT_VARIABLE _path OUTPUT_STRIP_TRAILING_WHITESPACE)
    if(IS_ABSOLUTE "${_path}" AND EXISTS "${_path}")
      list(APPEND _frach2_fortran_rt "${_path}")
    endif()
  endforeach()
  if(TARGET frach2_cublas)
    target_link_libraries(frach2_belos_gpu_check PRIVATE frach2_cublas)
  endif()
  target_link_libraries(frach2_belos_gpu_check PRIVATE frach2_core frach2_fracdiff ${Belos_LIBRARIES}
                        ${Belos_TPL_LIBRARIES} ${_frach2_fortran_rt})
endif()

# libfrach2_cuda_operator.so: the H2 matrix on the GPU for frach2 itself (Operator/H2/Execution
# space = Cuda), loaded at run time by a frach2 built with Debian's host-only Trilinos
# (FracH2_DeviceMatrix.hpp says why).  The CUDA Kokkos and the engine are linked in and hidden:
# the library exports frach2_create_device_matrix and frach2_device_matrix_version alone (cuda_operator.map).  Needs
# position-independent code in Kokkos and the engine (scripts/gpu/build-cuda.sh sets it).
option(FRACH2_BUILD_CUDA_OPERATOR "Engine-only CUDA build: libfrach2_cuda_operator.so for frach2's Execution space = Cuda" ON)
if(FRACH2_BUILD_CUDA_OPERATOR)
  add_library(frach2_cuda_operator SHARED FracH2_CudaOperatorLibrary.cpp)
  target_link_libraries(frach2_cuda_operator PRIVATE frach2_core)
  if(TARGET frach2_cublas)
    target_link_libraries(frach2_cuda_operator PRIVATE frach2_cublas)
  endif()
  frach2_gpu_host_arch(frach2_cuda_operator)
  set_target_properties(frach2_core PROPERTIES POSITION_INDEPENDENT_CODE ON)  # (linked into a shared library;
  # the Kokkos it links must be PIC too: build-cuda.sh builds it so)
  set_target_properties(frach2_cuda_operator PROPERTIES POSITION_INDEPENDENT_CODE ON CXX_VISIBILITY_PRESET hidden
                        VISIBILITY_INLINES_HIDDEN ON)
  target_link_options(frach2_cuda_operator PRIVATE "-Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/cuda_operator.map"
                      "-Wl,--exclude-libs,ALL" "-Wl,--no-undefined")
endif()
