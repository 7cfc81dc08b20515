// core_circulant.cpp -- the circulant preconditioner (FracH2_CirculantPreconditioner.hpp) against
// an explicitly formed dense circulant: its first column from the definitions written out here
// (Strang: the Toeplitz entries t(j) wrapped; T. Chan: the mean of T_m's wrapped diagonals), the
// dense M x M circulant C solved with Eigen, P^{-1} X = R C^{-1} R^T X, in 1D, 2D and 3D, 1 and 4
// (and 3) vectors, both types and both sizes, points in a shuffled order; and every refusal.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>
#include <random>
#include <string>

#include "FracH2_CirculantPreconditioner.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_ParticleSet.hpp"
#include "core_test_env.hpp"

using namespace frach2;

namespace {

ParticleSet shuffled(ParticleSet P, unsigned seed) {
  std::vector<std::int64_t> perm(static_cast<std::size_t>(P.size()));
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), std::mt19937(seed));
  ParticleSet Q = P;
  for (std::int64_t i = 0; i < P.size(); ++i) {
    for (int k = 0; k < P.dim; ++k) Q.coords[i * P.dim + k] = P.coords[perm[i] * P.dim + k];
    Q.volumes[i] = P.volumes[perm[i]];
  }
  return Q;
}

struct Reference {
  std::array<std::int64_t, 3> m{{1, 1, 1}};
  Eigen::MatrixXd C;  // the dense circulant, M x M, index i0 + m0 (i1 + m1 i2)
};

// The dense circulant of -A = -K V of type `type` and size m on a grid of spacing h.
template <class K>
Reference denseCirculant(const K& k, double V, const std::array<double, 3>& h, const std::array<std::int64_t, 3>& m,
                         int dim, CirculantType type) {
  auto t = [&](const std::array<std::int64_t, 3>& w) {  // the Toeplitz entry of offset w
    const double x[3] = {w[0] * h[0], w[1] * h[1], w[2] * h[2]}, zero[3] = {0, 0, 0};
    return -k(x, zero) * V;
  };
  const std::int64_t M = m[0] * m[1] * m[2];
  auto unpack = [&](std::int64_t i) {
    return std::array<std::int64_t, 3>{{i % m[0], (i / m[0]) % m[1], i / (m[0] * m[1])}};
  };
  std::vector<double> c(static_cast<std::size_t>(M), 0.0);
  for (std::int64_t jj = 0; jj < M; ++jj) {
    const auto j = unpack(jj);
    if (type == CirculantType::TChan) {
      // The mean of T_m over the wrapped diagonal j: (1/M) sum_i T_m((i + j) mod m, i).
      double s = 0;
      for (std::int64_t ii = 0; ii < M; ++ii) {
        const auto i = unpack(ii);
        std::array<std::int64_t, 3> w;
        for (int a = 0; a < 3; ++a) w[a] = (i[a] + j[a]) % m[a] - i[a];
        s += t(w);
      }
      c[jj] = s / static_cast<double>(M);
    } else {
      // Strang: j wrapped to the central offsets (-m/2, m/2]; at j = m/2 (even m) the mean of
      // the two candidates.
      double s = 0;
      int count = 0;
      for (int mask = 0; mask < 8; ++mask) {
        std::array<std::int64_t, 3> w;
        bool ok = true;
        for (int a = 0; a < 3; ++a) {
          w[a] = (mask >> a & 1) ? j[a] - m[a] : j[a];
          if ((mask >> a & 1) && j[a] == 0) ok = false;
          if (2 * std::abs(w[a]) > m[a]) ok = false;
        }
        if (ok) {
          s += t(w);
          ++count;
        }
      }
      c[jj] = s / count;
    }
  }
  Reference r;
  r.m = m;
  r.C.resize(M, M);
  for (std::int64_t a = 0; a < M; ++a)
    for (std::int64_t b = 0; b < M; ++b) {
      const auto i = unpack(a), j = unpack(b);
      std::int64_t idx = 0, scale = 1;
      for (int q = 0; q < 3; ++q) {
        idx += ((i[q] - j[q] + m[q]) % m[q]) * scale;
        scale *= m[q];
      }
      r.C(a, b) = c[idx];
    }
  (void)dim;
  return r;
}

