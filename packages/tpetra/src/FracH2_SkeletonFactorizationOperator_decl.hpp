/// \file
/// The strong skeletonization factorization -A + sigma I ~ F F^T (FracH2_SkeletonFactorization.hpp
/// in packages/core) as a Tpetra::Operator applying (F F^T)^{-1}: frach2's
/// `Preconditioner = "Skeleton factorization"`.
///
///   auto P = createSkeletonFactorization(A, particles, alpha, s, h2Params, list);  // FractionalSystem.hpp
///   P->apply(X, Y);   // Y = (F F^T)^{-1} X, X and Y on A's map
///
/// Built from the whole H^2 matrix of K (on more than one rank, every rank builds the same one,
/// as the hierarchical factorization does), recompressed to "Operator tolerance" first if it is > 0, for
/// uniform volumes (-A = -v K symmetric).  Its apply gathers X on every rank
/// (ReplicatedInputOperator) and keeps the rank's rows.
#pragma once

#include "FracH2_ReplicatedApply_decl.hpp"
#include "FracH2_SkeletonFactorizationStats.hpp"

#include <Teuchos_ParameterList.hpp>

#include <cstdint>
#include <memory>
#include <string>

namespace frach2 {

template <class Device>
class SkeletonFactorization;

template <class SC, class LO, class GO, class NO>
class SkeletonFactorizationOperator : public ReplicatedInputOperator<SC, LO, GO, NO> {
 public:
  using base_type = ReplicatedInputOperator<SC, LO, GO, NO>;
  using map_type = typename base_type::map_type;
  using factorization_type = SkeletonFactorization<Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>>;

  /// rowMap: A's map (global indices 0 .. N-1, the points' input order); F: the factorization.
  SkeletonFactorizationOperator(const Teuchos::RCP<const map_type>& rowMap, std::shared_ptr<const factorization_type> F);
  ~SkeletonFactorizationOperator() override;

  /// The parameters and their defaults (sublist "Skeleton factorization" of frach2):
  ///   "Tolerance" (double, 1e-4), "Operator tolerance" (double, 0: no recompression), "Regularization" (double, 0);
  ///   the documentation of each in the list.
  static Teuchos::RCP<const Teuchos::ParameterList> getValidParameters();

  std::string operatorName() const override { return "Skeleton factorization"; }
  /// One line: skeletons, root, seconds, memory.
  std::string description() const override;
  double constructionSeconds() const;
  std::int64_t bytes() const;
  const factorization_type& factorization() const { return *F_; }
  const SkeletonFactorizationStats& stats() const;

 protected:
  void applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal, std::size_t ldy,
                      std::size_t numVectors) const override;

 private:
  std::shared_ptr<const factorization_type> F_;
};

}  // namespace frach2
