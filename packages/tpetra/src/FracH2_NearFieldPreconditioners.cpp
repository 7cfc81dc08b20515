// The near field as a Tpetra::CrsMatrix and the Ifpack2 / MueLu preconditioners on it
// (FracH2_NearFieldPreconditioners.hpp).  The only translation unit with Ifpack2 and MueLu
// headers: they are heavy, and Debian's Trilinos instantiates both for FracH2's types.
#include "FracH2_NearFieldPreconditioners.hpp"
#include "FracH2_Timers.hpp"

#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Matrix.hpp"

#include <Ifpack2_Factory.hpp>
#include <MueLu_CreateTpetraPreconditioner.hpp>
#include <MueLu_ParameterListInterpreter.hpp>
#include <Teuchos_CommHelpers.hpp>
#include <Teuchos_DefaultSerialComm.hpp>
#include <Tpetra_CrsMatrix.hpp>
#include <Tpetra_Export.hpp>
#include <Tpetra_Import.hpp>
#include <Tpetra_Vector.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

namespace frach2 {

namespace {
using DistOp = DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
using index_type = ClusterTree::index_type;

// The dense blocks of A's part, block row by block row: visit(t, s, value(a, b)) for every leaf
// t of this rank and every near leaf s of t, value(a, b) = K at (point a of t, point b of s).
// A symmetric part stores a pair (t, s) of two of its own rows once (as (min, max)): the other
// reads it transposed (FracH2_H2Matrix.hpp, layout; the host apply's phase 5a reads the same way).
template <class Visit>
void forEachDenseBlock(const DistOp::matrix_type& K, Visit&& visit) {
  const ClusterTree& T = *K.clusterTreePtr();
  const int L = T.leafLevel();
  const index_type lb = K.share().row_begin[L], le = K.share().row_end[L];
  const auto ptr = K.denseRowPtr();
  const auto col = K.denseCol();
  const auto off = K.denseOffset();
  const double* D = K.dense().data();
  const bool pairsOnce = K.isSymmetric();
  for (index_type t = lb; t < le; ++t) {
    const index_type nt = T.end(t) - T.begin(t);
    for (index_type bb = ptr(t - lb); bb < ptr(t - lb + 1); ++bb) {
      const index_type s = col(bb);
      const index_type ns = T.end(s) - T.begin(s);
      const double* Db = D + off(bb);
      const bool mirrored = pairsOnce && s >= lb && s < le && s < t;  // stored as (s, t), |s| x |t|
      if (mirrored)
        visit(t, s, [=](index_type a, index_type b) { return Db[b * nt + a]; });
      else
        visit(t, s, [=](index_type a, index_type b) { return Db[a * ns + b]; });
    }
  }
}

double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

void defaultMueLuParameters(Teuchos::ParameterList& list) {
  list.set("verbosity", std::string("none"));
  list.set("multigrid algorithm", std::string("sa"));
  list.set("smoother: type", std::string("RELAXATION"));
  list.sublist("smoother: params").set("relaxation: type", std::string("Symmetric Gauss-Seidel"));
}

Teuchos::RCP<const crs_matrix_type> nearFieldMatrix(const DistOp& A, const std::vector<double>& volumes,
                                                    const NearFieldOptions& options, NearFieldStats* stats) {
  Teuchos::TimeMonitor monitor(*frach2Timer("near field matrix"));
  const double scale = options.scale, dropTolerance = options.drop_tolerance, shift = options.diagonal_shift;
  using Teuchos::RCP;
  using Teuchos::rcp;
  const auto t0 = std::chrono::steady_clock::now();
  const auto& K = A.part();
  const ClusterTree& T = *K.clusterTreePtr();
  const auto treeMap = A.treeMap();
  const auto comm = treeMap->getComm();
  if (static_cast<index_type>(volumes.size()) != T.numPoints())
    throw std::invalid_argument("nearFieldMatrix: " + std::to_string(volumes.size()) + " volumes for " +
                                std::to_string(T.numPoints()) + " points (expected one per point)");
  if (!(dropTolerance >= 0.0 && dropTolerance < 1.0))
    throw std::invalid_argument("nearFieldMatrix: drop tolerance " + std::to_string(dropTolerance) +
                                " (expected 0 <= tolerance < 1)");
  if (!std::isfinite(scale) || scale == 0.0)
    throw std::invalid_argument("nearFieldMatrix: scale " + std::to_string(scale) + " (expected finite, non-zero)");
  if (!(shift >= 0.0 && std::isfinite(shift)))
    throw std::invalid_argument("nearFieldMatrix: diagonal shift " + std::to_string(shift) + " (expected >= 0)");
  const auto& perm = T.perm();
  const index_type pointBegin = K.share().point_begin;
  const std::size_t nLocal = treeMap->getNodeNumElements();
  if (static_cast<index_type>(nLocal) != K.share().point_end - pointBegin)
    throw std::logic_error("nearFieldMatrix: the tree map and the operator's part disagree");
  // The tree map's local row of cluster position c is c - pointBegin (makeTreeMap's order).

  // The column map: this rank's points first (in row order, as Tpetra likes), then the other
  // ranks' points its blocks read, in cluster order.
  std::vector<GlobalOrdinal> colGids;
  colGids.reserve(nLocal);
  for (std::size_t i = 0; i < nLocal; ++i) colGids.push_back(treeMap->getGlobalElement(static_cast<LocalOrdinal>(i)));
  std::vector<LocalOrdinal> colOfCluster(static_cast<std::size_t>(T.numPoints()), -1);
  for (std::size_t i = 0; i < nLocal; ++i) colOfCluster[pointBegin + i] = static_cast<LocalOrdinal>(i);
  forEachDenseBlock(K, [&](index_type, index_type s, const auto&) {
    for (index_type c = T.begin(s); c < T.end(s); ++c)
      if (colOfCluster[c] < 0) {
        colOfCluster[c] = static_cast<LocalOrdinal>(colGids.size());
        colGids.push_back(static_cast<GlobalOrdinal>(perm[c]));
      }
  });
  const RCP<const map_type> colMap = rcp(new map_type(Teuchos::OrdinalTraits<Tpetra::global_size_t>::invalid(),
                                                      Teuchos::ArrayView<const GlobalOrdinal>(colGids), 0, comm));
  // The diagonal on the column map (the drop rule needs a_jj of the other ranks' columns).
  std::vector<double> diagCol(colGids.size(), 0.0);
  if (dropTolerance > 0) {
    Tpetra::Vector<Scalar, LocalOrdinal, GlobalOrdinal, Node> dRow(treeMap), dCol(colMap);
    {
      auto d = dRow.getLocalViewHost(Tpetra::Access::OverwriteAll);
      forEachDenseBlock(K, [&](index_type t, index_type s, const auto& value) {
        if (s != t) return;
        for (index_type a = 0; a < T.end(t) - T.begin(t); ++a) {
          const index_type c = T.begin(t) + a;
          d(c - pointBegin, 0) = std::fabs(scale * value(a, a) * volumes[perm[c]]);
        }
      });
    }
    dCol.doImport(dRow, Tpetra::Import<LocalOrdinal, GlobalOrdinal, Node>(treeMap, colMap), Tpetra::INSERT);
    auto d = dCol.getLocalViewHost(Tpetra::Access::ReadOnly);
    for (std::size_t j = 0; j < diagCol.size(); ++j) diagCol[j] = d(j, 0);
  }
  // Two passes over the blocks: count each row's kept entries, then insert them.
  std::int64_t dropped = 0;
  auto keep = [&](LocalOrdinal row, LocalOrdinal colLocal, double v) {
    if (dropTolerance == 0 || row == colLocal) return true;
    return std::fabs(v) >= dropTolerance * std::sqrt(diagCol[row] * diagCol[colLocal]);
  };
  std::vector<std::size_t> count(nLocal, 0);
  forEachDenseBlock(K, [&](index_type t, index_type s, const auto& value) {
    for (index_type a = 0; a < T.end(t) - T.begin(t); ++a) {
      const LocalOrdinal row = static_cast<LocalOrdinal>(T.begin(t) + a - pointBegin);
      for (index_type b = 0; b < T.end(s) - T.begin(s); ++b) {
        const index_type c = T.begin(s) + b;
        if (keep(row, colOfCluster[c], scale * value(a, b) * volumes[perm[c]]))
          ++count[row];
        else
          ++dropped;
      }
    }
  });
  const RCP<crs_matrix_type> M =
      rcp(new crs_matrix_type(treeMap, colMap, Teuchos::ArrayView<const std::size_t>(count)));
  std::vector<LocalOrdinal> cols;
  std::vector<Scalar> vals;
  // Row by row: a leaf's rows gather their entries over all of the leaf's near blocks.
  std::vector<std::vector<LocalOrdinal>> rowCols;
  std::vector<std::vector<Scalar>> rowVals;
  index_type current = -1;
  auto flush = [&] {
    if (current < 0) return;
    for (std::size_t a = 0; a < rowCols.size(); ++a) {
      const LocalOrdinal row = static_cast<LocalOrdinal>(T.begin(current) + a - pointBegin);
      M->insertLocalValues(row, Teuchos::ArrayView<const LocalOrdinal>(rowCols[a]),
                           Teuchos::ArrayView<const Scalar>(rowVals[a]));
    }
  };
  forEachDenseBlock(K, [&](index_type t, index_type s, const auto& value) {
    const index_type nt = T.end(t) - T.begin(t);
    if (t != current) {
      flush();
      current = t;
      rowCols.assign(static_cast<std::size_t>(nt), {});
      rowVals.assign(static_cast<std::size_t>(nt), {});
    }
    for (index_type a = 0; a < nt; ++a) {
      const LocalOrdinal row = static_cast<LocalOrdinal>(T.begin(t) + a - pointBegin);
      for (index_type b = 0; b < T.end(s) - T.begin(s); ++b) {
        const index_type c = T.begin(s) + b;
        double v = scale * value(a, b) * volumes[perm[c]];
        if (colOfCluster[c] == row) v += shift * std::fabs(v);
        if (keep(row, colOfCluster[c], v)) {
          rowCols[a].push_back(colOfCluster[c]);
          rowVals[a].push_back(v);
        }
      }
    }
  });
  flush();
  M->fillComplete(treeMap, treeMap);

  RCP<const crs_matrix_type> result = M;
  const auto rowMap = A.getRangeMap();
  if (!rowMap->isSameAs(*treeMap)) {
    // A's own map differs from the tree map: the rows move there (one Export), so that the
    // preconditioners' maps are A's.
    RCP<crs_matrix_type> B = rcp(new crs_matrix_type(rowMap, 0));
    B->doExport(*M, Tpetra::Export<LocalOrdinal, GlobalOrdinal, Node>(treeMap, rowMap), Tpetra::INSERT);
    B->fillComplete(rowMap, rowMap);
    result = B;
  }
  if (stats) {
    stats->local_entries = static_cast<std::int64_t>(result->getNodeNumEntries());
    stats->global_entries = static_cast<std::int64_t>(result->getGlobalNumEntries());
    long long d = dropped, all = 0;
    Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, 1, &d, &all);
    stats->dropped_entries = all;
    stats->local_bytes = 12.0 * static_cast<double>(stats->local_entries);
    double sec = secondsSince(t0), slowest = 0;
    Teuchos::reduceAll(*comm, Teuchos::REDUCE_MAX, 1, &sec, &slowest);
    stats->seconds = slowest;
  }
  return result;
}

std::vector<LocalOrdinal> leafOfLocalRow(const DistOp& A, const crs_matrix_type& M) {
  const ClusterTree& T = *A.part().clusterTreePtr();
  const int L = T.leafLevel();
  // the leaf of every cluster position, then of each local row's point; numbered 0, 1, ... in the
  // order the local rows meet them (a leaf split over ranks: each rank its own piece as a block)
  std::vector<index_type> leafOfPosition(static_cast<std::size_t>(T.numPoints()));
  for (index_type t = ClusterTree::levelBegin(L); t < T.numNodes(); ++t)
    for (index_type c = T.begin(t); c < T.end(t); ++c) leafOfPosition[c] = t;
  const auto& rowMap = *M.getRowMap();
  std::vector<LocalOrdinal> block(rowMap.getNodeNumElements());
  std::vector<LocalOrdinal> number(static_cast<std::size_t>(T.numNodes()), -1);
  LocalOrdinal next = 0;
  for (std::size_t r = 0; r < block.size(); ++r) {
    const auto g = rowMap.getGlobalElement(static_cast<LocalOrdinal>(r));
    const index_type t = leafOfPosition[T.iperm()[g]];
    if (number[t] < 0) number[t] = next++;
    block[r] = number[t];
  }
  return block;
}

Teuchos::RCP<const operator_type> createIfpack2Preconditioner(const Teuchos::RCP<const crs_matrix_type>& M,
                                                              const std::string& type,
                                                              const Teuchos::ParameterList& params,
                                                              const std::vector<LocalOrdinal>* blockOfLocalRow) {
  using row_matrix_type = Tpetra::RowMatrix<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  if (M.is_null()) throw std::invalid_argument("createIfpack2Preconditioner: the matrix is null");
  Teuchos::RCP<Ifpack2::Preconditioner<Scalar, LocalOrdinal, GlobalOrdinal, Node>> P;
  const std::string who = "Ifpack2 preconditioner \"" + type + "\": ";
  try {
    P = Ifpack2::Factory::create<row_matrix_type>(type, M);
  } catch (const std::exception& e) {
    throw std::invalid_argument(who + e.what());
  }
  if (P.is_null()) throw std::invalid_argument(who + "Ifpack2::Factory does not know this type");
  Teuchos::ParameterList list(params);
  if (type == "BLOCK_RELAXATION" && M->getComm()->getSize() > 1 && list.isType<std::string>("relaxation: type")) {
    // Ifpack2 13.2's block Gauss-Seidel dereferences a null vector on more than one rank (a
    // segfault in ContainerImpl::DoGSBlock): refused by name.
    const std::string r = list.get<std::string>("relaxation: type");
    if (r == "Gauss-Seidel" || r == "Symmetric Gauss-Seidel")
      throw std::invalid_argument(who + "\"relaxation: type\" = \"" + r + "\" crashes Ifpack2 13.2 on more than one "
                                  "MPI rank (this run has " + std::to_string(M->getComm()->getSize()) +
                                  "); use \"Jacobi\" (the default) or one rank");
  }
  if (type == "BLOCK_RELAXATION" && blockOfLocalRow && !list.isParameter("partitioner: type")) {
    if (blockOfLocalRow->size() != M->getNodeNumRows())
      throw std::invalid_argument(who + "the block of each local row: " + std::to_string(blockOfLocalRow->size()) +
                                  " entries for " + std::to_string(M->getNodeNumRows()) + " rows");
    LocalOrdinal parts = 0;
    for (LocalOrdinal b : *blockOfLocalRow) parts = std::max(parts, b + 1);
    Teuchos::ArrayRCP<LocalOrdinal> map(blockOfLocalRow->size());
    std::copy(blockOfLocalRow->begin(), blockOfLocalRow->end(), map.begin());
    list.set("partitioner: type", std::string("user"));
    list.set("partitioner: map", map);
    list.set("partitioner: local parts", parts);
  }
  // The leaves' blocks are dense (Ifpack2's default container keeps only their tridiagonal part,
  // which is no preconditioner of a dense kernel: CG breaks down).
  if (type == "BLOCK_RELAXATION" && !list.isParameter("relaxation: container"))
    list.set("relaxation: container", std::string("Dense"));
  try {
    P->setParameters(list);
  } catch (const std::exception& e) {
    throw std::invalid_argument(who + e.what());
  }
  try {
    P->initialize();
    P->compute();
  } catch (const std::exception& e) {
    throw std::runtime_error(who + e.what());
  }
  return P;
}

Teuchos::RCP<const operator_type> createMueLuPreconditioner(const Teuchos::RCP<const crs_matrix_type>& M,
                                                            const Teuchos::ParameterList& params,
                                                            const ParticleSet* particles) {
  if (M.is_null()) throw std::invalid_argument("createMueLuPreconditioner: the matrix is null");
  Teuchos::ParameterList list(params);
  if (particles) {
    const auto& map = M->getRowMap();
    const int d = particles->dim;
    if (particles->coords.size() != map->getGlobalNumElements() * static_cast<std::size_t>(d))
      throw std::invalid_argument("createMueLuPreconditioner: " + std::to_string(particles->coords.size() / std::max(d, 1)) +
                                  " particles for a matrix of " + std::to_string(map->getGlobalNumElements()) + " rows");
    using coord_mv = Tpetra::MultiVector<double, LocalOrdinal, GlobalOrdinal, Node>;
    auto X = Teuchos::rcp(new coord_mv(map, static_cast<std::size_t>(d)));
    {
      auto x = X->getLocalViewHost(Tpetra::Access::OverwriteAll);
      for (std::size_t i = 0; i < map->getNodeNumElements(); ++i) {
        const auto g = map->getGlobalElement(static_cast<LocalOrdinal>(i));
        for (int k = 0; k < d; ++k) x(i, k) = particles->coords[static_cast<std::size_t>(g) * d + k];
      }
    }
    list.sublist("user data").set("Coordinates", X);
  }
  // At least two levels: a one-level MueLu hierarchy (coarse: max size >= N) on several ranks
  // stalls CG (benchmarks/mpi/README.md); unless given, the coarse level is at most
  // min(1000, N / 8) rows.
  if (!list.isParameter("coarse: max size")) {
    const auto n = static_cast<long long>(M->getGlobalNumRows());
    list.set("coarse: max size", static_cast<int>(std::max(16LL, std::min(1000LL, n / 8))));
  }
  Teuchos::RCP<Tpetra::Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>> op =
      Teuchos::rcp_const_cast<crs_matrix_type>(M);
  try {
    return MueLu::CreateTpetraPreconditioner<Scalar, LocalOrdinal, GlobalOrdinal, Node>(op, list);
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string("MueLu preconditioner: ") + e.what());
  }
}

