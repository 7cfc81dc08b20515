// core_toeplitz_grid.cpp -- the FFT operator on uniform grids (FracH2_ToeplitzGridOperator.hpp)
// against the dense product computed here from the kernel (every row at small N, sampled rows at
// Nx = 321), the compressed H^2 operator against it at Nx = 321 (the FFT as the reference), and
// every refusal by name.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numeric>
#include <random>
#include <string>

#include "FracH2_DDKernel.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_Kernels.hpp"
#include "FracH2_ParticleSet.hpp"
#include "FracH2_ToeplitzGridOperator.hpp"
#include "core_test_env.hpp"

using namespace frach2;

namespace {

using Device = Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>;
using MV = Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::HostSpace>;

std::vector<double> randomColumns(std::int64_t n, int nv, unsigned seed) {
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<double> x(static_cast<std::size_t>(n * nv));
  for (auto& v : x) v = u(gen);
  return x;
}

// y_i = sum_j k(x_i, x_j) V_j x_j on the given rows (column-major X, N x nv), in long double.
template <class K>
std::vector<double> directRows(const K& k, const ParticleSet& P, const std::vector<double>& X, int nv,
                               const std::vector<std::int64_t>& rows) {
  const std::int64_t n = P.size();
  std::vector<double> y(rows.size() * nv);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const double* xi = P.coords.data() + rows[r] * P.dim;
    std::vector<long double> acc(nv, 0.0L);
    for (std::int64_t j = 0; j < n; ++j) {
      const long double a = static_cast<long double>(k(xi, P.coords.data() + j * P.dim)) * P.volumes[j];
      for (int c = 0; c < nv; ++c) acc[c] += a * X[c * n + j];
    }
    for (int c = 0; c < nv; ++c) y[r * nv + c] = static_cast<double>(acc[c]);
  }
  return y;
}

std::vector<std::int64_t> allRows(std::int64_t n) {
  std::vector<std::int64_t> r(static_cast<std::size_t>(n));
  std::iota(r.begin(), r.end(), 0);
  return r;
}

// max over columns of max_i |y_i - ref_i| / max_i |ref_i| on the rows.
double maxRelativeError(const std::vector<double>& Y, std::int64_t n, int nv, const std::vector<double>& ref,
                        const std::vector<std::int64_t>& rows) {
  double worst = 0;
  for (int c = 0; c < nv; ++c) {
    double num = 0, den = 0;
    for (std::size_t r = 0; r < rows.size(); ++r) {
      num = std::max(num, std::abs(Y[c * n + rows[r]] - ref[r * nv + c]));
      den = std::max(den, std::abs(ref[r * nv + c]));
    }
    worst = std::max(worst, num / den);
  }
  return worst;
}

template <class K>
double fftVersusDense(const ParticleSet& P, const K& k, int nv) {
  const ToeplitzGridOperator A(P.coords.data(), P.volumes.data(), P.size(), P.dim, k);
  EXPECT_EQ(A.size(), P.size());
  const auto X = randomColumns(P.size(), nv, 5 + nv);
  std::vector<double> Y(X.size(), std::nan(""));
  A.apply(X.data(), P.size(), Y.data(), P.size(), nv);
  const auto rows = allRows(P.size());
  return maxRelativeError(Y, P.size(), nv, directRows(k, P, X, nv, rows), rows);
}

std::string thrownMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("wrong exception type: ") + e.what();
  }
  return "no exception";
}

// A kernel of x - y that does not say so.
struct UndeclaredKernel {
  static constexpr bool is_symmetric = true;
  double operator()(const double* x, const double* y) const { return std::exp(-(x[0] - y[0]) * (x[0] - y[0])); }
};
// A kernel that says it is translation invariant but is not.
struct LyingKernel {
  static constexpr bool is_symmetric = true;
  static constexpr bool is_translation_invariant = true;
  double operator()(const double* x, const double* y) const { return std::exp(-x[0] * x[0] - y[0] * y[0]); }
};
// A translation-invariant kernel that is not symmetric: the complex spectrum.
struct ShiftedGaussian {
  static constexpr bool is_symmetric = false;
  static constexpr bool is_translation_invariant = true;
  double operator()(const double* x, const double* y) const {
    const double a = x[0] - y[0] - 0.3, b = x[1] - y[1] + 0.1;
    return std::exp(-a * a - 2 * b * b);
  }
};
struct NaNKernel {
  static constexpr bool is_translation_invariant = true;
  double operator()(const double*, const double*) const { return std::nan(""); }
};

}  // namespace

