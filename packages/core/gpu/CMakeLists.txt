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
add_executable(frach2_h2_gpu_check h2_gpu_check.cpp)
target_link_libraries(frach2_h2_gpu_check PRIVATE frach2_core frach2_fracdiff)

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
  target_link_libraries(frach2_belos_gpu_check PRIVATE frach2_core frach2_fracdiff ${Belos_LIBRARIES}
                        ${Belos_TPL_LIBRARIES} ${_frach2_fortran_rt})
endif()
