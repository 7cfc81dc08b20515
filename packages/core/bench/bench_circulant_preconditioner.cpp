// bench_circulant_preconditioner.cpp -- EXPERIMENT: level-2 circulant preconditioners (T. Chan's
// optimal circulant, Strang's) for CG on the paper's Case 2 steady problem, beside no
// preconditioner.  benchmarks/circulant.md.
//
// Problem: Nx x Nx nodes on [-4, 4]^2, h = 8/(Nx-1), s = 2h, A_ij = K(x_i - x_j) V, V = h^2,
// K = DDKernel<>(2, alpha, s); solve B u = b, B = -A (SPD), b = -q, q = exp(-|x|^2/2)/(2 pi), by
// (P)CG from u = 0 to ||r|| / ||b|| <= tol (the recursive residual; the true one is reported).
// B is applied exactly by FFT (ToeplitzGridOperator).  B is BTTB with t_{j,k} = -K(jh, kh) V.
//   T. Chan: c_{j,k} = [(n-j)(n-k) t_{j,k} + j(n-k) t_{j-n,k} + (n-j)k t_{j,k-n} + jk t_{j-n,k-n}] / n^2
//   Strang:  c_{j,k} = t_{j',k'}, j' = j for j <= n/2 else j - n (n odd: no tie)
// eigenvalues lambda = FFT2(c) (real: c is even), P^{-1} x = IFFT2(FFT2(x) ./ lambda).
// Spectrum of P^{-1} B: Ritz values of the Lanczos matrix built from the PCG coefficients of a
// second solve with a random right-hand side (all modes present, unlike the smooth q).
//
//   bench_circulant_preconditioner [--nx 41,81,...] [--alpha 1.1,1.5,...] [--tol 1e-10]
//       [--maxit 20000] [--lanczos-maxit 3000] [--reps 5] [--skip-none-above NX] [--no-random]
//       [--random-none (also the random-rhs solve without preconditioner)]
// Threads: FRACH2_HOST_THREADS (both the exact operator and the circulant apply use the pool).
// Not in CMake (an experiment); built by hand against build-fft's libraries:
//   g++ -O3 -DNDEBUG -march=x86-64-v3 -std=c++17 -I packages/core/src -I packages/fracdiff/src
//     -isystem /usr/include/trilinos -isystem /usr/include/eigen3
//     packages/core/bench/bench_circulant_preconditioner.cpp -o /tmp/bench_circ
//     build-fft/packages/core/libfrach2_core.a build-fft/packages/fracdiff/libfrach2_fracdiff.a -ldl
//     /usr/lib/x86_64-linux-gnu/libtrilinos_kokkoscontainers.so.13.2
//     /usr/lib/x86_64-linux-gnu/libtrilinos_kokkoscore.so.13.2 -lpthread
// Caveat: the circulant's FFTs have size n = Nx exactly; kissfft has no Bluestein, so a large
// prime factor of Nx (41, 161 = 7*23, 321 = 3*107, 513 = 27*19) costs O(n p) per line: the
// program also times the apply at the next 2-3-5-smooth n.
#include <unsupported/Eigen/FFT>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "FracH2_CirculantPreconditioner.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_ToeplitzGridOperator.hpp"

using namespace frach2;
using Vec = std::vector<double>;
using cplx = std::complex<double>;

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

double dot(const Vec& a, const Vec& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}
double nrm(const Vec& a) { return std::sqrt(dot(a, a)); }

std::vector<double> parseList(const char* s) {
  std::vector<double> v;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) v.push_back(std::atof(item.c_str()));
  return v;
}

// ---- 2D FFT of an n0 x n1 complex array (i0 fastest), lines on the host pool --------------
struct ThreadFFT {
  Eigen::FFT<double> fft;
  std::vector<cplx> in, out;
};
ThreadFFT& tfft() {
  thread_local ThreadFFT t;
  return t;
}