void checkAgainstDense(const ParticleSet& grid, double alpha, CirculantType type, CirculantSize size) {
  const DDKernel<> k(grid.dim, alpha, 2 * grid.spacing);
  const ParticleSet P = shuffled(grid, 17);
  const UniformGridShape g = findUniformGrid(P.coords.data(), P.volumes.data(), P.size(), P.dim, "test");
  std::array<std::int64_t, 3> m = g.n;
  if (size == CirculantSize::Smooth)
    for (int a = 0; a < P.dim; ++a) m[a] = ToeplitzGridOperator::fastSize(g.n[a]);
  const Reference ref = denseCirculant(k, P.volumes[0], g.h, m, P.dim, type);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(ref.C);
  const std::string label = "dim " + std::to_string(P.dim) + " n " + std::to_string(P.size()) + " " +
                            circulantTypeName(type) + " " + circulantSizeName(size);
  // Strang's circulant of a coarse grid may be indefinite: then it must be refused, and only then.
  std::unique_ptr<CirculantPreconditioner> made;
  try {
    made.reset(new CirculantPreconditioner(P.coords.data(), P.volumes.data(), P.size(), P.dim, k, type, size));
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("non-positive eigenvalue"), std::string::npos) << e.what();
    EXPECT_LE(es.eigenvalues().minCoeff(), 1e-12 * es.eigenvalues().maxCoeff()) << label << ": " << e.what();
    return;
  }
  const CirculantPreconditioner& pc = *made;
  ASSERT_EQ(pc.circulantSize(), m);
  EXPECT_GT(es.eigenvalues().minCoeff(), 0.0) << label;
  EXPECT_NEAR(pc.minEigenvalue(), es.eigenvalues().minCoeff(), 1e-10 * es.eigenvalues().maxCoeff());
  EXPECT_NEAR(pc.maxEigenvalue(), es.eigenvalues().maxCoeff(), 1e-10 * es.eigenvalues().maxCoeff());
  const Eigen::MatrixXd Cinv = ref.C.inverse();
  const std::int64_t n = P.size();
  for (int nv : {1, 3, 4}) {
    std::mt19937_64 gen(nv);
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<double> X(static_cast<std::size_t>(n * nv)), Y(X.size(), 7.0);
    for (auto& v : X) v = u(gen);
    pc.apply(X.data(), n, Y.data(), n, nv);
    // R C^{-1} R^T X: point p sits at circulant index i0 + m0 (i1 + m1 i2) of its grid index.
    std::vector<std::int64_t> pos(static_cast<std::size_t>(n));
    for (std::int64_t p = 0; p < n; ++p) {
      std::int64_t gi = g.gridIndex[p];
      const std::int64_t i0 = gi % g.n[0], i1 = (gi / g.n[0]) % g.n[1], i2 = gi / (g.n[0] * g.n[1]);
      pos[p] = i0 + m[0] * (i1 + m[1] * i2);
    }
    double err = 0, ref2 = 0;
    for (int c = 0; c < nv; ++c) {
      Eigen::VectorXd x = Eigen::VectorXd::Zero(ref.C.rows());
      for (std::int64_t p = 0; p < n; ++p) x(pos[p]) = X[c * n + p];
      const Eigen::VectorXd y = Cinv * x;
      for (std::int64_t p = 0; p < n; ++p) {
        err = std::max(err, std::abs(Y[c * n + p] - y(pos[p])));
        ref2 = std::max(ref2, std::abs(y(pos[p])));
      }
    }
    EXPECT_LE(err, 1e-9 * ref2) << label << " nv " << nv;
  }
}

template <class F>
std::string thrownMessage(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("wrong exception type: ") + e.what();
  }
  return "no exception";
}

struct GaussianKernel {  // -A = -K V negative definite: every circulant eigenvalue < 0
  static constexpr bool is_translation_invariant = true;
  double operator()(const double* x, const double* y) const {
    const double a = x[0] - y[0], b = x[1] - y[1];
    return std::exp(-a * a - b * b);
  }
};
struct ShiftedGaussian {  // translation invariant, not symmetric
  static constexpr bool is_translation_invariant = true;
  double operator()(const double* x, const double* y) const {
    const double a = x[0] - y[0] - 0.3, b = x[1] - y[1] + 0.1;
    return -std::exp(-a * a - 2 * b * b);
  }
};
struct LyingKernel {
  static constexpr bool is_translation_invariant = true;
  double operator()(const double* x, const double* y) const { return -std::exp(-x[0] * x[0] - y[0] * y[0]); }
};
struct NaNKernel {
  static constexpr bool is_translation_invariant = true;
  double operator()(const double*, const double*) const { return std::nan(""); }
};
struct UndeclaredKernel {
  double operator()(const double* x, const double* y) const { return -std::exp(-(x[0] - y[0]) * (x[0] - y[0])); }
};

}  // namespace

TEST(Circulant, MatchesTheDenseCirculant2D) {
  // 13: sizes 13 and 15; 15: 15 (Strang positive definite at both, alpha 1.1 ... 1.9); 8: even.
  for (int nx : {13, 15, 8})
    for (double alpha : {1.1, 1.9})
      for (auto type : {CirculantType::Strang, CirculantType::TChan})
        for (auto size : {CirculantSize::Grid, CirculantSize::Smooth})
          checkAgainstDense(makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {nx, nx, 1}), alpha, type, size);
  // a rectangular grid (sizes 12 x 8 when smooth)
  for (auto type : {CirculantType::Strang, CirculantType::TChan})
    checkAgainstDense(makeUniformGrid(2, {-4, -2, 0}, {4, 2, 0}, {11, 7, 1}), 1.5, type, CirculantSize::Smooth);
}

TEST(Circulant, MatchesTheDenseCirculant1DAnd3D) {
  for (auto type : {CirculantType::Strang, CirculantType::TChan})
    for (auto size : {CirculantSize::Grid, CirculantSize::Smooth}) {
      checkAgainstDense(makeUniformGrid(1, {-4, 0, 0}, {4, 0, 0}, {13, 1, 1}), 1.5, type, size);
      checkAgainstDense(makeUniformGrid(3, {-2, -2, -2}, {2, 2, 2}, {7, 3, 4}), 1.9, type, size);
    }
}

