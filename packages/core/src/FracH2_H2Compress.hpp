// FracH2_H2Compress.hpp -- algebraic compression of an H^2 matrix to a tolerance (paper §3.3).
//
//   H2Matrix<Device> compress(const H2Matrix<Device>& A, double eps, CompressionStats* = nullptr);
//   H2Matrix<Device> buildCompressedH2Matrix<Device>(coords, n, dim, kernel, H2Params,
//                                                    CompressionParams, CompressionStats* = nullptr);
//
// Both produce a new H2Matrix on the same ClusterTree/BlockTree with per-node ranks (V = U kept;
// ranks 0 above the coarsest level holding a coupling block).  The second one never holds the
// uncompressed couplings: it regenerates the coupling blocks from the kernel where compress(A)
// reads them from A.
//
// This header only includes the pieces, one concept each (every #include "FracH2_H2Compress.hpp"
// gets all of it; code that needs one piece may include that piece alone):
//   FracH2_CompressionParams.hpp      CompressionParams, CompressionStats, the parameter checks
//   FracH2_CompressWorkspace.hpp      host buffers, per-thread scratch, block requests, memory trace
//   FracH2_CongruentBlocks.hpp        classes of congruent coupling blocks (one evaluation each)
//   FracH2_CompressCore.hpp           CompressCore, the state of one compression; its four stages:
//   FracH2_CompressOrthogonalize.hpp    1 orthonormal nested bases (QR upsweep)
//   FracH2_CompressWeights.hpp          2 block-row weights (QR or Gram, downsweep)
//   FracH2_CompressTruncation.hpp       3 truncation, and the rank criterion (the error bound)
//   FracH2_CompressProjection.hpp       4 projection onto the truncated bases (the output)
//   FracH2_CompressDistributed.hpp      the stages on one part of a TreePartition
//   FracH2_CompressRefinement.hpp     compress(A): passes over a stored matrix, to a fixed point
//   FracH2_H2ErrorMeasurement.hpp     the measured error against direct kernel sums
//   FracH2_BuildCompressedH2.hpp      buildCompressedH2Matrix(Part): interpolate and compress
// The batched small products on the device: FracH2_CompressDevice.hpp.
#ifndef FRACH2_H2COMPRESS_HPP
#define FRACH2_H2COMPRESS_HPP

#include "FracH2_CompressionParams.hpp"
#include "FracH2_CompressWorkspace.hpp"
#include "FracH2_CongruentBlocks.hpp"
#include "FracH2_CompressCore.hpp"
#include "FracH2_CompressDistributed.hpp"
#include "FracH2_CompressOrthogonalize.hpp"
#include "FracH2_CompressWeights.hpp"
#include "FracH2_CompressTruncation.hpp"
#include "FracH2_CompressProjection.hpp"
#include "FracH2_CompressRefinement.hpp"
#include "FracH2_H2ErrorMeasurement.hpp"
#include "FracH2_BuildCompressedH2.hpp"

#endif
