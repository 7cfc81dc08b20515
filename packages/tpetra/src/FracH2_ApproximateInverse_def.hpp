#pragma once

#include "FracH2_ApproximateInverse_decl.hpp"
#include "FracH2_DistributedH2Operator_def.hpp"
#include "FracH2_H2Operator_def.hpp"

#include "FracH2_H2Compress.hpp"
#include "FracH2_CommPartExchange.hpp"
#include "FracH2_Hyperpower.hpp"
#include "FracH2_TreePartition.hpp"
#include "FracH2_Timers.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Teuchos_StandardParameterEntryValidators.hpp>
#include <Tpetra_Map.hpp>

#include <chrono>
#include <cmath>
#include <iostream>
#include <sstream>
#include <stdexcept>

namespace frach2 {

namespace detail {
/// The engine's parameters from a validated "Approximate inverse" list.
inline HyperpowerParams toHyperpowerParams(const Teuchos::ParameterList& p) {
  HyperpowerParams hp;
  hp.start = p.get<std::string>("Start") == "Block Jacobi" ? InverseStart::BlockJacobi : InverseStart::ScaledIdentity;
  hp.polynomial = p.get<std::string>("Polynomial") == "Chebyshev" ? InversePolynomial::Chebyshev
                                                                   : InversePolynomial::Hyperpower;
  hp.order = p.get<int>("Order");
  hp.first_order = p.get<int>("First order");
  hp.sigma = p.get<double>("Regularization");
  hp.max_iterations = p.get<int>("Iterations");
  hp.tolerance = p.get<double>("Residual tolerance");
  hp.iterate_eps = p.get<double>("Iterate tolerance");
  hp.loosest_iterate_eps = p.get<double>("Loosest iterate tolerance");
  hp.final_eps = p.get<double>("Final tolerance");
  hp.block_size = p.get<int>("Sample block size");
  hp.seed = static_cast<unsigned>(p.get<int>("Random seed"));
  hp.error_on_divergence = p.get<std::string>("On divergence") == "Error";
  hp.solves = p.get<int>("Time-to-solution solves");
  hp.cg_tolerance = p.get<double>("CG tolerance");
  hp.cg_iteration_seconds = p.get<double>("CG iteration seconds");
  return hp;
}
/// A, or an error naming it if it is null (before the delegating constructor reads it).
template <class Op>
const Teuchos::RCP<const Op>& nonNullOperator(const Teuchos::RCP<const Op>& A) {
  if (A.is_null()) throw std::invalid_argument("Approximate inverse: the operator is null");
  return A;
}
}  // namespace detail

template <class SC, class LO, class GO, class NO>
ApproximateInverse<SC, LO, GO, NO>::ApproximateInverse(const Teuchos::RCP<const map_type>& rowMap,
                                                       std::shared_ptr<const matrix_type> K,
                                                       std::vector<double> volumes)
    : rowMap_(rowMap), K_(std::move(K)), volumes_(std::move(volumes)), params_(*getValidParameters()) {
  if (rowMap_.is_null()) throw std::invalid_argument("Approximate inverse: the row map is null");
  if (!K_) throw std::invalid_argument("Approximate inverse: the H2 matrix is null");
  // (a part of a distributed K: compute() builds the inverse distributed, after checking on
  // every rank together that each holds its own part)
  const auto n = static_cast<std::int64_t>(rowMap_->getGlobalNumElements());
  if (K_->numRows() != n || static_cast<std::int64_t>(volumes_.size()) != n)
    throw std::invalid_argument("Approximate inverse: the H2 matrix has " + std::to_string(K_->numRows()) +
                                " rows and " + std::to_string(volumes_.size()) + " volumes, expected the row map's " +
                                std::to_string(n));
}

template <class SC, class LO, class GO, class NO>
ApproximateInverse<SC, LO, GO, NO>::ApproximateInverse(const Teuchos::RCP<const h2_operator_type>& A)
    : ApproximateInverse(detail::nonNullOperator(A)->getDomainMap(), detail::nonNullOperator(A)->matrixPtr(),
                         detail::nonNullOperator(A)->volumes()) {}

template <class SC, class LO, class GO, class NO>
ApproximateInverse<SC, LO, GO, NO>::~ApproximateInverse() = default;

template <class SC, class LO, class GO, class NO>
Teuchos::RCP<const Teuchos::ParameterList> ApproximateInverse<SC, LO, GO, NO>::getValidParameters() {
  auto p = Teuchos::rcp(new Teuchos::ParameterList("Approximate inverse"));
  auto intRange = [](int lo, int hi) { return Teuchos::rcp(new Teuchos::EnhancedNumberValidator<int>(lo, hi)); };
  auto dblRange = [](double lo, double hi) { return Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(lo, hi)); };
  p->set("Polynomial", std::string("Hyperpower"),
         "The polynomial of each iteration X <- X q(At X): \"Hyperpower\" (the paper's q = I + R + ... + "
         "R^(v-1)) or \"Chebyshev\" (residual polynomial smallest on the interval holding the spectrum: same "
         "cost, far smaller residuals when -A + sigma I is well conditioned, but oscillating high-rank iterates "
         "that the sampling cannot compress when it is not, as for the fractional Laplacian with small sigma)",
         Teuchos::rcp(new Teuchos::StringValidator(Teuchos::tuple<std::string>("Chebyshev", "Hyperpower"))));
  p->set("Start", std::string("Block Jacobi"),
         "The first iterate: \"Block Jacobi\" (the iteration runs on D^{-1/2} At D^{-1/2}, D the diagonal "
         "blocks of At = -A + sigma I on the k-d tree's leaves, from X'_0 = I / its lambda_max, and returns X = "
         "D^{-1/2} X' D^{-1/2}: better conditioned, so fewer iterations that only rescale; measured 1.7x faster "
         "at N = 25,921 with fewer CG iterations; residuals are then in the norm of D^{-1}) or \"Scaled "
         "identity\" (the paper's X_0 = I / lambda_max(At))",
         Teuchos::rcp(new Teuchos::StringValidator(Teuchos::tuple<std::string>("Block Jacobi", "Scaled identity"))));
  p->set("Order", 4, "Degree v >= 2 of the residual polynomial per iteration (2 = Newton-Schulz for Hyperpower; the "
         "paper uses 8 and 16). Ten iterations of order 4 compute the polynomial of the paper's five of order 16 "
         "((1 - mu)^16 = ((1 - mu)^4)^4) with 7 instead of 31 products per sampled column and iteration pair: "
         "measured 2x faster, the same residual and CG iterations", intRange(2, 64));
  p->set("First order", 0, "Degree of the first iteration (0 = Order); it multiplies by At only, so a higher "
         "degree there is cheap", intRange(0, 1024));
  p->set("Regularization", 1e-4, "sigma >= 0: the inverse is that of -A + sigma I (the paper's 1e-4)",
         dblRange(0.0, 1e300));
  p->set("Iterations", 10, "At most this many hyperpower iterations (>= 1)", intRange(1, 1000));
  p->set("Residual tolerance", 0.7,
         "Stop when the estimate of ||(-A + sigma I) X - I||_2 is below this (in [0, 1); 0 = run all Iterations). "
         "0.7 (cond(At X) < 5.7): at N = 25,921 this stops after 6 iterations at every alpha, CG needs 21-50 "
         "iterations (alpha 1.9 ... 1.1; 14-50 after a 7th iteration to < 0.2), and one iteration more costs as much "
         "as ~250 CG iterations there",
         dblRange(0.0, 1.0));
  p->set("Time-to-solution solves", 0,
         "0 = off; n >= 1: also stop when the next iteration is predicted to cost more than the CG time it "
         "saves over n solves with this inverse (its residual r bounds CG's iterations by sqrt((1+r)/(1-r))/2 "
         "ln(2/CG tolerance); the next iterate's r by r^Order; its cost by this one's x its growth). frach2's "
         "Preconditioner = Automatic sets it to Number of solves when it picks the inverse",
         intRange(0, 1 << 30));
  p->set("CG tolerance", 1e-10, "Time-to-solution solves: the relative residual the CG solves stop at, in (0, 1)",
         dblRange(0.0, 1.0));
  p->set("CG iteration seconds", 0.0,
         "Time-to-solution solves: seconds of one CG iteration with the inverse (0 = twice one apply of the "
         "iterate, measured: the operator and the inverse are of about one size)",
         dblRange(0.0, 1e300));
  p->set("Iterate tolerance", 1e-5, "Relative accuracy of the iterates (sampling and compression), in (0, 1): "
         "the tightest; early iterates, small in norm, get a looser one (see Loosest iterate tolerance)",
         dblRange(0.0, 1.0));
  p->set("Loosest iterate tolerance", 1e-3,
         "Graded tolerances: iterate p is built to min(this, max(Iterate tolerance, 0.1 / kappa_p)), kappa_p = "
         "min(v_1 v_2 ... v_p, lambda_max / sigma) the bound of lambda_max ||X_p||, so that its error moves "
         "(-A + sigma I) X by <= 0.1; in (0, 1); <= Iterate tolerance: every iterate at Iterate tolerance",
         dblRange(0.0, 1.0));
  p->set("Final tolerance", 1e-5,
         "Relative accuracy the returned iterate is recompressed to, in (0, 1); if that pushes "
         "||(-A + sigma I) X - I||_2 past max(0.1, 1.5 x its value before) or to 1, the iterate is kept (a "
         "warning: the error a recompression adds is ~ cond x its tolerance)",
         dblRange(0.0, 1.0));
  p->set("Operator tolerance", 1e-6,
         "The operator's H2 matrix is recompressed to this (relative) for the products of the iterations, "
         "in (0, 1); the Krylov solver still uses the operator itself",
         dblRange(0.0, 1.0));
  p->set("Sample block size", 64, "Columns per product of the sampling (>= 1)", intRange(1, 1 << 20));
  p->set("Random seed", 1, "Seed of the Gaussian samples and the power iterations", intRange(0, 1 << 30));
  p->set("On divergence", std::string("Best iterate"),
         "When the iteration diverges (the residual estimate above 1.5, or growing above 1): \"Best iterate\" "
         "returns the earlier iterate with the smallest estimate if that is < 1 (a valid preconditioner; a "
         "warning), else an error; \"Error\" always stops with an error naming sigma and the tolerances",
         Teuchos::rcp(new Teuchos::StringValidator(Teuchos::tuple<std::string>("Best iterate", "Error"))));
  p->set("Verbose", false, "Print one line per hyperpower iteration (residual estimate, time) on rank 0");
  return p;
}