TEST(Circulant, StrangWithGridSizeCopiesTheCentralDiagonals) {
  // m = n odd: C's first column holds -A's own entries t(j) for |j| <= (n-1)/2 exactly.
  const ParticleSet P = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {13, 13, 1});
  const DDKernel<> k(2, 1.5, 2 * P.spacing);
  const CirculantPreconditioner pc(P.coords.data(), P.volumes.data(), P.size(), 2, k, CirculantType::Strang,
                                   CirculantSize::Grid);
  // P^{-1} C e_0 = e_0 with C e_0 the first column: apply to that column.
  std::vector<double> col(static_cast<std::size_t>(P.size())), y(col.size());
  const double* x0 = P.coords.data();  // point 0 is the grid's corner (-4, -4): index 0
  for (std::int64_t i = 0; i < P.size(); ++i) {
    const double* xi = P.coords.data() + 2 * i;
    std::int64_t d0 = std::llround((xi[0] - x0[0]) / P.spacing), d1 = std::llround((xi[1] - x0[1]) / P.spacing);
    d0 = d0 > 6 ? d0 - 13 : d0;
    d1 = d1 > 6 ? d1 - 13 : d1;
    const double w[2] = {d0 * P.spacing, d1 * P.spacing}, zero[2] = {0, 0};
    col[i] = -k(w, zero) * P.volumes[0];
  }
  pc.apply(col.data(), col.size(), y.data(), y.size(), 1);
  for (std::int64_t i = 0; i < P.size(); ++i) EXPECT_NEAR(y[i], i == 0 ? 1.0 : 0.0, 1e-8) << i;
}

TEST(Circulant, RefusesByName) {
  const ParticleSet G = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {13, 13, 1});
  const DDKernel<> k(2, 1.5, 2 * G.spacing);
  auto build = [&](const ParticleSet& P, auto kernel, CirculantType t = CirculantType::Strang) {
    return [&P, kernel, t] {
      CirculantPreconditioner pc(P.coords.data(), P.volumes.data(), P.size(), P.dim, kernel, t);
    };
  };
  const ParticleSet disk = makeDiskGrid(2, 4.0, 21);
  std::string msg = thrownMessage(build(disk, k));
  EXPECT_NE(msg.find("Preconditioner = Circulant"), std::string::npos) << msg;
  EXPECT_NE(msg.find("not a full uniform grid"), std::string::npos) << msg;
  EXPECT_NE(msg.find("Preconditioner = Circulant needs a uniform grid of equal volumes"), std::string::npos) << msg;

  ParticleSet vol = G;
  vol.volumes[5] *= 1.5;
  msg = thrownMessage(build(vol, k));
  EXPECT_NE(msg.find("the volumes are not all equal"), std::string::npos) << msg;
  EXPECT_NE(msg.find("Preconditioner = Circulant needs a uniform grid of equal volumes"), std::string::npos) << msg;

  ParticleSet inf = G;
  inf.coords[3] = std::numeric_limits<double>::infinity();
  msg = thrownMessage(build(inf, k));
  EXPECT_NE(msg.find("non-finite coordinate"), std::string::npos) << msg;

  for (auto t : {CirculantType::Strang, CirculantType::TChan}) {
    msg = thrownMessage(build(G, GaussianKernel{}, t));
    EXPECT_NE(msg.find("non-positive eigenvalue lambda("), std::string::npos) << msg;
    if (t == CirculantType::Strang) EXPECT_NE(msg.find("try Circulant type = \"T. Chan\""), std::string::npos) << msg;
  }
  msg = thrownMessage(build(G, ShiftedGaussian{}));
  EXPECT_NE(msg.find("not symmetric"), std::string::npos) << msg;
  msg = thrownMessage(build(G, LyingKernel{}));
  EXPECT_NE(msg.find("not translation invariant"), std::string::npos) << msg;
  msg = thrownMessage(build(G, NaNKernel{}));
  EXPECT_NE(msg.find("not finite"), std::string::npos) << msg;
  msg = thrownMessage(build(G, UndeclaredKernel{}));
  EXPECT_NE(msg.find("is_translation_invariant"), std::string::npos) << msg;
  EXPECT_NE(thrownMessage([] { circulantTypeFromName("Chan"); }).find("expected \"Strang\" or \"T. Chan\""),
            std::string::npos);

  // apply's own checks
  const CirculantPreconditioner pc(G.coords.data(), G.volumes.data(), G.size(), 2, k);
  std::vector<double> x(static_cast<std::size_t>(G.size())), y(x.size());
  EXPECT_NE(thrownMessage([&] { pc.apply(x.data(), 3, y.data(), y.size(), 1); }).find("leading dimension"),
            std::string::npos);
  EXPECT_NE(thrownMessage([&] { pc.apply(nullptr, x.size(), y.data(), y.size(), 1); }).find("null"), std::string::npos);
}