void fft2(cplx* a, std::int64_t n0, std::int64_t n1, bool inverse) {
  // axis 0: contiguous lines
  detail::hostParallelFor(0, n1, [&](std::int64_t j) {
    ThreadFFT& t = tfft();
    t.out.resize(n0);
    t.in.assign(a + j * n0, a + (j + 1) * n0);
    if (inverse)
      t.fft.inv(t.out.data(), t.in.data(), n0);
    else
      t.fft.fwd(t.out.data(), t.in.data(), n0);
    std::copy(t.out.begin(), t.out.end(), a + j * n0);
  });
  // axis 1: strided lines, batches of 8 adjacent ones
  constexpr std::int64_t B = 8;
  const std::int64_t batches = (n0 + B - 1) / B;
  detail::hostParallelFor(0, batches, [&](std::int64_t bi) {
    ThreadFFT& t = tfft();
    const std::int64_t i0 = bi * B, nb = std::min(B, n0 - i0);
    t.in.resize(n1 * nb);
    t.out.resize(n1);
    for (std::int64_t e = 0; e < n1; ++e)
      for (std::int64_t b = 0; b < nb; ++b) t.in[b * n1 + e] = a[e * n0 + i0 + b];
    for (std::int64_t b = 0; b < nb; ++b) {
      cplx* line = t.in.data() + b * n1;
      if (inverse)
        t.fft.inv(t.out.data(), line, n1);
      else
        t.fft.fwd(t.out.data(), line, n1);
      std::copy(t.out.begin(), t.out.end(), line);
    }
    for (std::int64_t e = 0; e < n1; ++e)
      for (std::int64_t b = 0; b < nb; ++b) a[e * n0 + i0 + b] = t.in[b * n1 + e];
  });
}

// ---- circulant preconditioner ---------------------------------------------------------------
struct Circulant {
  std::int64_t n = 0;
  std::vector<double> invLambda;  // 1 / lambda, n*n
  double lmin = 0, lmax = 0, maxImag = 0;
  std::int64_t negatives = 0;
  mutable std::vector<cplx> work;

  // c: first column, n x n (i0 fastest)
  void build(const std::vector<double>& c) {
    std::vector<cplx> a(c.begin(), c.end());
    fft2(a.data(), n, n, false);
    invLambda.resize(a.size());
    lmin = 1e300;
    lmax = -1e300;
    maxImag = 0;
    negatives = 0;
    double amax = 0;
    for (auto& z : a) amax = std::max(amax, std::abs(z));
    for (std::size_t i = 0; i < a.size(); ++i) {
      const double l = a[i].real();
      maxImag = std::max(maxImag, std::abs(a[i].imag()) / amax);
      lmin = std::min(lmin, l);
      lmax = std::max(lmax, l);
      if (l <= 0) ++negatives;
      invLambda[i] = 1.0 / l;
    }
    work.resize(a.size());
  }
  // y = P^{-1} x (x real, result real since lambda is real and even)
  void apply(const double* x, double* y) const {
    const std::int64_t N = n * n;
    for (std::int64_t i = 0; i < N; ++i) work[i] = cplx(x[i], 0.0);
    fft2(work.data(), n, n, false);
    for (std::int64_t i = 0; i < N; ++i) work[i] *= invLambda[i];
    fft2(work.data(), n, n, true);  // Eigen's inv scales by 1/n per line
    for (std::int64_t i = 0; i < N; ++i) y[i] = work[i].real();
  }
};

struct CGResult {
  int iters = 0;
  bool converged = false;
  bool breakdown = false;  // p'Bp <= 0 or r'z <= 0
  double relres = 0, trueRelres = 0, seconds = 0;
  std::vector<double> a, b;  // CG step lengths and betas
};

template <class ApplyB, class ApplyP>
CGResult pcg(const ApplyB& applyB, const ApplyP& applyP, bool precond, const Vec& rhs, Vec& x, double tol,
             int maxit) {
  const std::size_t N = rhs.size();
  CGResult res;
  x.assign(N, 0.0);
  Vec r = rhs, z(N), p(N), q(N);
  const double bn = nrm(rhs);
  const double t0 = now();
  if (precond)
    applyP(r.data(), z.data());
  else
    z = r;
  p = z;
  double rz = dot(r, z);
  if (!(rz > 0)) res.breakdown = true;
  for (int k = 0; k < maxit; ++k) {
    applyB(p.data(), q.data());
    const double pq = dot(p, q);
    if (!(pq > 0)) res.breakdown = true;
    const double al = rz / pq;
    for (std::size_t i = 0; i < N; ++i) {
      x[i] += al * p[i];
      r[i] -= al * q[i];
    }
    res.a.push_back(al);
    res.iters = k + 1;
    res.relres = nrm(r) / bn;
    if (!std::isfinite(res.relres)) break;
    if (res.relres <= tol) {
      res.converged = true;
      break;
    }
    if (precond)
      applyP(r.data(), z.data());
    else
      z = r;
    const double rzn = dot(r, z);
    if (!(rzn > 0)) res.breakdown = true;
    const double be = rzn / rz;
    res.b.push_back(be);
    rz = rzn;
    for (std::size_t i = 0; i < N; ++i) p[i] = z[i] + be * p[i];
  }
  res.seconds = now() - t0;
  applyB(x.data(), q.data());
  for (std::size_t i = 0; i < N; ++i) q[i] = rhs[i] - q[i];
  res.trueRelres = nrm(q) / bn;
  return res;
}