template <class SC, class LO, class GO, class NO>
void ApproximateInverse<SC, LO, GO, NO>::setParameters(const Teuchos::ParameterList& params) {
  Teuchos::ParameterList p(params);
  try {
    p.validateParametersAndSetDefaults(*getValidParameters());
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string("Approximate inverse: ") + e.what());
  }
  // The ranges the validators cannot express (open ends) are the engine's own checks.
  detail::checkHyperpowerParams(detail::toHyperpowerParams(p));
  if (!(p.get<double>("Operator tolerance") > 0 && p.get<double>("Operator tolerance") < 1))
    throw std::invalid_argument("Approximate inverse: \"Operator tolerance\" = " +
                                std::to_string(p.get<double>("Operator tolerance")) + " must be in (0, 1)");
  params_ = p;
  computed_ = false;
}

template <class SC, class LO, class GO, class NO>
void ApproximateInverse<SC, LO, GO, NO>::initialize() {
  const auto& v = volumes_;
  volume_ = v.empty() ? 0.0 : v[0];
  for (std::size_t i = 1; i < v.size(); ++i)
    if (std::fabs(v[i] - volume_) > 1e-12 * std::fabs(volume_)) {
      std::ostringstream os;
      os << "Approximate inverse: the particle volumes are not uniform (V_0 = " << volume_ << ", V_" << i << " = "
         << v[i] << "): -A = -K diag(V) is then not symmetric and hyperpower iterations for an SPD operator "
         << "do not apply; use Solver = GMRES with Preconditioner = Block Jacobi";
      throw std::invalid_argument(os.str());
    }
  if (!(volume_ > 0)) throw std::invalid_argument("Approximate inverse: the particle volume must be > 0");
  if (!K_->isSymmetric())
    throw std::invalid_argument("Approximate inverse: the operator's kernel is not symmetric");
  initialized_ = true;
}

