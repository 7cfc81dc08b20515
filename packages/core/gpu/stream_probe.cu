// STREAM-style bandwidth probe in plain CUDA (no Kokkos): copy and triad over arrays of 1.5 GiB
// each, grid-stride loops at several block sizes, double and double2 accesses; prints GB/s
// (median of 10).  What the card can reach, against which h2_gpu_check's Kokkos probes and the
// apply's floor are read (benchmarks/gpu/README.md).   nvcc -O3 -arch=sm_90 stream_probe.cu
#include <cuda_runtime.h>
#include <algorithm>
#include <cstdio>
#include <vector>

__global__ void triad(double* __restrict__ a, const double* __restrict__ b, const double* __restrict__ c, long n) {
  for (long i = blockIdx.x * long(blockDim.x) + threadIdx.x; i < n; i += long(gridDim.x) * blockDim.x)
    a[i] = b[i] + 3.0 * c[i];
}
__global__ void triad2(double2* __restrict__ a, const double2* __restrict__ b, const double2* __restrict__ c, long n2) {
  for (long i = blockIdx.x * long(blockDim.x) + threadIdx.x; i < n2; i += long(gridDim.x) * blockDim.x) {
    const double2 x = b[i], y = c[i];
    a[i] = make_double2(x.x + 3.0 * y.x, x.y + 3.0 * y.y);
  }
}
__global__ void copy(double* __restrict__ a, const double* __restrict__ b, long n) {
  for (long i = blockIdx.x * long(blockDim.x) + threadIdx.x; i < n; i += long(gridDim.x) * blockDim.x) a[i] = b[i];
}

int main() {
  const long n = 3L * (1L << 30) / 16;  // 1.5 GiB of doubles per array
  double *a, *b, *c;
  if (cudaMalloc(&a, n * 8) || cudaMalloc(&b, n * 8) || cudaMalloc(&c, n * 8)) { std::printf("alloc failed\n"); return 1; }
  cudaMemset(b, 0, n * 8);
  cudaMemset(c, 0, n * 8);
  int sms = 0;
  cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, 0);
  cudaDeviceProp prop;
  cudaGetDeviceProperties(&prop, 0);
  std::printf("%s, %d SMs\n", prop.name, sms);
  cudaEvent_t e0, e1;
  cudaEventCreate(&e0);
  cudaEventCreate(&e1);
  auto time = [&](auto launch, double bytes) {
    std::vector<float> ms;
    for (int r = 0; r < 11; ++r) {
      cudaEventRecord(e0);
      launch();
      cudaEventRecord(e1);
      cudaEventSynchronize(e1);
      float t = 0;
      cudaEventElapsedTime(&t, e0, e1);
      if (r) ms.push_back(t);
    }
    std::sort(ms.begin(), ms.end());
    return bytes / (ms[ms.size() / 2] * 1e-3) / 1e9;
  };
  for (int bs : {256, 512, 1024})
    for (int wave : {1, 4, 16, 0}) {  // blocks = wave x SMs x (2048 / bs); 0: one thread per element
      const long blocks = wave ? long(wave) * sms * (2048 / bs) : (n + bs - 1) / bs;
      const int g = int(std::min(blocks, 2147483647L));
      const double tr = time([&] { triad<<<g, bs>>>(a, b, c, n); }, 24.0 * n);
      const double t2 = time([&] { triad2<<<g, bs>>>((double2*)a, (double2*)b, (double2*)c, n / 2); }, 24.0 * n);
      const double cp = time([&] { copy<<<g, bs>>>(a, b, n); }, 16.0 * n);
      std::printf("block %4d, grid %10d: triad %7.1f GB/s, triad double2 %7.1f GB/s, copy %7.1f GB/s\n", bs, g, tr, t2, cp);
    }
  std::printf("stream_probe: %s\n", cudaGetLastError() == cudaSuccess ? "OK" : cudaGetErrorString(cudaGetLastError()));
  return 0;
}
