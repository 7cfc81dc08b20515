// Block-Jacobi preconditioner on spatial clusters: M^{-1} = blockdiag(B_tt^{-1}) over
// the leaves t of a k-d tree of the points.  For the DD fractional operator the
// smallest eigenvalues belong to grid-scale (checkerboard) modes, which are local:
// inverting the near-field diagonal blocks removes most of the ill-conditioning that a
// point Jacobi (a constant diagonal on a uniform grid) cannot touch.  A stand-in until
// the hyperpower approximate inverse lands.
#pragma once

#include "FracH2_ReplicatedApply_decl.hpp"

#include <functional>
#include <vector>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
class BlockJacobiOperator : public ReplicatedInputOperator<SC, LO, GO, NO> {
 public:
  using base_type = ReplicatedInputOperator<SC, LO, GO, NO>;
  using map_type = typename base_type::map_type;
  /// entry(i, j): the (i, j) entry of the matrix B to precondition (global indices).
  using EntryFunction = std::function<SC(GO, GO)>;

  /// blocks: a partition of 0 .. N-1 (e.g. the leaves of a cluster tree).  Only blocks
  /// holding rows of this rank are factored (LU with partial pivoting, LAPACK).  A
  /// singular block is an error naming it.
  BlockJacobiOperator(const Teuchos::RCP<const map_type>& rowMap,
                      const std::vector<std::vector<GO>>& blocks, const EntryFunction& entry);

  std::string operatorName() const override { return "Block Jacobi preconditioner"; }
  std::size_t numLocalBlocks() const { return blocks_.size(); }
  std::size_t localMemoryBytes() const;

 protected:
  void applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal, std::size_t ldy,
                      std::size_t numVectors) const override;

 private:
  struct Block {
    std::vector<GO> rows;         // global indices
    std::vector<LO> localRow;     // this rank's local index of each row, or -1
    std::vector<SC> lu;           // LU factors, column-major
    std::vector<int> pivots;
  };
  std::vector<Block> blocks_;
};

}  // namespace frach2
