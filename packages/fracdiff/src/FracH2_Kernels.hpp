// FracH2_Kernels.hpp -- the kernels the H^2 engine consumes (one header for all of them).
//
// The kernel concept (what packages/core is written against):
//
//   struct SomeKernel {
//     KOKKOS_INLINE_FUNCTION int dim() const;                                  // 1, 2 or 3
//     KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const;  // k(x, y)
//     static constexpr bool is_symmetric = true;
//     static constexpr bool is_translation_invariant = true;  // optional: k depends on x - y alone
//   };
//
// is_translation_invariant lets the H^2 build store near-field blocks that are translates of
// each other once (H2Params::share_congruent_dense); leave it out (false) for a kernel with
// position-dependent factors.
//
// Kernels are copied by value into Kokkos kernels: they hold scalars (and, for DDKernel, one
// Kokkos::View), never std containers.  Constructors run on the host and validate their
// parameters (std::invalid_argument naming the parameter and its range); the evaluation is
// device-callable.
//
//   DDKernel<MemorySpace>(dim, alpha, s)   fractional DD kernel, s^(-alpha-d) G(|x-y|/s)  (FracH2_DDKernel.hpp)
//   GaussianKernel(dim, l)                  exp(-|x-y|^2 / l^2)
//   ExponentialKernel(dim, l)               exp(-|x-y| / l)
//   InversePowerKernel(dim, gamma, delta)   (|x-y|^2 + delta^2)^(-gamma/2)
#ifndef FRACH2_KERNELS_HPP
#define FRACH2_KERNELS_HPP

#include "FracH2_DDKernel.hpp"

#include <math.h>

#include <Kokkos_Core.hpp>

namespace frach2 {

namespace detail {

/// Host-side parameter checks shared by the simple kernels (throw std::invalid_argument).
void validateKernelDim(const char* kernel, int dim);
void validatePositiveFinite(const char* kernel, const char* name, double value);

KOKKOS_INLINE_FUNCTION double squaredDistance(const double* x, const double* y, int dim) {
  double r2 = 0.0;
  for (int k = 0; k < dim; ++k) {
    const double d = x[k] - y[k];
    r2 += d * d;
  }
  return r2;
}

}  // namespace detail

/// exp(-|x-y|^2 / l^2): smooth, symmetric positive definite.
class GaussianKernel {
 public:
  static constexpr bool is_symmetric = true;
  static constexpr bool is_translation_invariant = true;
  GaussianKernel() = default;
  GaussianKernel(int dim, double length) : dim_(dim), length_(length) {
    detail::validateKernelDim("GaussianKernel", dim);
    detail::validatePositiveFinite("GaussianKernel", "length", length);
    inv_l2_ = 1.0 / (length * length);
  }
  KOKKOS_INLINE_FUNCTION int dim() const { return dim_; }
  KOKKOS_INLINE_FUNCTION double length() const { return length_; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    return ::exp(-detail::squaredDistance(x, y, dim_) * inv_l2_);
  }

 private:
  int dim_ = 0;
  double length_ = 0, inv_l2_ = 0;
};

/// exp(-|x-y| / l): the Matern-1/2 kernel, continuous but not smooth at x = y.
class ExponentialKernel {
 public:
  static constexpr bool is_symmetric = true;
  static constexpr bool is_translation_invariant = true;
  ExponentialKernel() = default;
  ExponentialKernel(int dim, double length) : dim_(dim), length_(length) {
    detail::validateKernelDim("ExponentialKernel", dim);
    detail::validatePositiveFinite("ExponentialKernel", "length", length);
    inv_l_ = 1.0 / length;
  }
  KOKKOS_INLINE_FUNCTION int dim() const { return dim_; }
  KOKKOS_INLINE_FUNCTION double length() const { return length_; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    return ::exp(-::sqrt(detail::squaredDistance(x, y, dim_)) * inv_l_);
  }

 private:
  int dim_ = 0;
  double length_ = 0, inv_l_ = 0;
};

/// (|x-y|^2 + delta^2)^(-gamma/2): softened inverse power (gamma = d-2 is a softened Newton
/// kernel).  delta > 0 keeps the diagonal finite, which the H^2 near field evaluates.
class InversePowerKernel {
 public:
  static constexpr bool is_symmetric = true;
  static constexpr bool is_translation_invariant = true;
  InversePowerKernel() = default;
  InversePowerKernel(int dim, double gamma, double softening)
      : dim_(dim), gamma_(gamma), delta_(softening) {
    detail::validateKernelDim("InversePowerKernel", dim);
    detail::validatePositiveFinite("InversePowerKernel", "gamma", gamma);
    detail::validatePositiveFinite("InversePowerKernel", "softening", softening);
    delta2_ = softening * softening;
    half_gamma_ = 0.5 * gamma;
  }
  KOKKOS_INLINE_FUNCTION int dim() const { return dim_; }
  KOKKOS_INLINE_FUNCTION double gamma() const { return gamma_; }
  KOKKOS_INLINE_FUNCTION double softening() const { return delta_; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    return ::pow(detail::squaredDistance(x, y, dim_) + delta2_, -half_gamma_);
  }

 private:
  int dim_ = 0;
  double gamma_ = 0, delta_ = 0, delta2_ = 0, half_gamma_ = 0;
};

}  // namespace frach2

#endif
