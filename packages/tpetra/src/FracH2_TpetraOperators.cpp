// Explicit instantiation of FracH2's Tpetra operators for the types Debian's
// Trilinos instantiates (FracH2_TpetraTypes.hpp).  Users include only _decl headers.
#include "FracH2_DenseOperator_def.hpp"
#include "FracH2_H2Operator_def.hpp"
#include "FracH2_BlockJacobi_def.hpp"

#include <fstream>
#include <string>
#include <unistd.h>

namespace frach2 {

std::size_t availableMemoryBytes() {
  std::ifstream in("/proc/meminfo");
  std::string key;
  std::size_t kb = 0;
  std::string unit;
  while (in >> key >> kb >> unit)
    if (key == "MemAvailable:") return kb * 1024;
  // No /proc/meminfo: fall back to physical pages.
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  return pages > 0 && page > 0 ? std::size_t(pages) * std::size_t(page) : std::size_t(1) << 34;
}

template class ReplicatedInputOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class DenseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class DiagonalInverseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class H2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class BlockJacobiOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template void requireSameMap<LocalOrdinal, GlobalOrdinal, Node>(
    const map_type&, const map_type&, const std::string&);

}  // namespace frach2
