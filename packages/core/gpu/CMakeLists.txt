# packages/core/gpu: programs that run the engine on a CUDA Kokkos (engine-only mode,
# FRACH2_ENABLE_GPU_CHECK=ON; built by scripts/gpu/build-cuda.sh, ARCHITECTURE.md §7).
# CI compiles them (nvcc, no GPU); they run on the GPU machine through the device tool.
#
#   frach2_kokkos_cuda_smoke  the patched Kokkos itself (no FracH2 code)
#   frach2_h2_gpu_check       H2 construction + apply on Kokkos::Cuda vs Kokkos::Serial

add_executable(frach2_kokkos_cuda_smoke kokkos_cuda_smoke.cpp)
target_link_libraries(frach2_kokkos_cuda_smoke PRIVATE frach2_kokkos)

# The H2 check needs the engine (packages/core) and the DD kernel (packages/fracdiff).
if(NOT TARGET frach2_core OR NOT TARGET frach2_fracdiff)
  message(FATAL_ERROR "FRACH2_ENABLE_GPU_CHECK: targets frach2_core and frach2_fracdiff are required")
endif()
add_executable(frach2_h2_gpu_check h2_gpu_check.cpp)
target_link_libraries(frach2_h2_gpu_check PRIVATE frach2_core frach2_fracdiff)
