#pragma once

#include "FracH2_BlockJacobi_decl.hpp"
#include "FracH2_Timers.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_ReplicatedApply_def.hpp"  // requireApplyArguments

#include <Teuchos_LAPACK.hpp>
#include <Tpetra_MultiVector.hpp>

#include <algorithm>
#include <sstream>
#include <stdexcept>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
BlockJacobiOperator<SC, LO, GO, NO>::BlockJacobiOperator(const Teuchos::RCP<const map_type>& rowMap,
                                                         const std::vector<std::vector<GO>>& blocks,
                                                         const EntryFunction& entry)
    : rowMap_(rowMap) {
  if (rowMap_.is_null()) throw std::invalid_argument("Block Jacobi preconditioner: the row map is null");
  const std::size_t nLocal = rowMap_->getNodeNumElements();
  {
    // the LU factors of this rank's blocks (a "Block size" of 100,000 would be 80 GB)
    double need = 0;
    std::size_t largest = 0;
    for (const auto& rows : blocks) {
      need += double(rows.size()) * double(rows.size()) * sizeof(SC);
      largest = std::max(largest, rows.size());
    }
    requireHostMemory(need, "Block Jacobi preconditioner: the LU factors of " + std::to_string(blocks.size()) +
                                " blocks of up to " + std::to_string(largest) + " points",
                      "expected a smaller \"Block size\"", 0.8);
  }
  std::vector<char> seen(nLocal, 0);
  Teuchos::LAPACK<int, SC> lapack;
  for (std::size_t b = 0; b < blocks.size(); ++b) {
    const auto& rows = blocks[b];
    Block blk;
    for (GO g : rows) {
      const LO l = rowMap_->getLocalElement(g);
      if (l == Teuchos::OrdinalTraits<LO>::invalid())
        throw std::invalid_argument("Block Jacobi preconditioner: block " + std::to_string(b) + " holds row " +
                                    std::to_string(g) + ", which this rank does not own (blocks are of own rows)");
      if (seen[l]++)
        throw std::invalid_argument("Block Jacobi preconditioner: row " + std::to_string(g) +
                                    " is in two blocks (expected a partition of this rank's rows)");
      blk.localRow.push_back(l);
    }
    const int m = static_cast<int>(rows.size());
    if (m == 0) continue;
    blk.lu.resize(static_cast<std::size_t>(m) * m);
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < m; ++i) blk.lu[i + static_cast<std::size_t>(j) * m] = entry(rows[i], rows[j]);
    blk.pivots.resize(m);
    int info = 0;
    lapack.GETRF(m, m, blk.lu.data(), m, blk.pivots.data(), &info);
    if (info != 0) {
      std::ostringstream msg;
      msg << "Block Jacobi preconditioner: diagonal block " << b << " (" << m
          << " points) is singular (LAPACK getrf info " << info << ")";
      throw std::runtime_error(msg.str());
    }
    blocks_.push_back(std::move(blk));
  }
  for (std::size_t l = 0; l < nLocal; ++l)
    if (!seen[l])
      throw std::invalid_argument("Block Jacobi preconditioner: row " +
                                  std::to_string(rowMap_->getGlobalElement(static_cast<LO>(l))) +
                                  " is in no block (expected a partition of this rank's rows)");
}

template <class SC, class LO, class GO, class NO>
std::size_t BlockJacobiOperator<SC, LO, GO, NO>::localMemoryBytes() const {
  std::size_t bytes = 0;
  for (const auto& b : blocks_) bytes += b.lu.size() * sizeof(SC);
  return bytes;
}

template <class SC, class LO, class GO, class NO>
std::string BlockJacobiOperator<SC, LO, GO, NO>::description() const {
  std::size_t largest = 0;
  for (const auto& b : blocks_) largest = std::max(largest, b.localRow.size());
  std::ostringstream os;
  os << "frach2::BlockJacobiOperator: N = " << rowMap_->getGlobalNumElements() << " on "
     << rowMap_->getComm()->getSize() << " rank(s); this rank " << blocks_.size() << " blocks of at most " << largest
     << " rows, LU factors " << localMemoryBytes() / 1e6 << " MB; applies without communication";
  return os.str();
}

template <class SC, class LO, class GO, class NO>
void BlockJacobiOperator<SC, LO, GO, NO>::apply(const mv_type& X, mv_type& Y, Teuchos::ETransp mode, SC alpha,
                                                SC beta) const {
  static const Teuchos::RCP<Teuchos::Time> timer = frach2Timer("Block Jacobi apply");
  Teuchos::TimeMonitor monitor(*timer);
  requireApplyArguments(*rowMap_, X, Y, mode, "Block Jacobi preconditioner");
  const std::size_t nv = X.getNumVectors();
  std::vector<SC> rhs;
  Teuchos::LAPACK<int, SC> lapack;
  // (X may be Y: each block reads its rows into rhs before it writes them)
  auto y = Y.getLocalViewHost(Tpetra::Access::ReadWrite);
  auto x = X.getLocalViewHost(Tpetra::Access::ReadOnly);
  for (const auto& b : blocks_) {
    const int m = static_cast<int>(b.localRow.size());
    rhs.resize(static_cast<std::size_t>(m) * nv);
    for (std::size_t c = 0; c < nv; ++c)
      for (int i = 0; i < m; ++i) rhs[i + c * m] = x(b.localRow[i], c);
    int info = 0;
    lapack.GETRS('N', m, static_cast<int>(nv), b.lu.data(), m, b.pivots.data(), rhs.data(), m, &info);
    for (std::size_t c = 0; c < nv; ++c)
      for (int i = 0; i < m; ++i) {
        SC& out = y(b.localRow[i], c);
        out = beta == SC(0) ? alpha * rhs[i + c * m] : beta * out + alpha * rhs[i + c * m];
      }
  }
}

}  // namespace frach2
