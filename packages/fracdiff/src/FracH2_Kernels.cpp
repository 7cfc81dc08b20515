// FracH2_Kernels.cpp -- host-side parameter validation of the simple kernels.
#include "FracH2_Kernels.hpp"

#include "FracH2_FormatNumber.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace frach2 {
namespace detail {

void validateKernelDim(const char* kernel, int dim) {
  if (dim < 1 || dim > 3)
    throw std::invalid_argument(std::string(kernel) + ": dim = " + std::to_string(dim) + " is not 1, 2 or 3");
}

void validatePositiveFinite(const char* kernel, const char* name, double value) {
  if (!(value > 0 && std::isfinite(value)))
    throw std::invalid_argument(std::string(kernel) + ": " + name + " = " + formatNumber(value) +
                                " must be positive and finite");
}

}  // namespace detail
}  // namespace frach2
