#pragma once

#include "FracH2_H2Operator_decl.hpp"

#include <Teuchos_StandardParameterEntryValidators.hpp>
#include "FracH2_ReplicatedApply_def.hpp"

#include "FracH2_H2Matrix.hpp"

#include <stdexcept>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
H2Operator<SC, LO, GO, NO>::H2Operator(const Teuchos::RCP<const map_type>& rowMap,
                                       std::shared_ptr<const matrix_type> K, std::vector<double> volumes)
    : base_type(rowMap), K_(std::move(K)), volumes_(std::move(volumes)) {
  if (!K_) throw std::invalid_argument("H2 operator: null H2 matrix");
  const auto n = static_cast<std::int64_t>(this->globalSize());
  if (K_->numRows() != n || static_cast<std::int64_t>(volumes_.size()) != n)
    throw std::invalid_argument("H2 operator: the H2 matrix has " + std::to_string(K_->numRows()) +
                                " rows and " + std::to_string(volumes_.size()) +
                                " volumes, expected the row map's " + std::to_string(n));
}

template <class SC, class LO, class GO, class NO>
Teuchos::RCP<const Teuchos::ParameterList> H2Operator<SC, LO, GO, NO>::getValidParameters() {
  auto p = Teuchos::rcp(new Teuchos::ParameterList("H2"));
  auto intRange = [](int lo, int hi) { return Teuchos::rcp(new Teuchos::EnhancedNumberValidator<int>(lo, hi)); };
  auto dblRange = [](double lo, double hi) { return Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(lo, hi)); };
  p->set("Leaf size", 64, "Maximum points per leaf cluster of the k-d tree (>= 1)", intRange(1, 1 << 30));
  p->set("Eta", 0.8,
         "Admissibility eta ||c_t - c_s|| > (D_t + D_s)/2 (box centres and diagonals; H2Opus' form, > 0; "
         "smaller = stricter)", dblRange(0.0, 1e300));
  p->set("Minimum gap", 4.0,
         "Admissible boxes must also be at least this many smoothing lengths s apart (>= 0; 0 = eta alone, "
         "the paper): the DD kernel varies on the scale s, which eta cannot see", dblRange(0.0, 1e300));
  p->set("Chebyshev points per dimension", 10, "Interpolation points m per dimension, rank m^d (>= 1)",
         intRange(1, 1000));
  p->set("Share congruent dense blocks", true,
         "Store near-field blocks whose points are a translate of another block's once (the kernel depends "
         "on x - y only): on a uniform grid nearly the whole near field is a few hundred distinct blocks, "
         "so its memory and most of its share of an apply vanish; no effect on scattered points");
  p->set("Execution space", std::string("Host"),
         "Where the H2 matrix is applied: Host (this process, Tpetra's host node) or Cuda (the whole matrix "
         "copied to the GPU by FracH2's CUDA operator library, libfrach2_cuda_operator.so, which the engine-only "
         "CUDA build makes: scripts/gpu/build-cuda.sh, FRACH2_BUILD_CUDA_OPERATOR; one MPI rank; every apply "
         "copies x there and A x back). A build or machine without it is refused naming what is missing. "
         "The operator is built and compressed on the host either way; an approximate inverse preconditioner is built on the host and follows this setting",
         Teuchos::rcp(new Teuchos::StringValidator(Teuchos::tuple<std::string>("Host", "Cuda"))));
  p->set("Device library", std::string(""),
         "Execution space = Cuda: the path of libfrach2_cuda_operator.so; empty = $FRACH2_DEVICE_LIBRARY, else "
         "the dynamic loader's search (LD_LIBRARY_PATH), else beside the frach2 executable");
  p->set("Compression tolerance", 0.0,
         "Algebraic compression (the paper's §3.3) to this relative tolerance, in [0, 1); 0 = none (rank m^d "
         "everywhere)", dblRange(0.0, 1.0));
  p->set("Compression weights", std::string("Auto"),
         "How the compression holds each cluster's block-row weights (the rank rule is the same): QR (the "
         "R factor of the stacked blocks, accurate to rounding), Gram (their Gram matrix: products formed once "
         "per class of congruent blocks, 2-3.5x faster; the squaring resolves singular values to ~1e-8 of a "
         "cluster's weight, so below ~1e-10 its bound and error grow) or Auto (Gram for a Compression tolerance "
         ">= 1e-8, else QR). The operator's compression only: an approximate inverse's recompressions take Auto",
         Teuchos::rcp(new Teuchos::StringValidator(Teuchos::tuple<std::string>("Auto", "QR", "Gram"))));
  return p;
}

template <class SC, class LO, class GO, class NO>
void H2Operator<SC, LO, GO, NO>::applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal,
                                                std::size_t ldy, std::size_t nv) const {
  const std::int64_t n = static_cast<std::int64_t>(this->globalSize());
  using mv = typename matrix_type::multivector_type;
  mv vx(Kokkos::view_alloc("frach2::H2Operator::Vx", Kokkos::WithoutInitializing), n, nv);
  mv kx(Kokkos::view_alloc("frach2::H2Operator::KVx", Kokkos::WithoutInitializing), n, nv);
  const double* v = volumes_.data();
  Kokkos::parallel_for(
      "frach2::H2Operator::scale_by_volume",
      Kokkos::RangePolicy<typename HostDevice::execution_space>(0, n), [=](std::int64_t j) {
        for (std::size_t c = 0; c < nv; ++c) vx(j, c) = v[j] * xFull[j + c * ldx];
      });
  K_->apply(vx, kx, 1.0, 0.0);
  const auto& map = *this->rowMap_;
  const std::size_t nLocal = map.getNodeNumElements();
  for (std::size_t i = 0; i < nLocal; ++i) {
    const auto g = map.getGlobalElement(static_cast<LO>(i));
    for (std::size_t c = 0; c < nv; ++c) yLocal[i + c * ldy] = kx(g, c);
  }
}

}  // namespace frach2
