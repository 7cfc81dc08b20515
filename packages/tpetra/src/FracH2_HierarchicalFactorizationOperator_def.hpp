#pragma once

#include "FracH2_HierarchicalFactorization.hpp"
#include "FracH2_HierarchicalFactorizationOperator_decl.hpp"
#include "FracH2_ReplicatedApply_def.hpp"

#include <Teuchos_StandardParameterEntryValidators.hpp>

#include <sstream>
#include <stdexcept>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
HierarchicalFactorizationOperator<SC, LO, GO, NO>::HierarchicalFactorizationOperator(
    const Teuchos::RCP<const map_type>& rowMap, std::shared_ptr<const factorization_type> F)
    : base_type(rowMap), F_(std::move(F)) {
  if (!F_) throw std::invalid_argument("Hierarchical factorization: no factorization given");
  if (static_cast<std::int64_t>(this->globalSize()) != F_->numRows())
    throw std::invalid_argument("Hierarchical factorization: the map has " + std::to_string(this->globalSize()) +
                                " rows, the factorization " + std::to_string(F_->numRows()));
}

template <class SC, class LO, class GO, class NO>
HierarchicalFactorizationOperator<SC, LO, GO, NO>::~HierarchicalFactorizationOperator() = default;

template <class SC, class LO, class GO, class NO>
Teuchos::RCP<const Teuchos::ParameterList> HierarchicalFactorizationOperator<SC, LO, GO, NO>::getValidParameters() {
  auto p = Teuchos::rcp(new Teuchos::ParameterList("Hierarchical factorization"));
  const HierarchicalFactorizationParams d;
  p->set("Tolerance", 0.005,
         "Scaled singular values of the off-diagonal blocks L1^-1 A12 L2^-T at or below this are dropped, in (0, 1): "
         "smaller = higher ranks, fewer CG iterations (benchmarks/inverse.md)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(1e-300, 1.0)));
  p->set("Maximum rank", 1024, "Largest rank of an off-diagonal block (>= 1)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<int>(1, 1 << 30)));
  p->set("Oversampling", d.oversampling, "Random samples beyond the rank (>= 2)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<int>(2, 1 << 20)));
  p->set("Compensation", std::string("Automatic"),
         "\"On\": replace the dropped singular values by their bound (every level's approximation >= the matrix: "
         "never breaks down, but several times the CG iterations of \"Off\" where that works); \"Off\": drop them "
         "(the fewest iterations, but where the children's errors push scaled values to 1 they are capped and CG "
         "can need thousands of iterations: benchmarks/inverse.md); \"Automatic\": Off, built again On where "
         "more than 8 values were capped",
         Teuchos::rcp(new Teuchos::StringValidator(Teuchos::tuple<std::string>("Automatic", "On", "Off"))));
  p->set("Regularization", 0.0, "sigma of -A + sigma I (>= 0)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(0.0, 1e300)));
  p->set("Operator tolerance", 1e-6,
         "The H2 matrix the factorization is built from is recompressed to this relative tolerance first, in "
         "(0, 1) (the operator inside CG sets the answer's accuracy, this one only the iterations)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(1e-300, 1.0)));
  p->set("Random seed", 1, "Seed of the random samples (>= 0)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<int>(0, 1 << 30)));
  return p;
}

template <class SC, class LO, class GO, class NO>
std::string HierarchicalFactorizationOperator<SC, LO, GO, NO>::description() const {
  const auto& s = F_->stats();
  int rmax = 0;
  for (int r : s.max_rank_per_level) rmax = std::max(rmax, r);
  std::ostringstream os;
  os << "Hierarchical factorization: max rank " << rmax << ", " << s.product_columns << " product columns, "
     << s.seconds_total << " s, " << s.bytes / 1e6 << " MB";
  if (s.capped_nodes) os << ", " << s.capped_nodes << " block(s) at the maximum rank";
  if (s.clamped_values) os << ", " << s.clamped_values << " scaled value(s) capped";
  if (!note_.empty()) os << "; " << note_;
  return os.str();
}

template <class SC, class LO, class GO, class NO>
double HierarchicalFactorizationOperator<SC, LO, GO, NO>::constructionSeconds() const {
  return F_->stats().seconds_total;
}

template <class SC, class LO, class GO, class NO>
const HierarchicalFactorizationStats& HierarchicalFactorizationOperator<SC, LO, GO, NO>::stats() const {
  return F_->stats();
}

template <class SC, class LO, class GO, class NO>
std::int64_t HierarchicalFactorizationOperator<SC, LO, GO, NO>::bytes() const {
  return F_->stats().bytes;
}

template <class SC, class LO, class GO, class NO>
void HierarchicalFactorizationOperator<SC, LO, GO, NO>::applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal,
                                                                       std::size_t ldy, std::size_t nv) const {
  using MV = typename factorization_type::MV;
  const std::int64_t n = F_->numRows();
  MV x("frach2::hfact::x", n, nv), y("frach2::hfact::y", n, nv);
  for (std::size_t v = 0; v < nv; ++v)
    for (std::int64_t i = 0; i < n; ++i) x(i, v) = xFull[v * ldx + i];
  F_->apply(x, y);
  const auto& map = *this->rowMap_;
  const std::size_t nLocal = map.getNodeNumElements();
  for (std::size_t v = 0; v < nv; ++v)
    for (std::size_t i = 0; i < nLocal; ++i) yLocal[v * ldy + i] = y(map.getGlobalElement(static_cast<LO>(i)), v);
}

}  // namespace frach2