// Extreme Ritz values of the Lanczos matrix of the first m CG steps (m <= iters).
bool ritzExtremes(const CGResult& r, int m, double& rmin, double& rmax) {
  m = std::min<int>(m, static_cast<int>(r.a.size()));
  if (m < 2) return false;
  Eigen::VectorXd d(m), e(m - 1);
  for (int k = 0; k < m; ++k) {
    d[k] = 1.0 / r.a[k] + (k > 0 ? r.b[k - 1] / r.a[k - 1] : 0.0);
    if (k < m - 1) {
      if (!(r.b[k] > 0)) return false;
      e[k] = std::sqrt(r.b[k]) / r.a[k];
    }
  }
  // Sturm-count bisection for the extreme eigenvalues (robust for any m).
  auto countBelow = [&](double x) {  // eigenvalues < x
    int c = 0;
    double q = d[0] - x;
    if (q < 0) ++c;
    for (int k = 1; k < m; ++k) {
      if (q == 0) q = 1e-300;
      q = d[k] - x - e[k - 1] * e[k - 1] / q;
      if (q < 0) ++c;
    }
    return c;
  };
  double lo = 1e300, hi = -1e300;
  for (int k = 0; k < m; ++k) {
    const double rad = (k > 0 ? std::abs(e[k - 1]) : 0.0) + (k < m - 1 ? std::abs(e[k]) : 0.0);
    lo = std::min(lo, d[k] - rad);
    hi = std::max(hi, d[k] + rad);
  }
  auto bisect = [&](int target) {  // smallest x with countBelow(x) > target
    double a = lo, b = hi;
    for (int it = 0; it < 200 && b - a > 1e-14 * std::max(std::abs(a), std::abs(b)); ++it) {
      const double mid = 0.5 * (a + b);
      if (countBelow(mid) > target) b = mid; else a = mid;
    }
    return 0.5 * (a + b);
  };
  rmin = bisect(0);
  rmax = bisect(m - 1);
  return true;
}

