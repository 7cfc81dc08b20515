// FracH2_H2Sampling.hpp -- an H^2 matrix from products: M known only through Y = M Omega.
//
//   H2Matrix<Device> sampleH2InBases(bases, M, SamplingParams, SamplingStats* = nullptr);
//   H2Matrix<Device> sampleH2(tree, blocks, M, SamplingParams, SamplingStats* = nullptr);
//
// The first projects M's far field onto given orthonormal nested bases; the second finds the
// bases from Gaussian samples.  This header only includes the pieces, one concept each:
//   FracH2_SamplingParams.hpp       SamplingParams, SamplingStats, the parameter check
//   FracH2_SamplingPeeling.hpp      the top-down peeling both run: colourings, the products
//                                   less the known part, the dense near field
//   FracH2_H2SamplingInBases.hpp    sampleH2InBases (and why fixed bases serve FracH2's chain)
//   FracH2_H2SamplingAdaptive.hpp   sampleH2 (adaptive bases)
//
// EXECUTION: the products run in Device's execution space (M and the apply of X_l); the
// small per-cluster projections run on the host through Eigen (hostParallelFor over host
// cores), like the compression's linear algebra.  Device data are mirrored.
#ifndef FRACH2_H2SAMPLING_HPP
#define FRACH2_H2SAMPLING_HPP

#include "FracH2_SamplingParams.hpp"
#include "FracH2_SamplingPeeling.hpp"
#include "FracH2_H2SamplingInBases.hpp"
#include "FracH2_H2SamplingAdaptive.hpp"

#endif