template <class SC, class LO, class GO, class NO>
std::string ApproximateInverse<SC, LO, GO, NO>::description() const {
  std::ostringstream os;
  os << "frach2::ApproximateInverse: N = " << rowMap_->getGlobalNumElements() << ", sigma = "
     << (params_.isParameter("Regularization") ? params_.get<double>("Regularization") : 1e-4);
  if (!computed_) {
    os << (initialized_ ? ", initialized, not computed" : ", not initialized");
    return os.str();
  }
  os << ", " << stats_->iterations.size() << " hyperpower iterations in " << compute_seconds_
     << " s, residual estimate ||(-A + sigma I) X - I||_2 ~ " << stats_->final_residual << ", this rank's part "
     << X_->part().memoryStats().totalBytes() / 1e6 << " MB";
  return os.str();
}

template <class SC, class LO, class GO, class NO>
void ApproximateInverse<SC, LO, GO, NO>::describe(Teuchos::FancyOStream& out,
                                                  const Teuchos::EVerbosityLevel verbLevel) const {
  if (verbLevel == Teuchos::VERB_NONE || rowMap_->getComm()->getRank() != 0) return;
  out << description() << "\n";
  if (verbLevel >= Teuchos::VERB_MEDIUM && computed_)
    for (std::size_t k = 0; k < stats_->iterations.size(); ++k)
      out << "  iteration " << k + 1 << ": residual estimate " << stats_->iterations[k].residual << "\n";
}

