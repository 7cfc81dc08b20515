// The H^2 operator A = K diag(V) distributed over the MPI ranks of its map: each rank holds
// one part of K (sliceH2Matrix, FracH2_H2Slice.hpp: the block rows of its whole subtrees of
// the cluster tree, TreePartition) and exchanges per apply only
//   - the x of the points its dense blocks read from other ranks (one Tpetra Import), and
//   - the coefficients x^ of the other ranks' clusters its coupling blocks read (one Tpetra
//     Import over the "hat" index space, after the upsweep of its subtrees),
// instead of gathering the whole input on every rank as H2Operator does.  The rows a rank
// computes are its subtrees' points (makeTreeMap gives that Map); any other row map with
// global indices 0 .. N-1 works too, through one Import of X into the tree map and one
// Export of A X back, both inside apply.  Results agree with H2Operator's to rounding (the
// sums per row run in another order) on any number of ranks.
//
// Memory: the matrix is distributed (each rank stores its share plus the blocks along its
// subtrees' boundary once more; the shared levels above the split are stored on every rank),
// the work arrays of an apply are not yet: x and z in cluster order and x^, y^ are full
// length (N + the coefficient count, per vector) on every rank.
// Built two ways: from the whole K (cut on every rank: the reference in tests), or from the
// rank's part built and compressed on its own (buildCompressedH2MatrixPart, no rank ever holds
// the whole K; frach2 does this).  Both exchanges overlap the local work: the halo points are
// posted before the upsweep of the rank's subtrees and completed before its dense near field,
// its x^ posted after that upsweep and completed after the dense near field (the host apply;
// H2Matrix::HatExchange says the order).
#pragma once

#include "FracH2_DeviceMatrix.hpp"
#include "FracH2_TpetraTypes.hpp"

#include <Kokkos_Core.hpp>
#include <Teuchos_RCP.hpp>
#include <Tpetra_Export_decl.hpp>
#include <Tpetra_Import_decl.hpp>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace frach2 {

template <class Device>
class H2Matrix;
struct TreePartition;

template <class SC, class LO, class GO, class NO>
class DistributedH2Operator : public Tpetra::Operator<SC, LO, GO, NO> {
 public:
  using map_type = Tpetra::Map<LO, GO, NO>;
  using mv_type = Tpetra::MultiVector<SC, LO, GO, NO>;
  using host_device = Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>;
  using matrix_type = H2Matrix<host_device>;

  /// rowMap: the operator's domain and range (global indices 0 .. N-1, the points' input order,
  /// any distribution); K: the H^2 matrix of the kernel on all N points (the same on every
  /// rank; only this rank's part is kept); volumes: V_j, N entries, input order.
  /// Errors (std::invalid_argument, on every rank alike): a null K, sizes that differ, global
  /// indices that are not 0 .. N-1, more ranks than leaf clusters.
  DistributedH2Operator(const Teuchos::RCP<const map_type>& rowMap, const matrix_type& K,
                        const std::vector<double>& volumes);
  /// The same from this rank's part alone, built where it lives (buildCompressedH2MatrixPart
  /// with a CommPartExchange over rowMap's Comm: no rank ever holds the whole K).  Errors as
  /// above, and a part that is not part (rank) of (number of ranks).  The part may come from any
  /// TreePartition (PartitionRule): treeMap() is then its points, and rowMap reaches it by Import.
  DistributedH2Operator(const Teuchos::RCP<const map_type>& rowMap, std::shared_ptr<const matrix_type> part,
                        const std::vector<double>& volumes);
  ~DistributedH2Operator() override;

  Teuchos::RCP<const map_type> getDomainMap() const override { return rowMap_; }
  Teuchos::RCP<const map_type> getRangeMap() const override { return rowMap_; }
  bool hasTransposeApply() const override { return false; }
  /// Y = beta Y + alpha A X (NO_TRANS only); beta == 0 overwrites Y, NaNs included.
  void apply(const mv_type& X, mv_type& Y, Teuchos::ETransp mode = Teuchos::NO_TRANS,
             SC alpha = Teuchos::ScalarTraits<SC>::one(),
             SC beta = Teuchos::ScalarTraits<SC>::zero()) const override;

