// FracH2_H2Params.hpp -- the parameters of the H2 matrix's interpolatory construction
// (FracH2_H2Build.hpp), the "H2" parameter list's values (H2Operator::getValidParameters).
#ifndef FRACH2_H2PARAMS_HPP
#define FRACH2_H2PARAMS_HPP

#include <cstdint>

#include "FracH2_BlockTree.hpp"  // Admissibility

namespace frach2 {

/// Parameters of the interpolatory construction (names as in the XML parameter lists).
struct H2Params {
  std::int64_t leaf_size = 64;  ///< "Leaf size" (>= 1)
  double eta = 0.8;             ///< "Eta" (> 0)
  int cheb_points = 10;         ///< "Chebyshev points per dimension" m (>= 1), rank m^d
  Admissibility admissibility = Admissibility::EtaTimesDistance;  ///< see FracH2_BlockTree.hpp
  double min_gap = 0.0;  ///< "Minimum gap" between admissible boxes (absolute; see FracH2_BlockTree.hpp)
  /// "Share congruent dense blocks": for a kernel k(x - y) (Kernel::is_translation_invariant),
  /// near-field blocks whose point sets are one translation of another's are stored once
  /// (congruentDenseBlockOffsets).  On a uniform grid this is nearly the whole near field
  /// (benchmarks/paper/README.md).  Ignored for other kernels.
  bool share_congruent_dense = true;
};

}  // namespace frach2

#endif
