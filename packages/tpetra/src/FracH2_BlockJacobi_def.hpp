#pragma once

#include "FracH2_BlockJacobi_decl.hpp"
#include "FracH2_Memory.hpp"

#include <algorithm>
#include "FracH2_ReplicatedApply_def.hpp"

#include <Teuchos_LAPACK.hpp>

#include <sstream>
#include <stdexcept>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
BlockJacobiOperator<SC, LO, GO, NO>::BlockJacobiOperator(const Teuchos::RCP<const map_type>& rowMap,
                                                         const std::vector<std::vector<GO>>& blocks,
                                                         const EntryFunction& entry)
    : base_type(rowMap) {
  const GO n = this->globalSize();
  std::vector<char> seen(static_cast<std::size_t>(n), 0);
  {
    // the LU factors of this rank's blocks (a "Block size" of 100,000 would be 80 GB)
    double need = 0;
    std::size_t largest = 0;
    for (const auto& rows : blocks) {
      bool mine = false;
      for (GO g : rows) mine = mine || (g >= 0 && g < n && rowMap->isNodeGlobalElement(g));
      if (mine) need += double(rows.size()) * double(rows.size()) * sizeof(SC);
      largest = std::max(largest, rows.size());
    }
    requireHostMemory(need, "Block Jacobi preconditioner: the LU factors of " + std::to_string(blocks.size()) +
                                " blocks of up to " + std::to_string(largest) + " points",
                      "expected a smaller \"Block size\"", 0.8);
  }
  Teuchos::LAPACK<int, SC> lapack;
  for (std::size_t b = 0; b < blocks.size(); ++b) {
    const auto& rows = blocks[b];
    bool mine = false;
    for (GO g : rows) {
      if (g < 0 || g >= n || seen[g]++)
        throw std::invalid_argument("Block Jacobi preconditioner: the blocks are not a partition of 0 .. N-1");
      mine = mine || rowMap->isNodeGlobalElement(g);
    }
    if (!mine) continue;
    Block blk;
    blk.rows = rows;
    const int m = static_cast<int>(rows.size());
    for (GO g : rows) blk.localRow.push_back(rowMap->getLocalElement(g));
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
  for (GO g = 0; g < n; ++g)
    if (!seen[g]) throw std::invalid_argument("Block Jacobi preconditioner: the blocks do not cover every point");
}

template <class SC, class LO, class GO, class NO>
std::size_t BlockJacobiOperator<SC, LO, GO, NO>::localMemoryBytes() const {
  std::size_t bytes = 0;
  for (const auto& b : blocks_) bytes += b.lu.size() * sizeof(SC);
  return bytes;
}

template <class SC, class LO, class GO, class NO>
void BlockJacobiOperator<SC, LO, GO, NO>::applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal,
                                                         std::size_t ldy, std::size_t nv) const {
  Teuchos::LAPACK<int, SC> lapack;
  std::vector<SC> rhs;
  for (const auto& b : blocks_) {
    const int m = static_cast<int>(b.rows.size());
    rhs.resize(static_cast<std::size_t>(m) * nv);
    for (std::size_t c = 0; c < nv; ++c)
      for (int i = 0; i < m; ++i) rhs[i + c * m] = xFull[b.rows[i] + c * ldx];
    int info = 0;
    lapack.GETRS('N', m, static_cast<int>(nv), b.lu.data(), m, b.pivots.data(), rhs.data(), m, &info);
    for (std::size_t c = 0; c < nv; ++c)
      for (int i = 0; i < m; ++i)
        if (b.localRow[i] >= 0) yLocal[b.localRow[i] + c * ldy] = rhs[i + c * m];
  }
}

}  // namespace frach2