template <class F>
double bestTime(int reps, const F& f) {
  double best = 1e300;
  for (int r = 0; r < reps; ++r) {
    const double t0 = now();
    f();
    best = std::min(best, now() - t0);
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  Kokkos::initialize(argc, argv);
  {
    std::vector<double> nxs = {41, 81, 161, 321}, alphas = {1.1, 1.5, 1.9};
    double tol = 1e-10;
    int maxit = 20000, lanczosMaxit = 3000, reps = 5, skipNoneAbove = 1 << 30;
    bool random = true, randomNone = false;
    std::string only;  // --only a,b: the preconditioners to solve with (none, chan, strang, grid, smooth)
    for (int a = 1; a < argc; ++a) {
      const std::string s = argv[a];
      auto next = [&]() -> const char* {
        if (a + 1 >= argc) {
          std::fprintf(stderr, "%s needs a value\n", s.c_str());
          std::exit(2);
        }
        return argv[++a];
      };
      if (s == "--nx") nxs = parseList(next());
      else if (s == "--alpha") alphas = parseList(next());
      else if (s == "--tol") tol = std::atof(next());
      else if (s == "--maxit") maxit = std::atoi(next());
      else if (s == "--lanczos-maxit") lanczosMaxit = std::atoi(next());
      else if (s == "--reps") reps = std::atoi(next());
      else if (s == "--skip-none-above") skipNoneAbove = std::atoi(next());
      else if (s == "--no-random") random = false;
      else if (s == "--random-none") randomNone = true;
      else if (s == "--only") only = std::string(",") + next() + ",";
      else {
        std::fprintf(stderr, "unknown option %s\n", s.c_str());
        return 2;
      }
    }
    std::printf("# threads %d, tol %g\n", detail::hostThreads(), tol);
    for (double alpha : alphas)
      for (double nxd : nxs) {
        const int nx = static_cast<int>(nxd);
        const double h = 8.0 / (nx - 1), s = 2 * h, V = h * h;
        const std::int64_t N = static_cast<std::int64_t>(nx) * nx;
        Vec coords(2 * N), vol(N, V), rhs(N);
        for (std::int64_t j = 0; j < nx; ++j)
          for (std::int64_t i = 0; i < nx; ++i) {
            volatile double a = h * i, b = h * j;
            const double x = -4.0 + a, y = -4.0 + b;
            coords[2 * (j * nx + i)] = x;
            coords[2 * (j * nx + i) + 1] = y;
            rhs[j * nx + i] = -std::exp(-(x * x + y * y) / 2) / (2 * M_PI);  // b = -q
          }
        const std::int64_t origin = (nx / 2) + static_cast<std::int64_t>(nx) * (nx / 2);
        const DDKernel<> K(2, alpha, s);
        double t0 = now();
        const ToeplitzGridOperator op(coords.data(), vol.data(), N, 2, K, "bench");
        const double tBuildOp = now() - t0;
        Vec tmp(N);
        auto applyB = [&](const double* x, double* y) {
          op.apply(x, N, y, N, 1);
          for (std::int64_t i = 0; i < N; ++i) y[i] = -y[i];
        };
        // t table: T[a + n b] = -K(a h, b h) V, 0 <= a, b < n (radial: t_{j,k} = T(|j|, |k|))
        const std::int64_t n = nx;
        std::vector<double> T(n * n);
        const double zero[2] = {0, 0};
        for (std::int64_t b = 0; b < n; ++b)
          for (std::int64_t a = 0; a < n; ++a) {
            const double xy[2] = {a * h, b * h};
            T[a + n * b] = -K(xy, zero) * V;
          }
        auto t = [&](std::int64_t j, std::int64_t k) { return T[std::abs(j) + n * std::abs(k)]; };
        std::vector<double> cChan(n * n), cStrang(n * n);
        for (std::int64_t k = 0; k < n; ++k)
          for (std::int64_t j = 0; j < n; ++j) {
            double v = double(n - j) * (n - k) * t(j, k);
            if (j > 0) v += double(j) * (n - k) * t(j - n, k);
            if (k > 0) v += double(n - j) * k * t(j, k - n);
            if (j > 0 && k > 0) v += double(j) * k * t(j - n, k - n);
            cChan[j + n * k] = v / (double(n) * n);
            const std::int64_t jj = j <= n / 2 ? j : j - n, kk = k <= n / 2 ? k : k - n;
            cStrang[j + n * k] = t(jj, kk);
          }
        Circulant chan, strang;
        chan.n = strang.n = n;
        t0 = now();
        chan.build(cChan);
        const double tBuildP = now() - t0;
        strang.build(cStrang);

        // apply timings
        Vec xr(N), yr(N);
        {
          std::mt19937_64 g(7);
          std::uniform_real_distribution<double> u(-1, 1);
          for (auto& v : xr) v = u(g);
        }
        const double tOp = bestTime(reps, [&] { op.apply(xr.data(), N, yr.data(), N, 1); });
        const double tP = bestTime(reps, [&] { chan.apply(xr.data(), yr.data()); });
        // the same apply on the nearest 2-3-5-smooth size (what a grid of that size would pay)
        const std::int64_t nf = ToeplitzGridOperator::fastSize(n);
        double tPfast = tP;
        if (nf != n) {
          Circulant cf;
          cf.n = nf;
          cf.invLambda.assign(nf * nf, 1.0);
          cf.work.resize(nf * nf);
          Vec xf(nf * nf, 1.0), yf(nf * nf);
          tPfast = bestTime(reps, [&] { cf.apply(xf.data(), yf.data()); });
        }
        std::printf(
            "GRID alpha %.2f Nx %d N %lld | op fft %lld^2 build %.3f s apply %.3f ms | chan build %.3f s apply "
            "%.3f ms (n=%lld), smooth n=%lld apply %.3f ms | chan lambda [%.4e, %.4e] nonpos %lld imag %.1e | "
            "strang lambda [%.4e, %.4e] nonpos %lld\n",
            alpha, nx, (long long)N, (long long)op.fftSize()[0], tBuildOp, 1e3 * tOp, tBuildP, 1e3 * tP,
            (long long)n, (long long)nf, 1e3 * tPfast, chan.lmin, chan.lmax, (long long)chan.negatives, chan.maxImag,
            strang.lmin, strang.lmax, (long long)strang.negatives);
        std::fflush(stdout);

        Vec rnd(N);
        {
          std::mt19937_64 g(12345);
          std::normal_distribution<double> u(0, 1);
          for (auto& v : rnd) v = u(g);
        }
        // The product's engine (FracH2_CirculantPreconditioner.hpp), Strang, at both sizes:
        // n = Nx ("grid") and the next 2,3,5-smooth n ("smooth", the default).
        t0 = now();
        const CirculantPreconditioner engGrid(coords.data(), vol.data(), N, 2, K, CirculantType::Strang,
                                              CirculantSize::Grid);
        const double tBuildGrid = now() - t0;
        t0 = now();
        const CirculantPreconditioner engSmooth(coords.data(), vol.data(), N, 2, K, CirculantType::Strang,
                                                CirculantSize::Smooth);
        const double tBuildSmooth = now() - t0;
        const double tGrid = bestTime(reps, [&] { engGrid.apply(xr.data(), N, yr.data(), N, 1); });
        const double tSmooth = bestTime(reps, [&] { engSmooth.apply(xr.data(), N, yr.data(), N, 1); });
        std::printf("ENGINE alpha %.2f Nx %d | grid n=%lld build %.4f s apply %.3f ms lambda [%.4e, %.4e] | smooth "
                    "n=%lld build %.4f s apply %.3f ms lambda [%.4e, %.4e]\n",
                    alpha, nx, (long long)engGrid.circulantSize()[0], tBuildGrid, 1e3 * tGrid,
                    engGrid.minEigenvalue(), engGrid.maxEigenvalue(), (long long)engSmooth.circulantSize()[0],
                    tBuildSmooth, 1e3 * tSmooth, engSmooth.minEigenvalue(), engSmooth.maxEigenvalue());
        std::fflush(stdout);
        const char* names[5] = {"none", "chan", "strang", "grid", "smooth"};
        for (int pc = 0; pc < 5; ++pc) {
          if (pc == 0 && nx > skipNoneAbove) continue;
          if (!only.empty() && only.find(std::string(",") + names[pc] + ",") == std::string::npos) continue;
          const Circulant* P = pc == 1 ? &chan : pc == 2 ? &strang : nullptr;
          const CirculantPreconditioner* E = pc == 3 ? &engGrid : pc == 4 ? &engSmooth : nullptr;
          auto applyP = [&](const double* x, double* y) {
            if (E)
              E->apply(x, N, y, N, 1);
            else
              P->apply(x, y);
          };
          Vec u;
          const CGResult r = pcg(applyB, applyP, pc != 0, rhs, u, tol, maxit);
          double rmin = 0, rmax = 0;
          const bool ok = ritzExtremes(r, r.iters, rmin, rmax);
          std::printf(
              "SOLVE alpha %.2f Nx %d pc %-6s q-rhs: iters %d conv %d breakdown %d relres %.2e true %.2e time %.3f s "
              "(%.3f ms/it) u0 %.15e | ritz(q) [%.4e, %.4e]%s\n",
              alpha, nx, names[pc], r.iters, r.converged, r.breakdown, r.relres, r.trueRelres, r.seconds,
              1e3 * r.seconds / std::max(1, r.iters), u[origin], rmin, rmax, ok ? "" : " (n/a)");
          std::fflush(stdout);
          if (random && (pc != 0 || randomNone)) {
            Vec ur;
            const CGResult rr = pcg(applyB, applyP, pc != 0, rnd, ur, tol, lanczosMaxit);
            double m1 = 0, M1 = 0, m2 = 0, M2 = 0, m3 = 0, M3 = 0;
            const bool ok1 = ritzExtremes(rr, 50, m1, M1);
            const bool ok2 = ritzExtremes(rr, 200, m2, M2);
            const bool ok3 = ritzExtremes(rr, rr.iters, m3, M3);
            std::printf(
                "RAND  alpha %.2f Nx %d pc %-6s rnd-rhs: iters %d conv %d breakdown %d true %.2e | ritz@50 [%.4e, "
                "%.4e] ritz@200 [%.4e, %.4e] ritz@end [%.6e, %.6e] kappa %.4e%s\n",
                alpha, nx, names[pc], rr.iters, rr.converged, rr.breakdown, rr.trueRelres, m1, M1, m2, M2, m3, M3,
                M3 / m3, (ok1 && ok2 && ok3) ? "" : " (some n/a)");
            std::fflush(stdout);
          }
        }
      }
  }
  Kokkos::finalize();
  return 0;
}
