// The exact dense reference operator A_ij = K(x_i, x_j) V_j for small N: rows are
// distributed over the ranks of the row map, each rank stores its rows (N values
// each) and computes them from the gathered input.  Every other FracH2 operator is
// tested against this one.
#pragma once

#include "FracH2_ReplicatedApply_decl.hpp"

#include <functional>
#include <stdexcept>
#include <vector>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
class DenseOperator : public ReplicatedInputOperator<SC, LO, GO, NO> {
 public:
  using base_type = ReplicatedInputOperator<SC, LO, GO, NO>;
  using map_type = typename base_type::map_type;
  /// fillRow(i, values): write the N entries A(i, 0..N-1) of global row i.
  using RowFiller = std::function<void(GO row, SC* values)>;

  /// Builds and stores this rank's rows.  Checks the memory needed
  /// (local rows x N x 8 bytes) against the memory available first and throws
  /// std::runtime_error with both numbers instead of allocating too much.
  DenseOperator(const Teuchos::RCP<const map_type>& rowMap, const RowFiller& fillRow);

  std::string operatorName() const override { return "Dense operator"; }
  /// Bytes of matrix entries stored on this rank.
  std::size_t localMemoryBytes() const { return rowsT_.size() * sizeof(SC); }
  /// A(i, j) for a local row index i (this rank's i-th row) — for tests.
  SC localEntry(std::size_t localRow, GO col) const {
    return rowsT_[localRow * static_cast<std::size_t>(this->globalSize()) + col];
  }

 protected:
  void applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal, std::size_t ldy,
                      std::size_t numVectors) const override;

 private:
  // Local rows stored row by row (i.e. A(rows,:)^T column-major, N x nLocal).
  std::vector<SC> rowsT_;
};

}  // namespace frach2
