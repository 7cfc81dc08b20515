// FracH2_H2Stats.cpp
#include "FracH2_H2Stats.hpp"

#include <iomanip>
#include <sstream>

namespace frach2 {

namespace {
std::string mib(std::int64_t b) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(2) << double(b) / (1024.0 * 1024.0) << " MiB";
  return os.str();
}
template <class T>
std::string jsonArray(const std::vector<T>& v) {
  std::ostringstream os;
  os << "[";
  for (std::size_t i = 0; i < v.size(); ++i) os << (i ? "," : "") << v[i];
  os << "]";
  return os.str();
}
}  // namespace

std::string H2MemoryStats::summary() const {
  std::ostringstream os;
  os << "  dense (near field) : " << mib(dense_bytes) << "\n"
     << "  low rank           : " << mib(lowRankBytes()) << "\n"
     << "    bases            : " << mib(basis_bytes) << "\n"
     << "    transfers        : " << mib(transfer_bytes) << "\n"
     << "    couplings        : " << mib(coupling_bytes) << "\n"
     << "  total              : " << mib(totalBytes()) << "\n"
     << "  index arrays       : " << mib(index_bytes) << "\n";
  return os.str();
}

std::string H2MemoryStats::json() const {
  std::ostringstream os;
  os << "{\"dense_bytes\":" << dense_bytes << ",\"lowrank_bytes\":" << lowRankBytes()
     << ",\"basis_bytes\":" << basis_bytes << ",\"transfer_bytes\":" << transfer_bytes
     << ",\"coupling_bytes\":" << coupling_bytes << ",\"total_bytes\":" << totalBytes()
     << ",\"index_bytes\":" << index_bytes << "}";
  return os.str();
}

std::string H2Structure::summary() const {
  std::ostringstream os;
  os << "H2 matrix: N = " << num_points << ", d = " << dim << ", leaf size " << leaf_size
     << ", eta " << eta << " (" << admissibility << "), m " << cheb_points << (symmetric ? ", symmetric" : "") << "\n"
     << "  levels " << num_levels << ", leaves " << num_leaves << ", coupling blocks "
     << num_coupling_blocks << ", dense blocks " << num_dense_blocks << " ("
     << num_dense_stored_blocks << " stored)\n"
     << "  max coupling/row " << max_coupling_per_row << ", max dense/row " << max_dense_per_row
     << ", sparsity constant " << sparsity_constant << "\n"
     << "  level  coupling  dense  rank(min..max)\n";
  for (int l = 0; l < num_levels; ++l)
    os << "  " << std::setw(5) << l << std::setw(10) << coupling_blocks_per_level[l]
       << std::setw(7) << dense_blocks_per_level[l] << "  " << min_rank_per_level[l] << ".."
       << max_rank_per_level[l] << "\n";
  os << memory.summary();
  return os.str();
}

std::string H2Structure::json() const {
  std::ostringstream os;
  os << "{\"dim\":" << dim << ",\"num_points\":" << num_points << ",\"leaf_size\":" << leaf_size
     << ",\"num_levels\":" << num_levels << ",\"num_leaves\":" << num_leaves
     << ",\"eta\":" << eta << ",\"admissibility\":\"" << admissibility << "\""
     << ",\"cheb_points\":" << cheb_points
     << ",\"symmetric\":" << (symmetric ? "true" : "false")
     << ",\"coupling_blocks_per_level\":" << jsonArray(coupling_blocks_per_level)
     << ",\"dense_blocks_per_level\":" << jsonArray(dense_blocks_per_level)
     << ",\"max_rank_per_level\":" << jsonArray(max_rank_per_level)
     << ",\"min_rank_per_level\":" << jsonArray(min_rank_per_level)
     << ",\"num_coupling_blocks\":" << num_coupling_blocks
     << ",\"num_dense_blocks\":" << num_dense_blocks
     << ",\"num_dense_stored_blocks\":" << num_dense_stored_blocks
     << ",\"max_coupling_per_row\":" << max_coupling_per_row
     << ",\"max_dense_per_row\":" << max_dense_per_row
     << ",\"sparsity_constant\":" << sparsity_constant << ",\"memory\":" << memory.json() << "}";
  return os.str();
}

}  // namespace frach2
