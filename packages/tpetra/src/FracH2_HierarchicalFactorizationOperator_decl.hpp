/// \file
/// The hierarchical factorization -A + sigma I ~ L L^T (FracH2_HierarchicalFactorization.hpp in
/// packages/core) as a Tpetra::Operator applying (L L^T)^{-1}: frach2's
/// `Preconditioner = "Hierarchical factorization"`.
///
///   auto P = createHierarchicalFactorization(A, particles, alpha, s, h2Params, list);  // FractionalSystem.hpp
///   P->apply(X, Y);   // Y = (L L^T)^{-1} X, X and Y on A's map
///
/// Built from the whole H^2 matrix of K (on more than one rank, every rank builds the same one,
/// as the approximate inverse does), recompressed to "Operator tolerance" first, for uniform
/// volumes (-A = -v K symmetric).  Its apply gathers X on every rank (ReplicatedInputOperator)
/// and keeps the rank's rows.
#pragma once

#include "FracH2_HierarchicalFactorizationStats.hpp"
#include "FracH2_ReplicatedApply_decl.hpp"

#include <Teuchos_ParameterList.hpp>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace frach2 {

template <class Device>
class HierarchicalFactorization;

template <class SC, class LO, class GO, class NO>
class HierarchicalFactorizationOperator : public ReplicatedInputOperator<SC, LO, GO, NO> {
 public:
  using base_type = ReplicatedInputOperator<SC, LO, GO, NO>;
  using map_type = typename base_type::map_type;
  using factorization_type = HierarchicalFactorization<Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>>;

  /// rowMap: A's map (global indices 0 .. N-1, the points' input order); F: the factorization.
  HierarchicalFactorizationOperator(const Teuchos::RCP<const map_type>& rowMap,
                                    std::shared_ptr<const factorization_type> F);
  ~HierarchicalFactorizationOperator() override;

  /// The parameters and their defaults (sublist "Hierarchical factorization" of frach2):
  ///   "Tolerance" (double, 0.005), "Maximum rank" (int, 1024), "Oversampling" (int, 10),
  ///   "Compensation" ("Automatic" | "On" | "Off"), "Regularization" (double, 0), "Operator tolerance"
  ///   (double, 1e-6), "Random seed" (int, 1); the documentation of each in the list.
  static Teuchos::RCP<const Teuchos::ParameterList> getValidParameters();

  std::string operatorName() const override { return "Hierarchical factorization"; }
  /// One line: ranks, samples, seconds, memory.
  std::string description() const override;
  double constructionSeconds() const;
  std::int64_t bytes() const;
  const factorization_type& factorization() const { return *F_; }
  const HierarchicalFactorizationStats& stats() const;
  /// What the construction had to do beyond the parameters (e.g. built again with compensation); "" if nothing.
  const std::string& note() const { return note_; }
  void setNote(std::string n) { note_ = std::move(n); }

 protected:
  void applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal, std::size_t ldy,
                      std::size_t numVectors) const override;

 private:
  std::shared_ptr<const factorization_type> F_;
  std::string note_;
};

}  // namespace frach2
