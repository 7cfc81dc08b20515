// core_h2_kernels.cpp -- the engine with every kernel functor of packages/fracdiff and its
// particle sets (built only when packages/fracdiff provides frach2_fracdiff).
#include <gtest/gtest.h>

#include "FracH2_H2Build.hpp"
#include "FracH2_Kernels.hpp"
#include "FracH2_ParticleSet.hpp"
#include "core_test_env.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

Points fromParticles(const ParticleSet& S) {
  Points P;
  P.dim = S.dim;
  P.n = S.size();
  P.x = S.coords;
  P.h = S.spacing;
  return P;
}

template <class Kernel>
std::vector<double> errorsOverM(const Points& P, const Kernel& k, const std::vector<int>& ms,
                                double eta) {
  const auto rows = sampleRows(P.n, 0.05);
  const MV X = randomMV(P.n, 1, 23);
  const auto exact = exactRows(k, P, X, rows);
  std::vector<double> e;
  for (int m : ms) {
    H2Params p;
    p.cheb_points = m;
    p.eta = eta;
    auto A = buildH2Matrix<Device>(P.x.data(), P.n, P.dim, k, p);
    MV Y("Y", P.n, 1);
    A.apply(X, Y);
    e.push_back(relError(Y, exact, rows));
  }
  return e;
}

}  // namespace

TEST(CoreH2Kernels, FracdiffParticleSetsAndDDKernel) {
  // makeUniformGrid: 2D 100 x 100 on [-1,1]^2; makeDiskGrid: disk, 80 across.
  const ParticleSet G = makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {100, 100, 1});
  const Points PG = fromParticles(G);
  // N = 10000 is not a power of 4: leaves are not aligned 8x8 squares, and eta 0.8 gives
  // ~5e-6 at m = 10 (as for the other irregular sets); eta 0.6 gives < 1e-7.
  const DDKernel<Kokkos::HostSpace> kg(2, 1.5, 2 * G.spacing);
  const auto e8 = errorsOverM(PG, kg, {10}, 0.8);
  const auto eg = errorsOverM(PG, kg, {6, 10}, 0.6);
  std::printf("  makeUniformGrid 100^2, DD 1.5: eta 0.8 m 10 %.3e; eta 0.6 m 6 %.3e, m 10 %.3e\n",
              e8[0], eg[0], eg[1]);
  EXPECT_LE(e8[0], 1e-5);
  EXPECT_LE(eg[1], 1e-6);
  EXPECT_LT(eg[1], 0.1 * eg[0]);
  const ParticleSet D = makeDiskGrid(2, 1.0, 80);
  const Points PD = fromParticles(D);
  const auto ed = errorsOverM(PD, DDKernel<Kokkos::HostSpace>(2, 1.1, 2 * D.spacing), {10}, 0.6);
  std::printf("  makeDiskGrid 80 across (N = %lld), DD 1.1, eta 0.6: m 10 %.3e\n", (long long)PD.n, ed[0]);
  EXPECT_LE(ed[0], 1e-6);
}

TEST(CoreH2Kernels, OtherKernelsConverge) {
  const Points P = randomCloud(2, 4096, -1, 1, 31);
  const std::vector<int> ms = {4, 8, 12};
  const auto eg = errorsOverM(P, GaussianKernel(2, 0.5), ms, 0.8);
  const auto ee = errorsOverM(P, ExponentialKernel(2, 0.5), ms, 0.8);
  const auto ei = errorsOverM(P, InversePowerKernel(2, 1.0, 0.05), ms, 0.8);
  std::printf("  Gaussian     m 4/8/12: %.2e %.2e %.2e\n", eg[0], eg[1], eg[2]);
  std::printf("  Exponential  m 4/8/12: %.2e %.2e %.2e\n", ee[0], ee[1], ee[2]);
  std::printf("  InversePower m 4/8/12: %.2e %.2e %.2e\n", ei[0], ei[1], ei[2]);
  for (const auto* e : {&eg, &ee, &ei}) {
    EXPECT_LT((*e)[1], 0.3 * (*e)[0]);
    EXPECT_LT((*e)[2], 0.3 * (*e)[1]);
  }
  EXPECT_LE(eg[2], 1e-7);
  EXPECT_LE(ee[2], 1e-4);
  EXPECT_LE(ei[2], 1e-4);
}

TEST(CoreH2Kernels, ViewOverloadMatchesPointerOverload) {
  const ParticleSet G = makeUniformGrid(3, {-1, -1, -1}, {1, 1, 1}, {12, 12, 12});
  GaussianKernel k(3, 0.6);
  H2Params p;
  p.cheb_points = 4;
  Kokkos::View<const double**, Kokkos::LayoutRight, Kokkos::HostSpace> pts(G.coords.data(), G.size(), 3);
  auto A = buildH2Matrix<Device>(pts, k, p);
  auto B = buildH2Matrix<Device>(G.coords.data(), G.size(), 3, k, p);
  MV X = randomMV(G.size(), 2), YA("YA", G.size(), 2), YB("YB", G.size(), 2);
  A.apply(X, YA);
  B.apply(X, YB);
  for (std::int64_t i = 0; i < G.size(); ++i)
    for (int v = 0; v < 2; ++v) ASSERT_EQ(YA(i, v), YB(i, v));
}
