// dmma_layout_probe.cu -- one warp's mma.sync.m8n8k4.f64 (DMMA) against a host product: the fragment
// layout that FracH2_H2BatchedApply.hpp's dmmaCall (and its host emulation, dmma884<32>) assumes:
// A(g, t) in lane 4 g + t, B(t, n) in lane 4 n + t, C(g, 2 t + e) element e of lane 4 g + t
// (g = lane / 4, t = lane % 4).  Built and run on the GPU machine by scripts/gpu/call-dmma.sh
// (nvcc -arch=sm_90); exit 0 and "OK" if the products agree exactly (small integers), 1 if not,
// 2 if no device.  With -arch below sm_80 the same function runs its shuffle fallback.
template <int LANES>
__device__ inline void dmma884(double (&c)[LANES][2], const double (&a)[LANES], const double (&b)[LANES]) {
#if defined(__CUDA_ARCH__)
#if __CUDA_ARCH__ >= 800
    asm volatile("mma.sync.aligned.m8n8k4.row.col.f64.f64.f64.f64 {%0, %1}, {%2}, {%3}, {%0, %1};\n"
                 : "+d"(c[0][0]), "+d"(c[0][1])
                 : "d"(a[0]), "d"(b[0]));
#else
    const int lane = static_cast<int>(threadIdx.x + blockDim.x * (threadIdx.y + blockDim.y * threadIdx.z)) % 32;
    const int g = lane >> 2, tq = lane & 3;
    for (int t = 0; t < 4; ++t) {
      const double at = __shfl_sync(0xffffffffu, a[0], 4 * g + t);
      const double b0 = __shfl_sync(0xffffffffu, b[0], 4 * (2 * tq) + t);
      const double b1 = __shfl_sync(0xffffffffu, b[0], 4 * (2 * tq + 1) + t);
      c[0][0] += at * b0;
      c[0][1] += at * b1;
    }
#endif
#endif
}
// A (8x4 row-major) B (4x8) -> C (8x8 row-major) by one warp
__global__ void k(const double* A, const double* B, double* C) {
  const int lane = threadIdx.x, g = lane >> 2, tq = lane & 3;
  double a[1] = {A[g * 4 + tq]}, b[1] = {B[tq * 8 + g]}, c[1][2] = {{0, 0}};
  dmma884<1>(c, a, b);
  C[g * 8 + 2 * tq] = c[0][0];
  C[g * 8 + 2 * tq + 1] = c[0][1];
}
#include <cstdio>
int main() {
  double hA[32], hB[32], hC[64], *dA, *dB, *dC;
  for (int i = 0; i < 32; ++i) { hA[i] = 1 + i; hB[i] = 0.5 * i - 3; }
  cudaMalloc(&dA, 256); cudaMalloc(&dB, 256); cudaMalloc(&dC, 512);
  cudaMemcpy(dA, hA, 256, cudaMemcpyHostToDevice); cudaMemcpy(dB, hB, 256, cudaMemcpyHostToDevice);
  k<<<1, 32>>>(dA, dB, dC);
  if (cudaMemcpy(hC, dC, 512, cudaMemcpyDeviceToHost) != cudaSuccess) { std::printf("no device\n"); return 2; }
  double err = 0;
  for (int i = 0; i < 8; ++i) for (int j = 0; j < 8; ++j) {
    double x = 0; for (int t = 0; t < 4; ++t) x += hA[i * 4 + t] * hB[t * 8 + j];
    err = err > __builtin_fabs(x - hC[i * 8 + j]) ? err : __builtin_fabs(x - hC[i * 8 + j]);
  }
  std::printf("max error %g %s\n", err, err == 0 ? "OK" : "FAIL");
  return err != 0;
}
