// FracH2_CirculantPreconditioner.cpp -- the circulant's first column, its eigenvalues and the
// FFT apply (see the header).  The FFT passes are ToeplitzGridOperator's (detail::gridFFTPass).
#include "FracH2_CirculantPreconditioner.hpp"

#include <algorithm>
#include <limits>

namespace frach2 {

std::string circulantTypeName(CirculantType t) { return t == CirculantType::Strang ? "Strang" : "T. Chan"; }

CirculantType circulantTypeFromName(const std::string& name, const std::string& what) {
  if (name == "Strang") return CirculantType::Strang;
  if (name == "T. Chan") return CirculantType::TChan;
  throw std::invalid_argument(what + " = \"" + name + "\" (expected \"Strang\" or \"T. Chan\")");
}

std::string circulantSizeName(CirculantSize s) { return s == CirculantSize::Smooth ? "2,3,5-smooth" : "Grid"; }

CirculantSize circulantSizeFromName(const std::string& name, const std::string& what) {
  if (name == "2,3,5-smooth") return CirculantSize::Smooth;
  if (name == "Grid") return CirculantSize::Grid;
  throw std::invalid_argument(what + " = \"" + name + "\" (expected \"2,3,5-smooth\" or \"Grid\")");
}

void CirculantPreconditioner::finish(const std::vector<double>& table, const std::array<std::int64_t, 3>& L) {
  const std::array<std::int64_t, 3> W{{2 * L[0] - 1, 2 * L[1] - 1, 2 * L[2] - 1}};
  const std::int64_t total = circulantPoints();
  std::vector<std::complex<double>> c(static_cast<std::size_t>(total));
  const bool strang = type_ == CirculantType::Strang;
  // Per dimension and index j_k: the offsets w_k of T_m that c(j) takes and their weights.
  struct Cand {
    std::int64_t w[2];
    double weight[2];
    int count;
  };
  std::array<std::vector<Cand>, 3> cand;
  for (int k = 0; k < 3; ++k) {
    const std::int64_t m = m_[k];
    cand[k].resize(static_cast<std::size_t>(m));
    for (std::int64_t j = 0; j < m; ++j) {
      Cand& q = cand[k][j];
      if (m == 1) {
        q = Cand{{0, 0}, {1.0, 0.0}, 1};
      } else if (strang) {
        if (2 * j < m)
          q = Cand{{j, 0}, {1.0, 0.0}, 1};
        else if (2 * j == m)
          q = Cand{{j, j - m}, {0.5, 0.5}, 2};
        else
          q = Cand{{j - m, 0}, {1.0, 0.0}, 1};
      } else {
        const double md = static_cast<double>(m), jd = static_cast<double>(j);
        if (j == 0)
          q = Cand{{0, 0}, {1.0, 0.0}, 1};
        else
          q = Cand{{j, j - m}, {(md - jd) / md, jd / md}, 2};
      }
    }
  }
  detail::hostParallelFor(0, m_[2], [&](std::int64_t j2) {
    const Cand& q2 = cand[2][j2];
    for (std::int64_t j1 = 0; j1 < m_[1]; ++j1) {
      const Cand& q1 = cand[1][j1];
      for (std::int64_t j0 = 0; j0 < m_[0]; ++j0) {
        const Cand& q0 = cand[0][j0];
        double v = 0;
        for (int a2 = 0; a2 < q2.count; ++a2)
          for (int a1 = 0; a1 < q1.count; ++a1)
            for (int a0 = 0; a0 < q0.count; ++a0) {
              const std::int64_t off =
                  (q0.w[a0] + L[0] - 1) + W[0] * ((q1.w[a1] + L[1] - 1) + W[1] * (q2.w[a2] + L[2] - 1));
              v += q0.weight[a0] * q1.weight[a1] * q2.weight[a2] * table[static_cast<std::size_t>(off)];
            }
        c[static_cast<std::size_t>(j0 + m_[0] * (j1 + m_[1] * j2))] = v;
      }
    }
  });
  double l1 = 0;
  for (const auto& z : c) l1 += std::abs(z.real());
  for (int axis = 0; axis < 3; ++axis) detail::gridFFTPass(c.data(), m_, m_, axis, false);
  double maxIm = 0;
  std::int64_t iMin = 0;
  lambdaMin_ = std::numeric_limits<double>::infinity();
  lambdaMax_ = -std::numeric_limits<double>::infinity();
  bool finite = true;
  for (std::int64_t i = 0; i < total; ++i) {
    const double l = c[i].real();
    if (!std::isfinite(l) || !std::isfinite(c[i].imag())) finite = false;
    maxIm = std::max(maxIm, std::abs(c[i].imag()));
    if (l < lambdaMin_) {
      lambdaMin_ = l;
      iMin = i;
    }
    lambdaMax_ = std::max(lambdaMax_, l);
  }
  const std::string name = circulantTypeName(type_) + " circulant";
  if (!finite) throw std::invalid_argument(what_ + ": the " + name + "'s eigenvalues are not finite (expected finite kernel values)");
  if (!(maxIm <= 1e-12 * l1)) {
    std::ostringstream msg;
    msg << what_ << ": the " << name << " of -A is not symmetric (its eigenvalues have imaginary parts up to "
        << maxIm << " against " << l1 << "): expected a symmetric kernel, k(x - y) = k(y - x)";
    throw std::invalid_argument(msg.str());
  }
  auto freq = [&](std::int64_t i) {
    std::ostringstream os;
    os << "(";
    for (int k = 0; k < grid_.dim; ++k) {
      os << (k ? ", " : "") << i % m_[k];
      i /= m_[k];
    }
    os << ")";
    return os.str();
  };
  if (!(lambdaMin_ > 0)) {
    std::ostringstream msg;
    msg.precision(6);
    msg << what_ << ": the " << name << " of -A on the " << grid_.describe() << " (size ";
    for (int k = 0; k < grid_.dim; ++k) msg << (k ? " x " : "") << m_[k];
    msg << ") has a non-positive eigenvalue lambda" << freq(iMin) << " = " << lambdaMin_ << " (largest "
        << lambdaMax_ << "; expected all > 0: P must be positive definite for CG)";
    if (type_ == CirculantType::Strang)
      msg << "; try Circulant type = \"T. Chan\" (positive definite whenever -A is)";
    else
      msg << "; -A itself is not positive definite on this grid";
    throw std::invalid_argument(msg.str());
  }
  invLambda_.resize(static_cast<std::size_t>(total));
  const double scale = static_cast<double>(total);
  for (std::int64_t i = 0; i < total; ++i) invLambda_[i] = 1.0 / (c[i].real() * scale);
}

void CirculantPreconditioner::apply(const double* X, std::size_t ldx, double* Y, std::size_t ldy, std::size_t nv) const {
  const std::int64_t n = size();
  if (nv == 0) return;
  if (X == nullptr || Y == nullptr) throw std::invalid_argument(what_ + "::apply: null X or Y");
  if (ldx < static_cast<std::size_t>(n) || ldy < static_cast<std::size_t>(n))
    throw std::invalid_argument(what_ + "::apply: leading dimension " + std::to_string(std::min(ldx, ldy)) +
                                " < N = " + std::to_string(n));
  const std::size_t total = static_cast<std::size_t>(circulantPoints());
  std::vector<std::complex<double>> a(total);
  const std::array<std::int64_t, 3> limit = grid_.n;
  const std::int64_t chunk = 1 << 16;
  const std::int64_t chunks = (static_cast<std::int64_t>(total) + chunk - 1) / chunk;
  const bool padded = static_cast<std::int64_t>(total) != n;
  for (std::size_t c = 0; c < nv; c += 2) {
    const bool two = c + 1 < nv;
    const double* x0 = X + c * ldx;
    const double* x1 = two ? X + (c + 1) * ldx : nullptr;
    if (padded || c > 0) std::fill(a.begin(), a.end(), std::complex<double>(0, 0));
    for (std::int64_t p = 0; p < n; ++p) a[pos_[p]] = std::complex<double>(x0[p], two ? x1[p] : 0.0);
    for (int axis = 0; axis < 3; ++axis) detail::gridFFTPass(a.data(), m_, limit, axis, false);
    detail::hostParallelFor(0, chunks, [&](std::int64_t q) {
      const std::size_t b = static_cast<std::size_t>(q * chunk), e = std::min(total, b + chunk);
      for (std::size_t i = b; i < e; ++i) a[i] *= invLambda_[i];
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

std::string CirculantPreconditioner::description() const {
  std::ostringstream os;
  os.precision(3);
  os << circulantTypeName(type_) << " circulant ";
  for (int k = 0; k < grid_.dim; ++k) os << (k ? " x " : "") << m_[k];
  os << " of the " << grid_.describe() << ", lambda in [" << lambdaMin_ << ", " << lambdaMax_ << "]";
  return os.str();
}

}  // namespace frach2