namespace {
// A 4 x 4 diagonal matrix on this process alone (the validators' stand-in).
Teuchos::RCP<const crs_matrix_type> tinyDiagonalMatrix() {
  const auto self = Teuchos::rcp(new Teuchos::SerialComm<int>());
  const auto map = Teuchos::rcp(new map_type(4, 0, self));
  auto M = Teuchos::rcp(new crs_matrix_type(map, 1));
  for (GlobalOrdinal g = 0; g < 4; ++g) {
    const GlobalOrdinal c[1] = {g};
    const Scalar v[1] = {2.0 + g};
    M->insertGlobalValues(g, Teuchos::ArrayView<const GlobalOrdinal>(c, 1), Teuchos::ArrayView<const Scalar>(v, 1));
  }
  M->fillComplete();
  return M;
}
}  // namespace

void validateIfpack2Parameters(const std::string& type, const Teuchos::ParameterList& params) {
  try {
    const std::vector<LocalOrdinal> blocks = {0, 0, 1, 1};
    createIfpack2Preconditioner(tinyDiagonalMatrix(), type, params, &blocks);
  } catch (const std::exception& e) {
    throw std::invalid_argument(e.what());
  }
}

void validateMueLuParameters(const Teuchos::ParameterList& params) {
  // MueLu's interpreter validates the list against its master list (names, types, values of
  // choices) without a matrix (a hierarchy of a tiny matrix crashes MueLu 13.2's describe()).
  Teuchos::ParameterList list(params);
  try {
    MueLu::ParameterListInterpreter<Scalar, LocalOrdinal, GlobalOrdinal, Node> check(list);
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string("MueLu preconditioner: ") + e.what());
  }
}

}  // namespace frach2
