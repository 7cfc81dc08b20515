// h2_gpu_check_batched_qr.cpp -- frach2_h2_gpu_check --batched-qr (h2_gpu_check.cpp): the
// compression's per-node QRs as one device kernel, against the same kernel on the host.
//
// --batched-qr: instead of the check, frach2::batchedHouseholderQR + batchedFormThinQ (the
// compression's per-node QRs as one device kernel, issue 12 item 2) on --qr-count random
// matrices of --qr-shape, on the device and on the host from the same values: the median
// time of --reps (device) / --host-reps (host) runs, GFLOP/s, and the factors and Q of both
// (must agree to 1e-12 relative).
#include <Kokkos_Core.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <random>
#include <vector>

#include "FracH2_BatchedQR.hpp"
#include "FracH2_Memory.hpp"
#include "h2_gpu_check.hpp"

namespace h2_gpu_check {
namespace {
// --batched-qr (see the header).  Returns the number of failed expectations.
template <class Device>
struct QrBatch {
  using MS = typename Device::memory_space;
  frach2::MatrixBatch<MS> batch;
  Kokkos::View<double*, MS> tau, q;
  Kokkos::View<std::int64_t*, MS> toff, qoff;
};

template <class Device>
QrBatch<Device> makeQrBatch(const Options& o, const Kokkos::View<double*, Kokkos::HostSpace>& values) {
  using MS = typename Device::memory_space;
  QrBatch<Device> b;
  const std::int64_t nb = o.qr_count;
  const int p = std::min(o.qr_m, o.qr_n);
  b.batch.offset = Kokkos::View<std::int64_t*, MS>("offset", nb);
  b.batch.rows = Kokkos::View<int*, MS>("rows", nb);
  b.batch.cols = Kokkos::View<int*, MS>("cols", nb);
  b.toff = Kokkos::View<std::int64_t*, MS>("tau_offset", nb);
  b.qoff = Kokkos::View<std::int64_t*, MS>("q_offset", nb);
  auto off = Kokkos::create_mirror_view(b.batch.offset);
  auto rows = Kokkos::create_mirror_view(b.batch.rows);
  auto cols = Kokkos::create_mirror_view(b.batch.cols);
  auto toff = Kokkos::create_mirror_view(b.toff);
  auto qoff = Kokkos::create_mirror_view(b.qoff);
  for (std::int64_t i = 0; i < nb; ++i) {
    off(i) = i * o.qr_m * o.qr_n;
    rows(i) = o.qr_m;
    cols(i) = o.qr_n;
    toff(i) = i * p;
    qoff(i) = i * o.qr_m * p;
  }
  Kokkos::deep_copy(b.batch.offset, off);
  Kokkos::deep_copy(b.batch.rows, rows);
  Kokkos::deep_copy(b.batch.cols, cols);
  Kokkos::deep_copy(b.toff, toff);
  Kokkos::deep_copy(b.qoff, qoff);
  b.batch.data = Kokkos::View<double*, MS>("data", values.extent(0));
  b.tau = Kokkos::View<double*, MS>("tau", std::max<std::int64_t>(1, nb * p));
  b.q = Kokkos::View<double*, MS>("q", std::max<std::int64_t>(1, nb * o.qr_m * p));
  return b;
}

// The batch's QR and thin Q: median seconds over `reps` runs (each from the same values).
template <class Device>
double timeQr(QrBatch<Device>& b, const Kokkos::View<double*, Kokkos::HostSpace>& values, int reps) {
  using Exec = typename Device::execution_space;
  std::vector<double> t;
  for (int r = 0; r < std::max(1, reps); ++r) {
    Kokkos::deep_copy(b.batch.data, values);
    Kokkos::fence();
    const double t0 = now();
    frach2::batchedHouseholderQR<Exec>(b.batch, b.tau, b.toff);
    frach2::batchedFormThinQ<Exec>(b.batch, b.tau, b.toff, b.q, b.qoff);
    Kokkos::fence();
    t.push_back(now() - t0);
  }
  frach2::checkDeviceErrors("h2_gpu_check --batched-qr");
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

}  // namespace
int batchedQrRun(const Options& o) {
  const std::int64_t per = std::int64_t(o.qr_m) * o.qr_n;
  Kokkos::View<double*, Kokkos::HostSpace> values("values", std::max<std::int64_t>(1, per * o.qr_count));
  std::mt19937_64 gen(o.seed);
  std::normal_distribution<double> N01;
  for (std::size_t i = 0; i < values.extent(0); ++i) values(i) = N01(gen);
  const int p = std::min(o.qr_m, o.qr_n);
  // QR (2 m n^2 - 2 n^3 / 3) and the thin Q (2 m p^2 - 2 p^3 / 3 for m >= n), per matrix.
  const double flops = o.qr_count * (2.0 * o.qr_m * o.qr_n * double(p) - 2.0 * p * double(p) * p / 3.0 +
                                     2.0 * o.qr_m * double(p) * p - 2.0 * p * double(p) * p / 3.0);
  std::printf("batched-qr: device %s; %d matrices of %d x %d (%.1f MiB)\n", GpuDevice::execution_space::name(),
              o.qr_count, o.qr_m, o.qr_n, values.extent(0) * 8.0 / 1048576.0);
  auto dev = makeQrBatch<GpuDevice>(o, values);
  const double td = timeQr(dev, values, o.reps);
  auto host = makeQrBatch<HostDevice>(o, values);
  const double th = timeQr(host, values, o.host ? o.host_reps : 0);
  std::printf("[batched-qr] device %.6f s (%.1f GFLOP/s), host %s %.6f s (%.2f GFLOP/s)\n", td, flops / td * 1e-9,
              HostDevice::execution_space::name(), th, flops / th * 1e-9);
  auto rd = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), dev.batch.data);
  auto qd = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), dev.q);
  double dr = 0, nr = 0, dq = 0, nq = 0;
  for (std::size_t i = 0; i < rd.extent(0); ++i) {
    dr = std::max(dr, std::abs(rd(i) - host.batch.data(i)));
    nr = std::max(nr, std::abs(host.batch.data(i)));
  }
  for (std::size_t i = 0; i < qd.extent(0); ++i) {
    dq = std::max(dq, std::abs(qd(i) - host.q(i)));
    nq = std::max(nq, std::abs(host.q(i)));
  }
  const bool ok = nr > 0 && dr <= 1e-12 * nr && dq <= 1e-12 * std::max(nq, 1.0);
  std::printf("[batched-qr] device vs host: factors %.3e (max %.3g), Q %.3e: %s\n", dr, nr, dq, ok ? "OK" : "FAIL");
  std::printf("\nSUMMARY batched-qr %d x %dx%d | device %.6f s %.1f GFLOP/s | host %.6f s | diff %.2e\n", o.qr_count,
              o.qr_m, o.qr_n, td, flops / td * 1e-9, th, std::max(dr / nr, dq));
  std::printf("h2_gpu_check --batched-qr: %s\n", ok ? "OK" : "FAILED");
  return ok ? 0 : 1;
}

}  // namespace h2_gpu_check
