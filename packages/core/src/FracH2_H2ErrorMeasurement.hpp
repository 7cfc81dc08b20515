// FracH2_H2ErrorMeasurement.hpp -- the measured error of an H^2 matrix: its product with a
// random vector against direct kernel sums on sampled rows (O(rows x N) kernel evaluations),
// the check buildCompressedH2Matrix and the operator factory report next to the compression's
// bound, for the whole matrix and for a part of a distributed one.
#ifndef FRACH2_H2_ERROR_MEASUREMENT_HPP
#define FRACH2_H2_ERROR_MEASUREMENT_HPP

#include <cmath>
#include <cstdint>
#include <random>
#include <utility>
#include <vector>

#include <Kokkos_Core.hpp>

#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_H2Slice.hpp"  // partHatExchange
#include "FracH2_PartExchange.hpp"
#include "FracH2_TreePartition.hpp"

namespace frach2 {
namespace detail {
/// The rows an error check samples: all n if nrows >= n, else nrows drawn from g.
inline std::vector<std::int64_t> sampledRows(std::int64_t n, std::int64_t nrows, std::mt19937_64& g) {
  std::vector<std::int64_t> rows;
  if (nrows >= n) {
    for (std::int64_t i = 0; i < n; ++i) rows.push_back(i);
  } else {
    std::uniform_int_distribution<std::int64_t> ui(0, n - 1);
    for (std::int64_t q = 0; q < nrows; ++q) rows.push_back(ui(g));
  }
  return rows;
}
}  // namespace detail

/// Relative error of A against direct kernel sums on `nrows` sampled rows for a random
/// vector (input order).  Returns {error, rows used}.
template <class Device, class Kernel>
std::pair<double, std::int64_t> measureRelativeError(const H2Matrix<Device>& A, const Kernel& kernel,
                                                     const double* coords, std::int64_t n, int dim,
                                                     std::int64_t nrows, unsigned seed = 12345) {
  using exec = typename Device::execution_space;
  using mem = typename Device::memory_space;
  using MVd = typename H2Matrix<Device>::multivector_type;
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  MVd X("frach2::check_x", n, 1), Y("frach2::check_y", n, 1);
  auto Xh = Kokkos::create_mirror_view(X);
  for (std::int64_t i = 0; i < n; ++i) Xh(i, 0) = u(g);
  Kokkos::deep_copy(X, Xh);
  A.apply(X, Y);
  auto Yh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Y);
  const std::vector<std::int64_t> rows = detail::sampledRows(n, nrows, g);
  Kokkos::View<double*, mem> P("frach2::check_points", n * dim);
  {
    Kokkos::View<const double*, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>> ph(coords, n * dim);
    Kokkos::deep_copy(P, ph);
  }
  double num = 0, den = 0;
  for (std::int64_t i : rows) {
    double s = 0;
    auto kr = kernel;
    auto x = X;
    auto p = P;
    const std::int64_t ii = i;
    const int d = dim;
    Kokkos::parallel_reduce(
        "frach2::check_row", Kokkos::RangePolicy<exec>(0, n),
        KOKKOS_LAMBDA(const std::int64_t j, double& acc) { acc += kr(&p(ii * d), &p(j * d)) * x(j, 0); }, s);
    const double e = Yh(i, 0) - s;
    num += e * e;
    den += s * s;
  }
  return {den > 0 ? std::sqrt(num / den) : std::sqrt(num), static_cast<std::int64_t>(rows.size())};
}

/// measureRelativeError for a part of a distributed matrix (collective over `ex`): the same
/// random vector and rows on every part, the product by the parts' applies with their exchange,
/// each sampled row summed by its owner.
template <class Device, class Kernel>
std::pair<double, std::int64_t> measureRelativeErrorPart(const H2Matrix<Device>& A, const TreePartition& partition,
                                                         PartExchange& ex, const Kernel& kernel, const double* coords,
                                                         std::int64_t n, int dim, std::int64_t nrows,
                                                         unsigned seed = 12345) {
  using MVd = typename H2Matrix<Device>::multivector_type;
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> x(n);
  for (std::int64_t i = 0; i < n; ++i) x[i] = u(g);
  const auto& perm = A.clusterTree().perm();  // cluster position -> input index
  std::vector<std::int64_t> pos(n);
  MVd Xc("frach2::check_xc", n, 1), Z("frach2::check_z", n, 1);
  {
    auto Xh = Kokkos::create_mirror_view(Xc);
    for (std::int64_t c = 0; c < n; ++c) {
      Xh(c, 0) = x[perm[c]];
      pos[perm[c]] = c;
    }
    Kokkos::deep_copy(Xc, Xh);
  }
  A.multiplyClusterOrder(Xc, Z, partHatExchange(A, partition, ex));
  auto Zh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Z);
  const std::vector<std::int64_t> rows = detail::sampledRows(n, nrows, g);
  std::vector<double> sums(2, 0.0);  // the owners' num, den
  const TreeShare& sh = A.share();
  for (std::int64_t i : rows) {
    const std::int64_t c = pos[i];
    if (c < sh.point_begin || c >= sh.point_end) continue;
    double s = 0;
    for (std::int64_t j = 0; j < n; ++j) s += kernel(coords + i * dim, coords + j * dim) * x[j];
    const double e = Zh(c, 0) - s;
    sums[0] += e * e;
    sums[1] += s * s;
  }
  ex.sumAll(sums);
  return {sums[1] > 0 ? std::sqrt(sums[0] / sums[1]) : std::sqrt(sums[0]), static_cast<std::int64_t>(rows.size())};
}

}  // namespace frach2

#endif