TEST(ToeplitzGrid, MatchesTheDenseProductToRounding) {
  for (int nx : {21, 41}) {
    const ParticleSet P = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {nx, nx, 1});
    for (double alpha : {1.1, 1.9}) {
      const DDKernel<> k(2, alpha, 2 * P.spacing);
      for (int nv : {1, 4}) {
        const double err = fftVersusDense(P, k, nv);
        std::printf("Nx = %d, alpha = %.1f, %d vectors: max relative error %.2e\n", nx, alpha, nv, err);
        EXPECT_LT(err, 1e-13) << "Nx = " << nx << " alpha = " << alpha << " nv = " << nv;
      }
    }
  }
}

TEST(ToeplitzGrid, NonSquareCellAnd3DAnd1DGrids) {
  {  // 21 x 33 nodes on [-4, 4] x [-2, 3]: h_x != h_y
    const ParticleSet P = makeUniformGrid(2, {-4, -2, 0}, {4, 3, 0}, {21, 33, 1});
    const DDKernel<> k(2, 1.5, 2 * P.spacing);
    EXPECT_LT(fftVersusDense(P, k, 3), 1e-13);
  }
  {  // cell-centred
    const ParticleSet P = makeCellGrid(2, {-4, -4, 0}, {4, 4, 0}, {30, 30, 1});
    const DDKernel<> k(2, 1.5, 2 * P.spacing);
    EXPECT_LT(fftVersusDense(P, k, 2), 1e-13);
  }
  {  // 3D, three different n
    const ParticleSet P = makeUniformGrid(3, {-1, -1, -1}, {1, 1.5, 1}, {9, 11, 7});
    const DDKernel<> k(3, 1.5, 2 * P.spacing);
    EXPECT_LT(fftVersusDense(P, k, 2), 1e-13);
  }
  {  // 1D
    const ParticleSet P = makeUniformGrid(1, {-2, 0, 0}, {2, 0, 0}, {101, 1, 1});
    const DDKernel<> k(1, 1.2, 2 * P.spacing);
    EXPECT_LT(fftVersusDense(P, k, 1), 1e-13);
  }
  {  // another kernel (Gaussian) and a non-symmetric one (complex spectrum)
    const ParticleSet P = makeUniformGrid(2, {-2, -2, 0}, {2, 2, 0}, {25, 25, 1});
    const GaussianKernel g(2, 0.7);
    EXPECT_LT(fftVersusDense(P, g, 2), 1e-13);
    const ToeplitzGridOperator S(P.coords.data(), P.volumes.data(), P.size(), 2, ShiftedGaussian{});
    EXPECT_FALSE(S.realSpectrum());
    EXPECT_LT(fftVersusDense(P, ShiftedGaussian{}, 3), 1e-13);
  }
}

TEST(ToeplitzGrid, AnyPointOrderAndMemory) {
  ParticleSet P = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {41, 41, 1});
  std::vector<std::int64_t> perm(allRows(P.size()));
  std::shuffle(perm.begin(), perm.end(), std::mt19937_64(3));
  ParticleSet Q = P;
  for (std::int64_t i = 0; i < P.size(); ++i)
    for (int k = 0; k < 2; ++k) Q.coords[i * 2 + k] = P.coords[perm[i] * 2 + k];
  const DDKernel<> k(2, 1.5, 2 * P.spacing);
  EXPECT_LT(fftVersusDense(Q, k, 2), 1e-13);
  const ToeplitzGridOperator A(Q.coords.data(), Q.volumes.data(), Q.size(), 2, k);
  EXPECT_TRUE(A.realSpectrum());
  EXPECT_EQ(A.fftSize()[0], 81);  // 2 * 41 - 1 = 81 = 3^4
  EXPECT_EQ(A.fftSize()[1], 81);
  EXPECT_EQ(A.memoryBytes(), 81u * 81u * 8u + 41u * 41u * 8u);
  EXPECT_EQ(A.applyWorkBytes(), 81u * 81u * 16u);
  const double zero[2] = {0, 0};
  EXPECT_DOUBLE_EQ(A.diagonal(), k(zero, zero) * P.volumes[0]);
  EXPECT_EQ(ToeplitzGridOperator::fastSize(2561), 2592);
  EXPECT_EQ(ToeplitzGridOperator::fastSize(641), 648);
  EXPECT_EQ(ToeplitzGridOperator::fastSize(1), 1);
}