  /// One line: N, ranks, this rank's part (levels, leaves, bytes), where it applies.
  std::string description() const override;
  /// description(); from Teuchos::VERB_MEDIUM also this rank's rows, halo and exchange sizes
  /// (every rank prints its own line: not collective).
  void describe(Teuchos::FancyOStream& out,
                const Teuchos::EVerbosityLevel verbLevel = Teuchos::Describable::verbLevel_default) const override;

  /// The rows this rank computes (its subtrees' points; makeTreeMap's Map).
  Teuchos::RCP<const map_type> treeMap() const { return treeMap_; }
  /// This rank's part of K.
  const matrix_type& part() const { return *part_; }
  std::shared_ptr<const matrix_type> partPtr() const { return part_; }

  /// Per apply of one vector, this rank: values received (halo points, halo x^) and the
  /// ranks they come from; bytes this rank's part stores.
  struct ExchangeStats {
    std::int64_t halo_points = 0, halo_coefficients = 0;
    int point_neighbours = 0, coefficient_neighbours = 0;
    std::int64_t stored_bytes = 0;
  };
  const ExchangeStats& exchangeStats() const { return stats_; }
  /// The two exchanges overlapped with the apply's own work (the default: posted before the
  /// work that does not need them, completed where it does, H2Matrix::HatExchange) or, false,
  /// each a blocking Import before the work that reads it (for measurements: benchmarks/mpi).
  void setOverlapExchanges(bool overlap) { overlap_ = overlap; }

  /// Operator/H2/Execution space: "Host" (the default: this process applies its part) or "Cuda":
  /// the whole matrix is copied to the GPU by FracH2's CUDA operator library (loadDeviceMatrix,
  /// FracH2_DeviceMatrix.hpp; `library`: Operator/H2/Device library, "" = the default search) and
  /// every apply copies x (cluster order, volumes applied) there and K x back.  Cuda needs the
  /// whole matrix, i.e. one MPI rank (std::invalid_argument otherwise, and for another space);
  /// the library's refusal (no device, too little memory: both numbers) is its std::runtime_error.
  void setExecutionSpace(const std::string& space, const std::string& library = "");
  /// The device copy that applies (null: the host).
  std::shared_ptr<const DeviceMatrix> deviceMatrix() const { return device_; }

 private:
  /// The row map (ids 0 .. N-1, N > 0) and the sizes of the matrix and the volumes; sets n_.
  void checkRowMap(std::int64_t matrix_rows, std::size_t num_volumes);
  void setUp(const std::vector<double>& volumes);  // the halos and Imports of part_
  /// apply for one rank with the whole matrix and the row map 0 .. N-1 in order (direct_).
  void directApply(const mv_type& X, mv_type& Y, SC alpha, SC beta) const;
  Teuchos::RCP<const map_type> rowMap_, treeMap_, pointColMap_, hatMap_, hatColMap_;
  Teuchos::RCP<const Tpetra::Import<LO, GO, NO>> toTree_, pointHalo_, hatHalo_;
  Teuchos::RCP<const Tpetra::Export<LO, GO, NO>> fromTree_;
  std::shared_ptr<const matrix_type> part_;
  std::vector<std::int64_t> colPointCluster_;  ///< cluster position of each point of pointColMap_
  std::vector<double> colVolume_;              ///< V of each point of pointColMap_
  std::vector<std::int64_t> hatOwned_;         ///< x^ rows of hatMap_'s entries, in order
  std::vector<std::int64_t> hatHaloRows_;      ///< x^ rows of hatColMap_'s halo entries, in order
  std::int64_t pointBegin_ = 0, n_ = 0;
  /// x (volumes applied) and A x in cluster order, reused by every apply with as many vectors
  /// (full length: the part reads only its points and halo, writes only its rows).
  mutable Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::HostSpace> xc_, z_;
  /// setExecutionSpace("Cuda"); declared after xc_, z_ so that it goes first (it page-locks them)
  std::shared_ptr<DeviceMatrix> device_;
  /// (re)allocates xc_, z_ for nv vectors, telling device_ first
  void ensureClusterBuffers(int nv) const;
  ExchangeStats stats_;
  bool overlap_ = true;
  bool direct_ = false;                  ///< setUp: directApply serves every apply
  mutable Teuchos::RCP<mv_type> ax_;     ///< directApply's A x in row-map order, reused
};

}  // namespace frach2