template <class SC, class LO, class GO, class NO>
void ApproximateInverse<SC, LO, GO, NO>::compute() {
  static const Teuchos::RCP<Teuchos::Time> timer = frach2Timer("approximate inverse compute");
  Teuchos::TimeMonitor monitor(*timer);
  if (!initialized_) initialize();
  const auto t0 = std::chrono::steady_clock::now();
  HyperpowerParams hp = detail::toHyperpowerParams(params_);
  const bool verbose = params_.get<bool>("Verbose") && rowMap_->getComm()->getRank() == 0;
  if (verbose) hp.log = &std::cout;
  // Every rank runs the same iterations; the time-to-solution rule's timings differ between
  // ranks, so its inputs are agreed (the largest): every rank stops at the same iterate.
  const auto comm = rowMap_->getComm();
  hp.agree = [comm](double v) {
    double r = v;
    Teuchos::reduceAll(*comm, Teuchos::REDUCE_MAX, 1, &v, &r);
    return r;
  };
  // The products run on a cheaper copy of the operator (the answer does not depend on it).
  CompressionParams cp;
  cp.eps = params_.get<double>("Operator tolerance");
  auto st = std::make_shared<HyperpowerStats>();
  X_ = Teuchos::null;
  if (!K_->share().whole()) {
    // DISTRIBUTED (FracH2_Hyperpower.hpp): every rank samples and compresses its part of each
    // iterate, the products through the parts' applies; no rank holds the whole K or iterate.
    // Each rank must hold its own part of one TreePartition (partitionTree's, or a coarser one
    // split at or above the top coupling level, PartitionRule): the partition is gathered from
    // every rank's share and checked on all alike, so that all throw together.
    std::string wrong;
    TreePartition partition;
    const TreeShare& sh = K_->share();
    const int P = comm->getSize();
    const ClusterTree& T = K_->clusterTree();
    const long long mine[5] = {sh.split, static_cast<long long>(sh.row_begin[sh.split]),
                               static_cast<long long>(sh.row_end[sh.split]), static_cast<long long>(sh.point_begin),
                               static_cast<long long>(sh.point_end)};
    std::vector<long long> all(5 * static_cast<std::size_t>(P));
    Teuchos::gatherAll(*comm, 5, mine, 5 * P, all.data());
    if (sh.parts != P || sh.part != comm->getRank()) {
      wrong = "the H2 matrix is part " + std::to_string(sh.part) + " of " + std::to_string(sh.parts) +
              ", expected this rank's part (" + std::to_string(comm->getRank()) + " of " + std::to_string(P) + ")";
    } else {
      partition.parts = P;
      partition.level = static_cast<int>(all[0]);
      bool consecutive = partition.level >= 0 && partition.level <= T.leafLevel() &&
                         all[1] == ClusterTree::levelBegin(partition.level) && all[3] == 0 &&
                         all[5 * (P - 1) + 2] == ClusterTree::levelEnd(partition.level) &&
                         all[5 * (P - 1) + 4] == T.numPoints();
      for (int r = 0; r < P && consecutive; ++r) {
        const long long* a = &all[5 * static_cast<std::size_t>(r)];
        consecutive = a[0] == partition.level && a[1] < a[2] && a[1] >= ClusterTree::levelBegin(partition.level) &&
                      a[2] <= ClusterTree::levelEnd(partition.level) && a[3] == T.begin(a[1]) &&
                      (r == 0 || (a[1] == a[-5 + 2] && a[3] == a[-5 + 4]));
        partition.node_begin.push_back(a[1]);
        partition.point_begin.push_back(a[3]);
      }
      partition.node_begin.push_back(ClusterTree::levelEnd(std::max(0, partition.level)));
      partition.point_begin.push_back(T.numPoints());
      if (!consecutive) {
        wrong = "the ranks' parts of the H2 matrix are not the parts of one tree partition (build them with "
                "buildCompressedH2MatrixPart, or sliceH2Matrix on one TreePartition)";
      } else {
        const TreeShare expect = shareOf(T, partition, comm->getRank());
        if (expect.row_begin != sh.row_begin || expect.row_end != sh.row_end ||
            expect.transfer_begin != sh.transfer_begin || expect.transfer_end != sh.transfer_end)
          wrong = "the H2 matrix's part is not this rank's part of the tree partition (build it with "
                  "buildCompressedH2MatrixPart, or sliceH2Matrix on one TreePartition)";
      }
    }
    int anyWrong = 0;
    const int mineWrong = wrong.empty() ? 0 : 1;
    Teuchos::reduceAll(*comm, Teuchos::REDUCE_MAX, mineWrong, Teuchos::outArg(anyWrong));
    if (anyWrong)
      throw std::invalid_argument("Approximate inverse: " +
                                  (wrong.empty() ? std::string("another rank's H2 matrix is not its part of the tree "
                                                               "partition (its message says why)")
                                                 : wrong));
    split_imbalance_ = partition.imbalance();
    const int top = topCouplingLevel(K_->blockTree());
    if (top >= 0 && partition.level > top)
      throw std::invalid_argument(
          "Approximate inverse: built distributed, the tree's split level for " + std::to_string(P) + " ranks (" +
          std::to_string(partition.level) + ") must lie at or above its top coupling level (" + std::to_string(top) +
          "); build the parts with PartitionRule::AtOrAboveTopCoupling (createApproximateInverse does), or use the "
          "whole matrix on every rank");
    CommPartExchange ex(comm);
    hp.partition = &partition;
    hp.exchange = &ex;
    const matrix_type Kp = compressPart(*K_, cp, &partition, &ex);
    matrix_type X = hyperpowerInverse(Kp, -volume_, hp, st.get());
    const std::vector<double> ones(volumes_.size(), 1.0);
    X_ = Teuchos::rcp(new distributed_type(rowMap_, std::make_shared<const matrix_type>(std::move(X)), ones));
  } else {
    const matrix_type Kp = compress(*K_, cp);
    matrix_type X = hyperpowerInverse(Kp, -volume_, hp, st.get());
    // This rank's part of X, applied as A's part is (volumes 1: X multiplies x itself); one
    // rank: X itself is the part (no copy).
    const std::vector<double> ones(volumes_.size(), 1.0);
    if (rowMap_->getComm()->getSize() == 1)
      X_ = Teuchos::rcp(new distributed_type(rowMap_, std::make_shared<const matrix_type>(std::move(X)), ones));
    else
      X_ = Teuchos::rcp(new distributed_type(rowMap_, X, ones));
  }
  stats_ = st;
  computed_ = true;
  compute_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

template <class SC, class LO, class GO, class NO>
void ApproximateInverse<SC, LO, GO, NO>::requireComputed(const char* what) const {
  if (!computed_)
    throw std::logic_error(std::string("Approximate inverse: ") + what +
                           " before compute() (Ifpack2 life cycle: setParameters, initialize, compute, apply)");
}

template <class SC, class LO, class GO, class NO>
const HyperpowerStats& ApproximateInverse<SC, LO, GO, NO>::stats() const {
  requireComputed("stats()");
  return *stats_;
}

template <class SC, class LO, class GO, class NO>
const typename ApproximateInverse<SC, LO, GO, NO>::matrix_type& ApproximateInverse<SC, LO, GO, NO>::inverse() const {
  requireComputed("inverse()");
  return X_->part();
}

template <class SC, class LO, class GO, class NO>
const typename ApproximateInverse<SC, LO, GO, NO>::distributed_type&
ApproximateInverse<SC, LO, GO, NO>::distributedInverse() const {
  requireComputed("distributedInverse()");
  return *X_;
}

template <class SC, class LO, class GO, class NO>
std::int64_t ApproximateInverse<SC, LO, GO, NO>::storedBytesAllRanks() const {
  requireComputed("storedBytesAllRanks()");
  const long long local = static_cast<long long>(X_->exchangeStats().stored_bytes);
  long long all = 0;
  Teuchos::reduceAll(*rowMap_->getComm(), Teuchos::REDUCE_SUM, local, Teuchos::outArg(all));
  return static_cast<std::int64_t>(all);
}

template <class SC, class LO, class GO, class NO>
void ApproximateInverse<SC, LO, GO, NO>::setExecutionSpace(const std::string& space, const std::string& library) {
  requireComputed("setExecutionSpace");
  X_->setExecutionSpace(space, library);
}

template <class SC, class LO, class GO, class NO>
std::shared_ptr<const DeviceMatrix> ApproximateInverse<SC, LO, GO, NO>::deviceMatrix() const {
  return X_.is_null() ? nullptr : X_->deviceMatrix();
}

template <class SC, class LO, class GO, class NO>
void ApproximateInverse<SC, LO, GO, NO>::apply(const mv_type& X, mv_type& Y, Teuchos::ETransp mode, SC alpha,
                                               SC beta) const {
  static const Teuchos::RCP<Teuchos::Time> timer = frach2Timer("approximate inverse apply");
  Teuchos::TimeMonitor monitor(*timer);
  requireComputed("apply()");
  // (the map and mode checks are the distributed operator's, naming it the inverse's apply)
  requireApplyArguments(*rowMap_, X, Y, mode, "Approximate inverse::apply");
  X_->apply(X, Y, mode, alpha, beta);
}

}  // namespace frach2
