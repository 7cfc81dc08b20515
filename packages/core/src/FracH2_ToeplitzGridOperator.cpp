// FracH2_ToeplitzGridOperator.cpp -- grid detection, the spectrum and the FFT apply (see the header).
#include "FracH2_ToeplitzGridOperator.hpp"

#include <sstream>

#include <unsupported/Eigen/FFT>

#include <algorithm>
#include <cstring>
#include <limits>

namespace frach2 {

namespace {

std::string num(double v) {
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}

std::string point(const double* x, int dim) {
  std::ostringstream os;
  os.precision(17);
  os << "(";
  for (int k = 0; k < dim; ++k) os << (k ? ", " : "") << x[k];
  os << ")";
  return os.str();
}

// One thread's Eigen FFT object (kissfft keeps its plans per length in it: one per thread, so
// the pool's threads never share one) and its line buffers.
struct ThreadFFT {
  Eigen::FFT<double> fft;
  std::vector<std::complex<double>> in, out;
  ThreadFFT() { fft.SetFlag(Eigen::FFT<double>::Unscaled); }
};
ThreadFFT& threadFFT() {
  thread_local ThreadFFT t;
  return t;
}

// Lines of one pass batched this many at a time for the strided axes (adjacent lines are
// adjacent in memory: a batch reads whole cache lines).
constexpr std::int64_t kBatch = 8;

}  // namespace

namespace detail {
void gridFFTPass(std::complex<double>* a, const std::array<std::int64_t, 3>& M, const std::array<std::int64_t, 3>& limit,
             int axis, bool inverse) {
  const std::int64_t len = M[axis];
  if (len == 1) return;
  std::int64_t stride = 1;
  for (int k = 0; k < axis; ++k) stride *= M[k];
  // Upper lines: multi-index over the axes above `axis`, each < limit.
  std::int64_t upper = 1;
  for (int k = axis + 1; k < 3; ++k) upper *= limit[k];
  const std::int64_t lowerBatches = (stride + kBatch - 1) / kBatch;
  const std::int64_t items = upper * lowerBatches;
  detail::hostParallelFor(0, items, [&](std::int64_t item) {
    const std::int64_t u = item / lowerBatches, jb = (item % lowerBatches) * kBatch;
    // offset of the upper multi-index u in the full layout
    std::int64_t off = 0, rem = u, scale = stride * len;
    for (int k = axis + 1; k < 3; ++k) {
      off += (rem % limit[k]) * scale;
      rem /= limit[k];
      scale *= M[k];
    }
    const std::int64_t nb = std::min(kBatch, stride - jb);
    ThreadFFT& t = threadFFT();
    t.in.resize(static_cast<std::size_t>(len * nb));
    t.out.resize(static_cast<std::size_t>(len));
    std::complex<double>* base = a + off + jb;
    if (stride == 1) {  // contiguous line
      std::copy(base, base + len, t.in.data());
      if (inverse)
        t.fft.inv(t.out.data(), t.in.data(), len);
      else
        t.fft.fwd(t.out.data(), t.in.data(), len);
      std::copy(t.out.data(), t.out.data() + len, base);
      return;
    }
    for (std::int64_t e = 0; e < len; ++e)
      for (std::int64_t b = 0; b < nb; ++b) t.in[b * len + e] = base[e * stride + b];
    for (std::int64_t b = 0; b < nb; ++b) {
      std::complex<double>* line = t.in.data() + b * len;
      if (inverse)
        t.fft.inv(t.out.data(), line, len);
      else
        t.fft.fwd(t.out.data(), line, len);
      std::copy(t.out.data(), t.out.data() + len, line);
    }
    for (std::int64_t e = 0; e < len; ++e)
      for (std::int64_t b = 0; b < nb; ++b) base[e * stride + b] = t.in[b * len + e];
  });
}
}  // namespace detail

std::string UniformGridShape::describe() const {
  std::ostringstream os;
  os.precision(6);
  for (int k = 0; k < dim; ++k) os << (k ? " x " : "") << n[k];
  os << " grid, h = ";
  for (int k = 0; k < dim; ++k) os << (k ? " x " : "") << h[k];
  return os.str();
}

std::int64_t ToeplitzGridOperator::fastSize(std::int64_t n) {
  if (n <= 1) return 1;
  for (std::int64_t m = n;; ++m) {
    std::int64_t r = m;
    for (std::int64_t p : {2, 3, 5})
      while (r % p == 0) r /= p;
    if (r == 1) return m;
  }
}

UniformGridShape findUniformGrid(const double* coords, const double* volumes, std::int64_t n, int dim,
                                 const std::string& what) {
  const std::string expected = "expected all the nodes of one uniform tensor grid, each point once, equal volumes";
  if (dim < 1 || dim > 3) throw std::invalid_argument(what + ": dimension " + std::to_string(dim) + " (expected 1, 2 or 3)");
  if (n <= 0) throw std::invalid_argument(what + ": no points (" + expected + ")");
  if (coords == nullptr || volumes == nullptr)
    throw std::invalid_argument(what + ": null coordinates or volumes");
  UniformGridShape g;
  g.dim = dim;
  for (std::int64_t i = 0; i < n * dim; ++i)
    if (!std::isfinite(coords[i]))
      throw std::invalid_argument(what + ": point " + std::to_string(i / dim) + " has a non-finite coordinate");
  // Equal volumes (to rounding).
  const double V = volumes[0];
  for (std::int64_t i = 0; i < n; ++i)
    if (!(std::isfinite(volumes[i]) && volumes[i] > 0 && std::abs(volumes[i] - V) <= 1e-12 * V))
      throw std::invalid_argument(what + ": the volumes are not all equal (V_0 = " + num(V) + ", V_" +
                                  std::to_string(i) + " = " + num(volumes[i]) +
                                  "): " + what + " needs a uniform grid of equal volumes");
  g.volume = V;
  // Per dimension: the distinct coordinates (merged within 1e-9 of the extent), their count
  // and the spacing between the extremes.
  for (int k = 0; k < dim; ++k) {
    std::vector<double> v(static_cast<std::size_t>(n));
    for (std::int64_t i = 0; i < n; ++i) v[i] = coords[i * dim + k];
    std::sort(v.begin(), v.end());
    const double lo = v.front(), hi = v.back(), tol = 1e-9 * (hi - lo);
    std::int64_t distinct = 1;
    for (std::size_t i = 1; i < v.size(); ++i)
      if (v[i] - v[i - 1] > tol) ++distinct;
    g.lo[k] = lo;
    g.n[k] = distinct;
    g.h[k] = distinct > 1 ? (hi - lo) / static_cast<double>(distinct - 1) : 0.0;
  }
  double total = 1;
  for (int k = 0; k < dim; ++k) total *= static_cast<double>(g.n[k]);
  if (total != static_cast<double>(n)) {
    std::ostringstream msg;
    msg << what << ": the " << n << " points are not a full uniform grid: their distinct coordinates span a ";
    for (int k = 0; k < dim; ++k) msg << (k ? " x " : "") << g.n[k];
    msg << " grid of " << static_cast<long long>(total) << " nodes (" << expected << ")";
    throw std::invalid_argument(msg.str());
  }
  // Every point on a node, every node once.
  g.gridIndex.resize(static_cast<std::size_t>(n));
  std::vector<std::int64_t> owner(static_cast<std::size_t>(n), -1);
  for (std::int64_t i = 0; i < n; ++i) {
    std::int64_t idx = 0, scale = 1;
    for (int k = 0; k < dim; ++k) {
      const double x = coords[i * dim + k];
      std::int64_t j = 0;
      if (g.n[k] > 1) {
        const double t = (x - g.lo[k]) / g.h[k];
        j = static_cast<std::int64_t>(std::llround(t));
        if (j < 0 || j >= g.n[k] || !(std::abs(t - static_cast<double>(j)) <= 1e-9)) {
          std::ostringstream msg;
          msg.precision(17);
          msg << what << ": point " << i << " " << point(coords + i * dim, dim) << " is not a node of the uniform "
              << g.describe() << " that the points span (coordinate " << k << " is " << t << " spacings from "
              << g.lo[k] << "; " << expected << ")";
          throw std::invalid_argument(msg.str());
        }
      }
      idx += j * scale;
      scale *= g.n[k];
    }
    if (owner[idx] >= 0)
      throw std::invalid_argument(what + ": points " + std::to_string(owner[idx]) + " and " + std::to_string(i) +
                                  " are the same node of the uniform " + g.describe() + " (" + expected + ")");
    owner[idx] = i;
    g.gridIndex[i] = idx;
  }
  return g;
}

void ToeplitzGridOperator::finishSpectrum(std::vector<std::complex<double>>& c, double kernelMax) {
  const std::array<std::int64_t, 3> full = m_;
  for (int axis = 0; axis < 3; ++axis) detail::gridFFTPass(c.data(), m_, full, axis, false);
  // A and K differ by the volume (all equal); the inverse transforms are unscaled.
  const double scale = grid_.volume / static_cast<double>(fftPoints());
  double maxRe = 0, maxIm = 0;
  for (const auto& z : c) {
    maxRe = std::max(maxRe, std::abs(z.real()));
    maxIm = std::max(maxIm, std::abs(z.imag()));
  }
  // A symmetric kernel's circulant is symmetric: its spectrum is real up to the FFT's rounding
  // (~1e-16 log M of the kernel's l1 norm).  Keep it real then (half the memory, and the apply
  // multiplies by a real number).
  const double l1Bound = kernelMax * static_cast<double>(fftPoints());
  if (maxIm <= 1e-13 * std::max(maxRe, 1e-300) || maxIm <= 1e-15 * l1Bound) {
    spectrumRe_.resize(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) spectrumRe_[i] = c[i].real() * scale;
  } else {
    spectrum_.resize(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) spectrum_[i] = c[i] * scale;
  }
}

void ToeplitzGridOperator::apply(const double* X, std::size_t ldx, double* Y, std::size_t ldy, std::size_t nv) const {
  const std::int64_t n = size();
  if (nv == 0) return;
  if (X == nullptr || Y == nullptr) throw std::invalid_argument(what_ + "::apply: null X or Y");
  if (ldx < static_cast<std::size_t>(n) || ldy < static_cast<std::size_t>(n))
    throw std::invalid_argument(what_ + "::apply: leading dimension " + std::to_string(std::min(ldx, ldy)) +
                                " < N = " + std::to_string(n));
  const std::size_t total = static_cast<std::size_t>(fftPoints());
  std::vector<std::complex<double>> a(total);
  // The forward passes need only the lines that hold data (upper coordinates < n), the inverse
  // ones only the lines whose results are read (the same set): pass on axis k, lower axes full.
  const std::array<std::int64_t, 3> limit = grid_.n;
  const std::int64_t chunk = 1 << 16;
  const std::int64_t chunks = (static_cast<std::int64_t>(total) + chunk - 1) / chunk;
  for (std::size_t c = 0; c < nv; c += 2) {
    const bool two = c + 1 < nv;
    const double* x0 = X + c * ldx;
    const double* x1 = two ? X + (c + 1) * ldx : nullptr;
    std::fill(a.begin(), a.end(), std::complex<double>(0, 0));
    for (std::int64_t p = 0; p < n; ++p) a[pos_[p]] = std::complex<double>(x0[p], two ? x1[p] : 0.0);
    for (int axis = 0; axis < 3; ++axis) detail::gridFFTPass(a.data(), m_, limit, axis, false);
    detail::hostParallelFor(0, chunks, [&](std::int64_t q) {
      const std::size_t b = static_cast<std::size_t>(q * chunk), e = std::min(total, b + chunk);
      if (!spectrumRe_.empty())
        for (std::size_t i = b; i < e; ++i) a[i] *= spectrumRe_[i];
      else
        for (std::size_t i = b; i < e; ++i) a[i] *= spectrum_[i];
    });
    for (int axis = 2; axis >= 0; --axis) detail::gridFFTPass(a.data(), m_, limit, axis, true);
    double* y0 = Y + c * ldy;
    double* y1 = two ? Y + (c + 1) * ldy : nullptr;
    for (std::int64_t p = 0; p < n; ++p) {
      const std::complex<double> z = a[pos_[p]];
      y0[p] = z.real();
      if (two) y1[p] = z.imag();
    }
  }
}

std::string ToeplitzGridOperator::description() const {
  std::ostringstream os;
  os << grid_.describe() << ", circulant ";
  for (int k = 0; k < grid_.dim; ++k) os << (k ? " x " : "") << m_[k];
  os << "; exact (block Toeplitz by FFT)";
  return os.str();
}

}  // namespace frach2