TEST(ToeplitzGrid, RefusesWhatIsNotAUniformGridByName) {
  const ParticleSet G = makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {11, 11, 1});
  const DDKernel<> k(2, 1.5, 2 * G.spacing);
  auto build = [&](const ParticleSet& P) {
    return [&P, &k] { ToeplitzGridOperator A(P.coords.data(), P.volumes.data(), P.size(), P.dim, k, "FFT test"); };
  };
  // the disk
  const ParticleSet D = makeDiskGrid(2, 1.0, 11);
  std::string m = thrownMessage(build(D));
  EXPECT_NE(m.find("FFT test: the " + std::to_string(D.size()) + " points are not a full uniform grid"), std::string::npos) << m;
  // a node missing
  ParticleSet missing = G;
  missing.coords.resize(missing.coords.size() - 2);
  missing.volumes.pop_back();
  m = thrownMessage(build(missing));
  EXPECT_NE(m.find("not a full uniform grid: their distinct coordinates span a 11 x 11 grid of 121 nodes"),
            std::string::npos) << m;
  // a node moved off the grid (the count still matches)
  ParticleSet moved = G;  // the column x = x_5 moved by 0.3 h: still 11 distinct x, off the nodes
  const double x5 = G.coords[2 * 5];
  for (std::int64_t i = 0; i < moved.size(); ++i)
    if (moved.coords[2 * i] == x5) moved.coords[2 * i] += 0.3 * G.spacing;
  m = thrownMessage(build(moved));
  EXPECT_NE(m.find("is not a node of the uniform"), std::string::npos) << m;
  // a node twice, another missing
  ParticleSet twice = G;
  twice.coords[2 * 5] = twice.coords[2 * 4];
  twice.coords[2 * 5 + 1] = twice.coords[2 * 4 + 1];
  m = thrownMessage(build(twice));
  EXPECT_NE(m.find("FFT test:"), std::string::npos) << m;
  EXPECT_NE(m.find("expected all the nodes of one uniform tensor grid"), std::string::npos) << m;
  // volumes not all equal
  ParticleSet vol = G;
  vol.volumes[7] *= 1.5;
  m = thrownMessage(build(vol));
  EXPECT_NE(m.find("FFT test: the volumes are not all equal (V_0 = 0.04, V_7 = 0.06)"), std::string::npos) << m;
  // no points, bad dimension, non-finite coordinates
  ParticleSet empty;
  empty.dim = 2;
  m = thrownMessage(build(empty));
  EXPECT_NE(m.find("FFT test: no points"), std::string::npos) << m;
  ParticleSet d4 = G;
  d4.dim = 4;
  m = thrownMessage([&] { ToeplitzGridOperator A(d4.coords.data(), d4.volumes.data(), 30, 4, k, "FFT test"); });
  EXPECT_NE(m.find("FFT test: dimension 4 (expected 1, 2 or 3)"), std::string::npos) << m;
  ParticleSet nonfinite = G;
  nonfinite.coords[9] = std::nan("");
  m = thrownMessage(build(nonfinite));
  EXPECT_NE(m.find("point 4 has a non-finite coordinate"), std::string::npos) << m;
  // kernels: undeclared, lying, not finite
  m = thrownMessage([&] { ToeplitzGridOperator A(G.coords.data(), G.volumes.data(), G.size(), 2, UndeclaredKernel{}, "FFT test"); });
  EXPECT_NE(m.find("FFT test: the kernel is not translation invariant (its type does not declare"), std::string::npos) << m;
  m = thrownMessage([&] { ToeplitzGridOperator A(G.coords.data(), G.volumes.data(), G.size(), 2, LyingKernel{}, "FFT test"); });
  EXPECT_NE(m.find("FFT test: the kernel is not translation invariant on this grid"), std::string::npos) << m;
  m = thrownMessage([&] { ToeplitzGridOperator A(G.coords.data(), G.volumes.data(), G.size(), 2, NaNKernel{}, "FFT test"); });
  EXPECT_NE(m.find("FFT test: the kernel is not finite"), std::string::npos) << m;
  // apply's arguments
  const ToeplitzGridOperator A(G.coords.data(), G.volumes.data(), G.size(), 2, k, "FFT test");
  std::vector<double> x(G.size()), y(G.size());
  m = thrownMessage([&] { A.apply(x.data(), 10, y.data(), G.size(), 1); });
  EXPECT_NE(m.find("FFT test::apply: leading dimension 10 < N = 121"), std::string::npos) << m;
}

