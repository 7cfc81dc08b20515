// The batched Householder QR (FracH2_BatchedQR.hpp) against Eigen's HouseholderQR: Q R = A,
// Q^T Q = I, R upper triangular and equal to Eigen's R (same sign convention), on a batch of
// matrices of mixed shapes (tall, square, wide, one column, empty, a zero column, rank-deficient).
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cstdint>
#include <random>
#include <vector>

#include "FracH2_BatchedQR.hpp"
#include "core_test_env.hpp"

namespace {

using Exec = Kokkos::DefaultHostExecutionSpace;
using Space = Kokkos::HostSpace;

struct Shape {
  int m, n;
};

}  // namespace

TEST(CoreBatchedQR, MatchesEigenOnMixedShapes) {
  const std::vector<Shape> shapes = {{1, 1}, {5, 3}, {3, 5}, {64, 10}, {200, 37}, {37, 37}, {100, 1},
                                     {0, 4}, {6, 0}, {40, 12}, {48, 16}, {9, 9}};
  const std::int64_t nb = static_cast<std::int64_t>(shapes.size());
  frach2::MatrixBatch<Space> batch;
  batch.offset = Kokkos::View<std::int64_t*, Space>("offset", nb);
  batch.rows = Kokkos::View<int*, Space>("rows", nb);
  batch.cols = Kokkos::View<int*, Space>("cols", nb);
  Kokkos::View<std::int64_t*, Space> toff("tau_offset", nb), qoff("q_offset", nb);
  std::int64_t total = 0, ttotal = 0, qtotal = 0;
  for (std::int64_t b = 0; b < nb; ++b) {
    batch.offset(b) = total;
    batch.rows(b) = shapes[b].m;
    batch.cols(b) = shapes[b].n;
    toff(b) = ttotal;
    qoff(b) = qtotal;
    const int p = std::min(shapes[b].m, shapes[b].n);
    total += std::int64_t(shapes[b].m) * shapes[b].n;
    ttotal += p;
    qtotal += std::int64_t(shapes[b].m) * p;
  }
  batch.data = Kokkos::View<double*, Space>("data", total);
  std::mt19937_64 gen(7);
  std::normal_distribution<double> N01;
  std::vector<Eigen::MatrixXd> original(nb);
  for (std::int64_t b = 0; b < nb; ++b) {
    const int m = shapes[b].m, n = shapes[b].n;
    Eigen::MatrixXd a(m, n);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < m; ++i) a(i, j) = N01(gen);
    if (b == 9 && n > 3) a.col(3).setZero();  // a zero column: tau = 0 there
    if (b == 10) a.rightCols(8) = a.leftCols(8) * Eigen::MatrixXd::Random(8, 8);  // rank 8 of 16
    original[b] = a;
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < m; ++i) batch.data(batch.offset(b) + std::int64_t(j) * m + i) = a(i, j);
  }
  Kokkos::View<double*, Space> tau("tau", std::max<std::int64_t>(ttotal, 1)), q("q", std::max<std::int64_t>(qtotal, 1));
  frach2::batchedHouseholderQR<Exec>(batch, tau, toff);
  frach2::batchedFormThinQ<Exec>(batch, tau, toff, q, qoff);
  Kokkos::fence();

  for (std::int64_t b = 0; b < nb; ++b) {
    const int m = shapes[b].m, n = shapes[b].n, p = std::min(m, n);
    if (p == 0) continue;
    Eigen::MatrixXd R = Eigen::MatrixXd::Zero(p, n), Q(m, p);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i <= std::min(j, p - 1); ++i) R(i, j) = batch.data(batch.offset(b) + std::int64_t(j) * m + i);
    for (int j = 0; j < p; ++j)
      for (int i = 0; i < m; ++i) Q(i, j) = q(qoff(b) + std::int64_t(j) * m + i);
    const Eigen::MatrixXd& A = original[b];
    const double scale = std::max(1.0, A.norm());
    EXPECT_LE((Q * R - A).norm(), 1e-14 * scale * std::sqrt(double(m) * n)) << "matrix " << b << ": " << m << " x " << n;
    EXPECT_LE((Q.transpose() * Q - Eigen::MatrixXd::Identity(p, p)).norm(), 1e-14 * p * std::sqrt(double(m)))
        << "matrix " << b;
    // Eigen's R (the same LAPACK sign convention): equal to rounding.
    Eigen::HouseholderQR<Eigen::MatrixXd> ref(A);
    const Eigen::MatrixXd Re = ref.matrixQR().topRows(p).triangularView<Eigen::Upper>();
    EXPECT_LE((R - Re).norm(), 1e-13 * scale) << "matrix " << b << ": R differs from Eigen's";
    for (int k = 0; k < p; ++k) {
      const double tk = tau(toff(b) + k);
      EXPECT_TRUE(tk == 0.0 || (tk >= 1.0 && tk <= 2.0)) << "matrix " << b << " tau_" << k << " = " << tk;
    }
  }
}

TEST(CoreBatchedQR, ShapeMismatchIsNamed) {
  frach2::MatrixBatch<Space> batch;
  batch.offset = Kokkos::View<std::int64_t*, Space>("offset", 2);
  batch.rows = Kokkos::View<int*, Space>("rows", 2);
  batch.cols = Kokkos::View<int*, Space>("cols", 1);
  batch.data = Kokkos::View<double*, Space>("data", 4);
  Kokkos::View<double*, Space> tau("tau", 2);
  Kokkos::View<std::int64_t*, Space> toff("tau_offset", 2);
  try {
    frach2::batchedHouseholderQR<Exec>(batch, tau, toff);
    FAIL() << "nothing thrown";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("2 offsets, 2 row counts, 1 column counts"), std::string::npos) << e.what();
  }
}
