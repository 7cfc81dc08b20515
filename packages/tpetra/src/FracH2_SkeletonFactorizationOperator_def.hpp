#pragma once

#include "FracH2_ReplicatedApply_def.hpp"
#include "FracH2_SkeletonFactorization.hpp"
#include "FracH2_SkeletonFactorizationOperator_decl.hpp"

#include <Teuchos_StandardParameterEntryValidators.hpp>

#include <algorithm>
#include <sstream>
#include <stdexcept>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
SkeletonFactorizationOperator<SC, LO, GO, NO>::SkeletonFactorizationOperator(const Teuchos::RCP<const map_type>& rowMap,
                                                                             std::shared_ptr<const factorization_type> F)
    : base_type(rowMap), F_(std::move(F)) {
  if (!F_) throw std::invalid_argument("Skeleton factorization: no factorization given");
  if (static_cast<std::int64_t>(this->globalSize()) != F_->numRows())
    throw std::invalid_argument("Skeleton factorization: the map has " + std::to_string(this->globalSize()) +
                                " rows, the factorization " + std::to_string(F_->numRows()));
}

template <class SC, class LO, class GO, class NO>
SkeletonFactorizationOperator<SC, LO, GO, NO>::~SkeletonFactorizationOperator() = default;

template <class SC, class LO, class GO, class NO>
Teuchos::RCP<const Teuchos::ParameterList> SkeletonFactorizationOperator<SC, LO, GO, NO>::getValidParameters() {
  auto p = Teuchos::rcp(new Teuchos::ParameterList("Skeleton factorization"));
  p->set("Tolerance", 1e-4,
         "A cluster's far-field directions at or below this fraction of the largest diagonal entry of -A + sigma I "
         "are dropped, in (0, 1): smaller = larger skeletons, a slower construction, fewer CG iterations "
         "(benchmarks/inverse.md)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(1e-300, 1.0)));
  p->set("Operator tolerance", 0.0,
         "The H2 matrix the factorization is built from is recompressed to this relative tolerance first, in "
         "[0, 1); 0 (default): the operator's own matrix as it is (faster than recompressing it first, the "
         "same CG iterations: benchmarks/inverse.md session 13; on several ranks the "
         "whole matrix each rank builds is built at 1e-6)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(0.0, 1.0)));
  p->set("Regularization", 0.0, "sigma of -A + sigma I (>= 0)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(0.0, 1e300)));
  return p;
}

template <class SC, class LO, class GO, class NO>
std::string SkeletonFactorizationOperator<SC, LO, GO, NO>::description() const {
  const auto& s = F_->stats();
  int smax = 0;
  for (int r : s.max_skeleton_per_level) smax = std::max(smax, r);
  std::ostringstream os;
  os << "Skeleton factorization: largest skeleton " << smax << ", root " << s.root_unknowns << " unknowns, "
     << s.fill_blocks << " fill blocks, " << s.seconds_total << " s, " << s.bytes / 1e6 << " MB";
  if (s.repaired_pivots) os << ", " << s.repaired_pivots << " pivot block(s) made positive definite";
  return os.str();
}

template <class SC, class LO, class GO, class NO>
double SkeletonFactorizationOperator<SC, LO, GO, NO>::constructionSeconds() const {
  return F_->stats().seconds_total;
}

template <class SC, class LO, class GO, class NO>
const SkeletonFactorizationStats& SkeletonFactorizationOperator<SC, LO, GO, NO>::stats() const {
  return F_->stats();
}

template <class SC, class LO, class GO, class NO>
std::int64_t SkeletonFactorizationOperator<SC, LO, GO, NO>::bytes() const {
  return F_->stats().bytes;
}

template <class SC, class LO, class GO, class NO>
void SkeletonFactorizationOperator<SC, LO, GO, NO>::applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal,
                                                                   std::size_t ldy, std::size_t nv) const {
  using MV = typename factorization_type::MV;
  const std::int64_t n = F_->numRows();
  MV x("frach2::skeleton::x", n, nv), y("frach2::skeleton::y", n, nv);
  for (std::size_t v = 0; v < nv; ++v)
    for (std::int64_t i = 0; i < n; ++i) x(i, v) = xFull[v * ldx + i];
  F_->apply(x, y);
  const auto& map = *this->rowMap_;
  const std::size_t nLocal = map.getNodeNumElements();
  for (std::size_t v = 0; v < nv; ++v)
    for (std::size_t i = 0; i < nLocal; ++i) yLocal[v * ldy + i] = y(map.getGlobalElement(static_cast<LO>(i)), v);
}

}  // namespace frach2