// Nx = 321 (N = 103,041): the FFT against direct sums on sampled rows, then the compressed H^2
// operator (frach2's defaults m = 10, eta 0.8, minimum gap 4 s; eps = 1e-6, the transient cap)
// against the FFT on every row: within its tolerance.
TEST(ToeplitzGrid, ReferenceForTheH2OperatorAtNx321) {
  const int nx = 321;
  const ParticleSet P = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {nx, nx, 1});
  const std::int64_t n = P.size();
  const double s = 2 * P.spacing;
  const DDKernel<> k(2, 1.5, s);
  auto t0 = std::chrono::steady_clock::now();
  const ToeplitzGridOperator F(P.coords.data(), P.volumes.data(), n, 2, k);
  const int nv = 2;
  const auto X = randomColumns(n, nv, 11);
  std::vector<double> Yf(X.size());
  F.apply(X.data(), n, Yf.data(), n, nv);
  const double tFFT = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::vector<std::int64_t> rows;
  for (std::int64_t i = 0; i < n; i += n / 48) rows.push_back(i);
  rows.push_back(n / 2);  // the centre
  const double errFFT = maxRelativeError(Yf, n, nv, directRows(k, P, X, nv, rows), rows);
  std::printf("Nx = %d: FFT build + apply %.2f s, vs direct sums on %zu rows %.2e\n", nx, tFFT, rows.size(), errFFT);
  EXPECT_LT(errFFT, 1e-13);

  H2Params hp;
  hp.min_gap = 4 * s;
  CompressionParams cp;
  cp.eps = 1e-6;
  cp.print_warning = false;
  CompressionStats st;
  t0 = std::chrono::steady_clock::now();
  const auto H = buildCompressedH2Matrix<Device>(P.coords.data(), n, 2, k, hp, cp, &st);
  MV Xv("X", n, nv), Yh("Y", n, nv);
  for (int c = 0; c < nv; ++c)
    for (std::int64_t i = 0; i < n; ++i) Xv(i, c) = X[c * n + i] * P.volumes[i];
  H.apply(Xv, Yh);
  const double tH2 = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (int c = 0; c < nv; ++c) {
    double num = 0, den = 0;
    for (std::int64_t i = 0; i < n; ++i) {
      num += (Yh(i, c) - Yf[c * n + i]) * (Yh(i, c) - Yf[c * n + i]);
      den += Yf[c * n + i] * Yf[c * n + i];
    }
    const double err = std::sqrt(num / den);
    std::printf("H2 (eps 1e-6, %.1f s): relative error against the FFT on all %lld rows %.2e (its own 64-row "
                "estimate %.2e)\n", tH2, static_cast<long long>(n), err, st.measured_error);
    EXPECT_LT(err, cp.eps) << "column " << c;
    EXPECT_GT(err, 1e-12) << "the H2 operator is compressed: it cannot be exact";
  }
}

// Nx = 641 and 1,281 (N = 1,640,961): the FFT against direct sums on sampled rows, 2 vectors
// (the reference at the sizes where no dense product fits: 21 TB at 1,281).
TEST(ToeplitzGrid, ExactOnSampledRowsUpToNx1281) {
  for (int nx : {641, 1281}) {
    const ParticleSet P = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {nx, nx, 1});
    const std::int64_t n = P.size();
    const DDKernel<> k(2, 1.9, 2 * P.spacing);
    const ToeplitzGridOperator F(P.coords.data(), P.volumes.data(), n, 2, k);
    const int nv = 2;
    const auto X = randomColumns(n, nv, 13);
    std::vector<double> Y(X.size());
    const auto t0 = std::chrono::steady_clock::now();
    F.apply(X.data(), n, Y.data(), n, nv);
    const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::vector<std::int64_t> rows = {0, n - 1, n / 2, nx - 1};
    for (std::int64_t i = 1; rows.size() < 16; ++i) rows.push_back((i * 1000003) % n);
    const double err = maxRelativeError(Y, n, nv, directRows(k, P, X, nv, rows), rows);
    std::printf("Nx = %d: apply (2 vectors) %.2f s, vs direct sums on %zu rows %.2e\n", nx, t, rows.size(), err);
    EXPECT_LT(err, 1e-13) << "Nx = " << nx;
  }
}
