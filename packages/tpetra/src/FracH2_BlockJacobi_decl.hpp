// Block-Jacobi preconditioner on spatial clusters: M^{-1} = blockdiag(B_tt^{-1}) over blocks t
// of this rank's rows (createBlockJacobiPreconditioner: the leaves of a k-d tree of the points,
// each cut to the rows of this rank).  For the DD fractional operator the smallest eigenvalues
// belong to grid-scale (checkerboard) modes, which are local: inverting the near-field diagonal
// blocks removes most of the ill-conditioning that a point Jacobi (a constant diagonal on a
// uniform grid) cannot touch.  Every block lies within one rank, so an apply reads only local
// entries: no communication at all (principal blocks of an SPD matrix are SPD: M is SPD).
#pragma once

#include "FracH2_TpetraTypes.hpp"

#include <Teuchos_RCP.hpp>

#include <functional>
#include <string>
#include <vector>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
class BlockJacobiOperator : public Tpetra::Operator<SC, LO, GO, NO> {
 public:
  using map_type = Tpetra::Map<LO, GO, NO>;
  using mv_type = Tpetra::MultiVector<SC, LO, GO, NO>;
  /// entry(i, j): the (i, j) entry of the matrix B to precondition (global indices).
  using EntryFunction = std::function<SC(GO, GO)>;

  /// blocks: a partition of this rank's rows of rowMap (global indices; each rank its own).  The
  /// blocks are factored (LU with partial pivoting, LAPACK) after a check that their factors fit in
  /// memory (std::invalid_argument naming "Block size").  Errors: a row this rank does not own, a
  /// row twice or in none (std::invalid_argument), a singular block (std::runtime_error naming it).
  BlockJacobiOperator(const Teuchos::RCP<const map_type>& rowMap,
                      const std::vector<std::vector<GO>>& blocks, const EntryFunction& entry);

  Teuchos::RCP<const map_type> getDomainMap() const override { return rowMap_; }
  Teuchos::RCP<const map_type> getRangeMap() const override { return rowMap_; }
  bool hasTransposeApply() const override { return false; }
  /// Y = beta Y + alpha M^{-1} X (NO_TRANS only); beta == 0 overwrites Y.  Local: no communication.
  void apply(const mv_type& X, mv_type& Y, Teuchos::ETransp mode = Teuchos::NO_TRANS,
             SC alpha = Teuchos::ScalarTraits<SC>::one(),
             SC beta = Teuchos::ScalarTraits<SC>::zero()) const override;

  std::size_t numLocalBlocks() const { return blocks_.size(); }
  std::size_t localMemoryBytes() const;
  /// "frach2::BlockJacobiOperator: N = ..., this rank's blocks, their largest size, LU bytes" (Teuchos::Describable)
  std::string description() const override;

 private:
  struct Block {
    std::vector<LO> localRow;  // this rank's local index of each row
    std::vector<SC> lu;        // LU factors, column-major
    std::vector<int> pivots;
  };
  Teuchos::RCP<const map_type> rowMap_;
  std::vector<Block> blocks_;
};

}  // namespace frach2
