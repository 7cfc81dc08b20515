// Explicit instantiation of FracH2's Tpetra operators for the types Debian's
// Trilinos instantiates (FracH2_TpetraTypes.hpp).  Users include only _decl headers.
#include "FracH2_DenseOperator_def.hpp"
#include "FracH2_DiagonalInverseOperator_def.hpp"
#include "FracH2_ShiftedOperator_decl.hpp"
#include "FracH2_H2Operator_def.hpp"
#include "FracH2_DistributedH2Operator_def.hpp"
#include "FracH2_BlockJacobi_def.hpp"
#include "FracH2_ApproximateInverse_def.hpp"
#include "FracH2_HierarchicalFactorizationOperator_def.hpp"
#include "FracH2_SkeletonFactorizationOperator_def.hpp"
#include "FracH2_FractionalSystem.hpp"
#include "FracH2_PreconditionerChoice.hpp"
#include "FracH2_CommPartExchange.hpp"
#include "FracH2_CollectiveStage.hpp"
#include "FracH2_NearFieldPreconditioners.hpp"
#include "FracH2_KernelOperator.hpp"
#include "FracH2_Timers.hpp"

#include "FracH2_ClusterTree.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Teuchos_StandardParameterEntryValidators.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <string>

namespace frach2 {


template class ReplicatedInputOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class DenseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class DiagonalInverseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class H2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class BlockJacobiOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class ApproximateInverse<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class HierarchicalFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class SkeletonFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;

namespace {
/// A copy of `list` validated against `valid` with the defaults set; a bad entry is an
/// std::invalid_argument prefixed with `who` (the factories' one rule for their lists).
Teuchos::ParameterList validatedList(const Teuchos::ParameterList& list, const Teuchos::ParameterList& valid,
                                     const std::string& who) {
  Teuchos::ParameterList q(list);
  try {
    q.validateParametersAndSetDefaults(valid);
  } catch (const std::exception& e) {
    throw std::invalid_argument(who + e.what());
  }
  return q;
}
}  // namespace

Teuchos::RCP<const operator_type> negatedOperator(const Teuchos::RCP<const operator_type>& A) {
  if (A.is_null()) throw std::invalid_argument("negatedOperator: the operator is null");
  return Teuchos::rcp(new ShiftedOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(A, -1.0));
}
Teuchos::RCP<const operator_type> shiftedOperator(const Teuchos::RCP<const operator_type>& A, double c, double shift) {
  if (!std::isfinite(c) || !std::isfinite(shift))
    throw std::invalid_argument("shiftedOperator: c = " + std::to_string(c) + ", shift = " + std::to_string(shift) +
                                " (expected finite numbers)");
  return Teuchos::rcp(new ShiftedOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(A, c, shift));
}
// ---- createFractionalSystem (FracH2_FractionalSystem.hpp) ----------------------------

namespace {
// "name = value, sublist: {...}" of a small parameter list, for documentation strings.
std::string describeList(const Teuchos::ParameterList& list) {
  std::string out;
  for (auto it = list.begin(); it != list.end(); ++it) {
    if (!out.empty()) out += ", ";
    const auto& e = list.entry(it);
    out += "\"" + list.name(it) + "\" = ";
    if (e.isList())
      out += "{" + describeList(Teuchos::getValue<Teuchos::ParameterList>(e)) + "}";
    else if (e.isType<std::string>())
      out += "\"" + Teuchos::getValue<std::string>(e) + "\"";
    else {
      std::ostringstream o;
      e.leftshift(o, false);
      out += o.str();
    }
  }
  return out;
}
}  // namespace

Teuchos::RCP<const Teuchos::ParameterList> getValidFractionalSystemParameters() {
  auto p = Teuchos::rcp(new Teuchos::ParameterList("Fractional system"));
  Teuchos::ParameterList h2(*H2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters());
  // The steady solve's accuracy (ARCHITECTURE.md §9 "Accuracy"): u moves by ~1e5 x the operator's error.
  h2.set("Chebyshev points per dimension", 14,
         "Interpolation points m per dimension, rank m^d (>= 1); 14 here: a steady solve amplifies the "
         "operator's error ~1e5, so it needs ~1e-10",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<int>(1, 1000)));
  h2.set("Compression tolerance", 1e-10,
         "Algebraic compression to this relative tolerance, in [0, 1); 0 = none; 1e-10 here (see Chebyshev "
         "points)", Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(0.0, 1.0)));
  p->set("H2", h2, "The H2 operator A (H2Operator::getValidParameters, steady-solve defaults)");
  p->set("Preconditioner", std::string("Automatic"),
         "Preconditioner of -A: \"Automatic\" (Block Jacobi, the circulant on a uniform grid of equal volumes, "
         "the skeleton factorization or the approximate inverse, whichever is predicted to reach the answers of \"Number of solves\" CG "
         "solves to \"Convergence tolerance\" soonest: "
         "FracH2_PreconditionerChoice.hpp; FractionalSystem::choice says which and why), \"Approximate inverse\" "
         "(hyperpower H2 inverse of -A + sigma I, sublist \"Approximate inverse\"), \"Hierarchical factorization\" "
         "(-A + sigma I ~ L L^T on the cluster tree from O(rank) products per level, sublist \"Hierarchical "
         "factorization\"), \"Skeleton factorization\" (-A + sigma I ~ F F^T by strong recursive skeletonization "
         "on the H2 matrix's trees: no products, a few CG iterations (benchmarks/inverse.md session 13), sublist "
         "\"Skeleton factorization\"), \"Block Jacobi\" (exact "
         "inverses of k-d tree blocks of \"Block size\" points), \"Ifpack2\" (Ifpack2's \"Ifpack2 "
         "type\" on -A's near field as a Tpetra::CrsMatrix, sublist \"Ifpack2\"), \"MueLu\" (MueLu on the near "
         "field, sublist \"MueLu\"), \"Circulant\" (Strang's or T. Chan's circulant of -A applied by FFT: "
         "uniform grids of equal volumes only; \"Circulant type\", \"Circulant size\"), \"Diagonal\" or \"None\"",
         Teuchos::rcp(new Teuchos::StringValidator(Teuchos::tuple<std::string>(
             "Automatic", "Approximate inverse", "Hierarchical factorization", "Skeleton factorization", "Block Jacobi",
             "Ifpack2", "MueLu",
             "Circulant", "Diagonal", "None"))));
  p->set("Circulant type", std::string("Strang"),
         "Circulant: \"Strang\" (the central diagonals of -A wrapped; fewer CG iterations on the DD kernel) or "
         "\"T. Chan\" (the Frobenius-optimal circulant: positive definite whenever -A is; use it where Strang's "
         "is refused as indefinite, on coarse grids)",
         Teuchos::rcp(new Teuchos::StringValidator(Teuchos::tuple<std::string>("Strang", "T. Chan"))));
  p->set("Circulant size", std::string("2,3,5-smooth"),
         "Circulant: its points per dimension, \"2,3,5-smooth\" (the next 2,3,5-smooth size >= Nx: fast FFTs, "
         "the same or fewer CG iterations; benchmarks/circulant.md) or \"Grid\" (Nx itself)",
         Teuchos::rcp(new Teuchos::StringValidator(Teuchos::tuple<std::string>("2,3,5-smooth", "Grid"))));
  p->set("Consider skeleton factorization", true,
         "Automatic: the skeleton factorization is one of the candidates (predicted from measured ratios, built only "
         "where chosen: considerSkeletonFactorization)");
  p->set("Number of solves", 1,
         "Automatic: the CG solves with this matrix the choice is made for (>= 1; the approximate inverse's "
         "construction pays off over many right-hand sides)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<int>(1, 1 << 30)));
  p->set("Convergence tolerance", 1e-10, "Automatic: the relative residual the CG solves will stop at, in (0, 1)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(1e-300, 1.0)));
  p->set("Approximate inverse", *ApproximateInverse<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters(),
         "Parameters of the approximate inverse (ApproximateInverse::getValidParameters)");
  p->set("Hierarchical factorization",
         *HierarchicalFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters(),
         "Parameters of the hierarchical factorization (HierarchicalFactorizationOperator::getValidParameters)");
  p->set("Skeleton factorization",
         *SkeletonFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters(),
         "Parameters of the skeleton factorization (SkeletonFactorizationOperator::getValidParameters)");
  p->set("Block size", 256, "Block Jacobi: maximum points per block (>= 1)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<int>(1, 1 << 30)));
  p->set("Automatic m", true,
         "An H2 operator compressed to a Compression tolerance >= 1e-9 whose error measured on 64 rows exceeds "
         "0.8 x the tolerance is rebuilt with Chebyshev points per dimension + 2, at most twice "
         "(FractionalSystem::automaticMNote says what happened)");
  p->set("Near field drop tolerance", 0.0,
         "Ifpack2, MueLu: off-diagonal entries of the near-field matrix with |a_ij| < tolerance sqrt(|a_ii a_jj|) "
         "are left out, in [0, 1)",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(0.0, 1.0)));
  p->set("Near field diagonal shift", 0.0,
         "Ifpack2, MueLu: a_ii += shift |a_ii| on the near-field matrix (>= 0): the DD kernel's near field is "
         "not positive definite, which factorizations (RILUK, ILUT) may need",
         Teuchos::rcp(new Teuchos::EnhancedNumberValidator<double>(0.0, 1e300)));
  p->set("Ifpack2 type", std::string(kDefaultIfpack2Type),
         "Ifpack2: the Ifpack2::Factory preconditioner (RELAXATION, CHEBYSHEV, RILUK, ILUT, SCHWARZ, "
         "BLOCK_RELAXATION: blocks = the H2 operator's leaves unless \"partitioner: type\" is given, ...)");
  p->set("Ifpack2", Teuchos::ParameterList(),
         "Ifpack2: the preconditioner's parameters, given to it as they are (Ifpack2 validates them); "
         "default: none (Ifpack2's own defaults; BLOCK_RELAXATION: blocks = the leaves, Dense container)");
  p->sublist("Ifpack2").disableRecursiveValidation();
  {
    Teuchos::ParameterList muelu;
    defaultMueLuParameters(muelu);
    p->set("MueLu", muelu,
           "MueLu: its parameter list (MueLu's simple format; MueLu validates it), the particles' coordinates "
           "added as user data; default: " + describeList(muelu));
    p->sublist("MueLu").disableRecursiveValidation();
  }
  return p;
}

namespace {
Teuchos::ParameterList validatedSystemParameters(const Teuchos::ParameterList& params) {
  Teuchos::ParameterList p = validatedList(params, *getValidFractionalSystemParameters(), "createFractionalSystem: ");
  return p;
}
double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void checkParticles(const Teuchos::RCP<const map_type>& map, const ParticleSet& ps) {
  if (map.is_null()) throw std::invalid_argument("createFractionalSystem: the map is null");
  if (ps.size() == 0) throw std::invalid_argument("createFractionalSystem: the particle set is empty");
  if (ps.dim < 1 || ps.dim > 3)
    throw std::invalid_argument("createFractionalSystem: particle dimension " + std::to_string(ps.dim) +
                                " (expected 1, 2 or 3)");
  if (ps.coords.size() != static_cast<std::size_t>(ps.size()) * static_cast<std::size_t>(ps.dim))
    throw std::invalid_argument("createFractionalSystem: " + std::to_string(ps.coords.size()) +
                                " coordinates for " + std::to_string(ps.size()) + " particles in " +
                                std::to_string(ps.dim) + "D");
  if (map->getGlobalNumElements() != static_cast<Tpetra::global_size_t>(ps.size()) || map->getMinAllGlobalIndex() != 0)
    throw std::invalid_argument("createFractionalSystem: the map has " + std::to_string(map->getGlobalNumElements()) +
                                " global indices from " + std::to_string(map->getMinAllGlobalIndex()) +
                                "; expected the " + std::to_string(ps.size()) + " particles 0 .. N-1");
}
}  // namespace

Teuchos::RCP<const operator_type> createDiagonalPreconditioner(const Teuchos::RCP<const map_type>& map,
                                                               const ParticleSet& particles, double alpha,
                                                               double smoothingLength) {
  checkParticles(map, particles);
  const DDKernel<> kernel(particles.dim, alpha, smoothingLength);
  const int d = particles.dim;
  const double* x = particles.coords.data();
  std::vector<double> diag(map->getNodeNumElements());
  for (std::size_t i = 0; i < diag.size(); ++i) {
    const auto g = map->getGlobalElement(static_cast<LocalOrdinal>(i));
    diag[i] = -kernel(x + g * d, x + g * d) * particles.volumes[g];
  }
  return Teuchos::rcp(new DiagonalInverseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(map, diag));
}

Teuchos::RCP<const operator_type> createBlockJacobiPreconditioner(const Teuchos::RCP<const map_type>& map,
                                                                  const ParticleSet& particles, double alpha,
                                                                  double smoothingLength, int blockSize,
                                                                  std::int64_t* numBlocks) {
  static const Teuchos::RCP<Teuchos::Time> timer = frach2Timer("Block Jacobi setup");
  Teuchos::TimeMonitor monitor(*timer);
  checkParticles(map, particles);
  if (blockSize < 1)
    throw std::invalid_argument("Block Jacobi: \"Block size\" must be at least 1, got " + std::to_string(blockSize));
  const DDKernel<> kernel(particles.dim, alpha, smoothingLength);
  const int d = particles.dim;
  const double* x = particles.coords.data();
  const auto& V = particles.volumes;
  ClusterTreeParams tp;
  tp.leaf_size = blockSize;
  const ClusterTree tree(x, particles.size(), d, tp);
  // Each rank: its own rows of every leaf (a leaf whose points lie on several ranks is cut into
  // one block per rank: the apply then needs no communication).
  std::vector<std::vector<GlobalOrdinal>> blocks;
  for (auto t = ClusterTree::levelBegin(tree.leafLevel()); t < tree.numNodes(); ++t) {
    std::vector<GlobalOrdinal> mine;
    for (auto k = tree.begin(t); k < tree.end(t); ++k)
      if (map->isNodeGlobalElement(tree.perm()[k])) mine.push_back(tree.perm()[k]);
    if (mine.empty()) continue;
    blocks.push_back(std::move(mine));
  }
  if (numBlocks) {
    long long local = static_cast<long long>(blocks.size()), all = 0;
    Teuchos::reduceAll(*map->getComm(), Teuchos::REDUCE_SUM, 1, &local, &all);
    *numBlocks = static_cast<std::int64_t>(all);
  }
  return Teuchos::rcp(new BlockJacobiOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(
      map, blocks, [&](GlobalOrdinal i, GlobalOrdinal j) { return -kernel(x + i * d, x + j * d) * V[j]; }));
}

Teuchos::RCP<const CirculantOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>> createCirculantPreconditioner(
    const Teuchos::RCP<const map_type>& map, const ParticleSet& particles, double alpha, double smoothingLength,
    CirculantType type, CirculantSize size) {
  static const Teuchos::RCP<Teuchos::Time> timer = frach2Timer("Circulant setup");
  Teuchos::TimeMonitor monitor(*timer);
  checkParticles(map, particles);
  const DDKernel<> kernel(particles.dim, alpha, smoothingLength);
  auto engine = std::make_shared<const CirculantPreconditioner>(particles.coords.data(), particles.volumes.data(),
                                                                particles.size(), particles.dim, kernel, type, size);
  return Teuchos::rcp(new CirculantOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(map, engine));
}

std::vector<std::string> inverseWarnings(const HyperpowerStats& st) {
  std::vector<std::string> w;
  const auto its = st.iterations.size();
  if (st.diverged)
    w.push_back("the hyperpower iteration diverged; iterate " + std::to_string(st.returned_iteration) + " of " +
                std::to_string(its) + " (the best) is returned");
  else if (st.returned_iteration > 0 && static_cast<std::size_t>(st.returned_iteration) < its)
    w.push_back("iterate " + std::to_string(st.returned_iteration) + " of " + std::to_string(its) +
                " (the best residual) is returned, not the last");
  if (st.final_tolerance_rejected)
    w.push_back("the recompression to the Final tolerance pushed the residual past 1; the iterate at the Iterate "
                "tolerance is kept");
  if (!(st.final_residual < 1.0))
    w.push_back("its residual estimate ||(-A + sigma I) X - I||_2 ~ " + std::to_string(st.final_residual) +
                " is not below 1: it may not precondition at all");
  return w;
}

void createPreconditioner(FractionalSystem& sys, const ParticleSet& particles, double alpha, double smoothingLength,
                          const Teuchos::ParameterList& params) {
  using Inverse = ApproximateInverse<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  if (sys.A.is_null() && sys.negA.is_null())
    throw std::invalid_argument("createPreconditioner: the operator is null (set sys.A, the H2 operator, or sys.negA)");
  const Teuchos::ParameterList p = validatedSystemParameters(params);
  const auto map = !sys.A.is_null() ? sys.A->getRangeMap() : sys.negA->getRangeMap();
  checkParticles(map, particles);
  const auto& comm = *map->getComm();
  prepareStageAgreement(comm);  // (each step below is a stage: a failure on one rank stops all)
  {  // Ifpack2's and MueLu's own lists, checked before anything is built (a typo costs nothing)
    const std::string name = p.get<std::string>("Preconditioner");
    try {
      if (name == "Ifpack2") validateIfpack2Parameters(p.get<std::string>("Ifpack2 type"), p.sublist("Ifpack2"));
      if (name == "MueLu") validateMueLuParameters(p.sublist("MueLu"));
    } catch (const std::exception& e) {
      throw std::invalid_argument(std::string("createPreconditioner: ") + e.what());
    }
  }
  {  // (the operator's warnings stay; the preconditioner's are made anew)
    std::vector<std::string> keep;
    for (const auto& w : sys.warnings)
      if (w.rfind("the H2 operator", 0) == 0) keep.push_back(w);
    sys.warnings = keep;
  }
  std::string which = p.get<std::string>("Preconditioner");
  // -A = -K diag(V) is symmetric only for uniform volumes: CG, Automatic's model and the
  // approximate inverse need it; the others work for GMRES, and the caller is told.
  std::size_t differs = 0;
  for (std::size_t i = 1; i < particles.volumes.size() && !differs; ++i)
    if (std::fabs(particles.volumes[i] - particles.volumes[0]) > 1e-12 * std::fabs(particles.volumes[0])) differs = i;
  if (differs) {
    std::ostringstream v;
    v << "the particle volumes are not uniform (V_0 = " << particles.volumes[0] << ", V_" << differs << " = "
      << particles.volumes[differs] << "): -A = -K diag(V) is not symmetric";
    if (which == "Circulant")
      throw std::invalid_argument("createPreconditioner: Preconditioner = Circulant needs a uniform grid of equal "
                                  "volumes, but " + v.str());
    if (which == "Automatic" || which == "Approximate inverse" || which == "Hierarchical factorization" ||
        which == "Skeleton factorization")
      throw std::invalid_argument("createPreconditioner: Preconditioner = \"" + which + "\" needs a symmetric -A, but " +
                                  v.str() + "; name \"Block Jacobi\", \"Ifpack2\", \"Diagonal\" or \"None\" and "
                                  "solve with GMRES");
    sys.warnings.push_back(v.str() + ": solve with GMRES, not CG");
  }
  const auto t0 = std::chrono::steady_clock::now();
  sys.preconditioner = Teuchos::null;
  sys.approximateInverse = Teuchos::null;
  sys.hierarchicalFactorization = Teuchos::null;
  sys.skeletonFactorization = Teuchos::null;
  sys.nearField = Teuchos::null;
  sys.nearFieldStats = NearFieldStats();
  sys.choice = PreconditionerChoice();
  sys.preconditionerBlocks = 0;
  sys.preconditionerSourceSeconds = 0;
  sys.approximateInverseSeconds = 0;
  if (sys.negA.is_null()) sys.negA = negatedOperator(sys.A);
  // The H2 matrix of the kernel that Automatic, the approximate inverse and the near field
  // (Ifpack2, MueLu) are built from: sys.A, or for another operator (Dense, FFT) one built here
  // with the "H2" sublist on the host and dropped when the preconditioner is made.
  Teuchos::RCP<const FractionalSystem::h2_operator_type> h2 = sys.A;
  if (h2.is_null() && (which == "Automatic" || which == "Approximate inverse" || which == "Hierarchical factorization" ||
                        which == "Skeleton factorization" || which == "Ifpack2" || which == "MueLu")) {
    const auto tSource = std::chrono::steady_clock::now();
    Teuchos::ParameterList hp(p.sublist("H2"));
    hp.set("Execution space", std::string("Host"));  // (only the inverse may go to the device, below)
    h2 = createKernelOperator(map, particles, DDKernel<>(particles.dim, alpha, smoothingLength), smoothingLength, hp,
                              p.get<bool>("Automatic m")).A;
    sys.preconditionerSourceSeconds = secondsSince(tSource);
  }
  auto circulant = [&] {
    return collectiveStage(comm, "circulant", [&] {
      return createCirculantPreconditioner(map, particles, alpha, smoothingLength,
                                           circulantTypeFromName(p.get<std::string>("Circulant type")),
                                           circulantSizeFromName(p.get<std::string>("Circulant size")));
    });
  };
  auto blockJacobi = [&] {
    return collectiveStage(comm, "block-jacobi", [&] {
      return createBlockJacobiPreconditioner(map, particles, alpha, smoothingLength, p.get<int>("Block size"),
                                             &sys.preconditionerBlocks);
    });
  };
  if (which == "Automatic") {
    const auto tBJ = std::chrono::steady_clock::now();
    Teuchos::RCP<const operator_type> bj = blockJacobi();
    const double bjSetup = secondsSince(tBJ);
    // The circulant where the points are a uniform grid (its refusal elsewhere, or of an indefinite
    // circulant on a coarse grid, is the same on every rank: the particles are): ms to build.
    Teuchos::RCP<const operator_type> circ;
    std::string circulantRefusal;
    try {
      circ = circulant();
    } catch (const std::invalid_argument& e) {
      circulantRefusal = e.what();
    }
    Teuchos::ParameterList ip(p.sublist("Approximate inverse"));
    ip.validateParametersAndSetDefaults(*Inverse::getValidParameters());
    sys.choice = collectiveStage(comm, "preconditioner-choice", [&] {
      return choosePreconditioner(sys.negA, bj, bjSetup, h2, h2->part(), ip, p.get<int>("Number of solves"),
                                  p.get<double>("Convergence tolerance"), sys.preconditionerSourceSeconds, 30, circ);
    });
    if (circ.is_null()) {  // (the refusal, e.g. "not a full uniform grid", in the choice's reason too)
      sys.choice.circulant_note = circulantRefusal;
      sys.choice.reason += "; circulant left out (" + circulantRefusal + ")";
    }
    if (p.get<bool>("Consider skeleton factorization"))
      considerSkeletonFactorization(sys.choice, comm,
                                    sys.A.is_null() ? sys.preconditionerSourceSeconds : sys.operatorSeconds,
                                    static_cast<std::int64_t>(particles.size()), p.get<double>("Convergence tolerance"));
    which = sys.choice.choice;
    if (which == "Block Jacobi") sys.preconditioner = bj;
    if (which == "Circulant") sys.preconditioner = circ;
  }
  if (which == "Approximate inverse") {
    Teuchos::ParameterList invList(p.sublist("Approximate inverse"));
    // Automatic: built as far as it pays over Number of solves (Time-to-solution solves, unless set).
    if (p.get<std::string>("Preconditioner") == "Automatic" && invList.get<int>("Time-to-solution solves") == 0) {
      invList.set("Time-to-solution solves", p.get<int>("Number of solves"));
      invList.set("CG tolerance", p.get<double>("Convergence tolerance"));
      invList.set("CG iteration seconds", sys.choice.inverse_iteration_seconds);
    }
    const auto tInverse = std::chrono::steady_clock::now();
    const Teuchos::RCP<Inverse> P = collectiveStage(comm, "inverse", [&] {
      return createApproximateInverse(*h2, particles, alpha, smoothingLength,
                                      h2ParamsFromList(p.sublist("H2"), smoothingLength), invList);
    });
    const auto place = h2PlacementFromList(p.sublist("H2"));  // (as the operator: Execution space)
    collectiveStage(comm, "device", [&] { P->setExecutionSpace(place.first, place.second); });
    sys.approximateInverseSeconds = secondsSince(tInverse);
    for (const auto& w : inverseWarnings(P->stats())) sys.warnings.push_back("Approximate inverse: " + w);
    sys.approximateInverse = P;
    sys.preconditioner = P;
  } else if (which == "Hierarchical factorization") {
    const auto F = collectiveStage(comm, "hierarchical-factorization", [&] {
      return createHierarchicalFactorization(*h2, particles, alpha, smoothingLength,
                                             h2ParamsFromList(p.sublist("H2"), smoothingLength),
                                             p.sublist("Hierarchical factorization"));
    });
    sys.hierarchicalFactorization = F;
    sys.preconditioner = F;
    if (!F->note().empty()) sys.warnings.push_back("Hierarchical factorization: " + F->note());
    if (F->stats().capped_nodes > 0)
      sys.warnings.push_back("Hierarchical factorization: " + std::to_string(F->stats().capped_nodes) +
                             " off-diagonal block(s) stopped at \"Maximum rank\" with larger singular values left "
                             "(more CG iterations: raise it)");
  } else if (which == "Skeleton factorization") {
    const auto F = collectiveStage(comm, "skeleton-factorization", [&] {
      return createSkeletonFactorization(*h2, particles, alpha, smoothingLength,
                                         h2ParamsFromList(p.sublist("H2"), smoothingLength),
                                         p.sublist("Skeleton factorization"));
    });
    sys.skeletonFactorization = F;
    sys.preconditioner = F;
    if (F->stats().repaired_pivots > 0)
      sys.warnings.push_back("Skeleton factorization: " + std::to_string(F->stats().repaired_pivots) +
                             " pivot block(s) were not positive definite and were made so (more CG iterations: "
                             "lower \"Tolerance\")");
  } else if (which == "Ifpack2" || which == "MueLu") {
    NearFieldOptions nf;
    nf.drop_tolerance = p.get<double>("Near field drop tolerance");
    nf.diagonal_shift = p.get<double>("Near field diagonal shift");
    collectiveStage(comm, "near-field", [&] {
      sys.nearField = nearFieldMatrix(*h2, particles.volumes, nf, &sys.nearFieldStats);
    });
    collectiveStage(comm, "near-field-preconditioner", [&] {
    if (which == "Ifpack2") {
      const std::string type = p.get<std::string>("Ifpack2 type");
      const std::vector<LocalOrdinal> leaves =
          type == "BLOCK_RELAXATION" ? leafOfLocalRow(*h2, *sys.nearField) : std::vector<LocalOrdinal>();
      sys.preconditioner =
          createIfpack2Preconditioner(sys.nearField, type, p.sublist("Ifpack2"), leaves.empty() ? nullptr : &leaves);
    } else {
      sys.preconditioner = createMueLuPreconditioner(sys.nearField, p.sublist("MueLu"), &particles);
    }
    });
  } else if (which == "Circulant" && sys.preconditioner.is_null()) {
    sys.preconditioner = circulant();
  } else if (which == "Diagonal") {
    sys.preconditioner = createDiagonalPreconditioner(map, particles, alpha, smoothingLength);
  } else if (which == "Block Jacobi" && sys.preconditioner.is_null()) {
    sys.preconditioner = blockJacobi();
  }
  sys.preconditionerSeconds = secondsSince(t0);
}

bool distributedInverseApplies(const H2Matrix<HostDevice>& part) {
  if (part.share().whole() || !part.isSymmetric()) return false;
  const int top = topCouplingLevel(part.blockTree());
  return top < 0 || part.share().split <= top;
}

std::shared_ptr<const H2Matrix<HostDevice>> wholeMatrixForInverse(
    const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A, const ParticleSet& particles,
    double alpha, double smoothingLength, const H2Params& h2, double operatorTolerance) {
  if (A.part().share().whole()) return A.partPtr();
  checkParticles(A.getRangeMap(), particles);
  const DDKernel<> kernel(particles.dim, alpha, smoothingLength);
  CompressionParams cp;
  cp.eps = operatorTolerance;
  cp.print_warning = false;  // (the inverse's own products are what this accuracy is for)
  return std::make_shared<const H2Matrix<HostDevice>>(buildCompressedH2Matrix<HostDevice>(
      particles.coords.data(), particles.size(), particles.dim, kernel, h2, cp));
}

std::shared_ptr<const H2Matrix<HostDevice>> inversePartOfMatrix(
    const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A, const ParticleSet& particles,
    double alpha, double smoothingLength, const H2Params& h2, double operatorTolerance) {
  checkParticles(A.getRangeMap(), particles);
  const DDKernel<> kernel(particles.dim, alpha, smoothingLength);
  CompressionParams cp;
  cp.eps = operatorTolerance;
  cp.print_warning = false;  // (as wholeMatrixForInverse)
  CommPartExchange exchange(A.getRangeMap()->getComm());
  return std::make_shared<const H2Matrix<HostDevice>>(buildCompressedH2MatrixPart<HostDevice>(
      particles.coords.data(), particles.size(), particles.dim, kernel, h2, cp, exchange, nullptr, nullptr,
      PartitionRule::AtOrAboveTopCoupling));
}

/// The factorizations need a symmetric -A = -K diag(V): std::invalid_argument naming `who` and the
/// first volume that differs from V_0 otherwise.
static void requireUniformVolumes(const ParticleSet& particles, const std::string& who) {
  const std::vector<double>& V = particles.volumes;
  for (std::size_t i = 1; i < V.size(); ++i)
    if (std::fabs(V[i] - V[0]) > 1e-12 * std::fabs(V[0])) {
      std::ostringstream os;
      os << who << ": the particle volumes are not uniform (V_0 = " << V[0] << ", V_" << i << " = " << V[i]
         << "): -A = -K diag(V) is not symmetric";
      throw std::invalid_argument(os.str());
    }
}

/// "Compensation" = "Automatic": more capped values than this without it (each one a place where
/// the children's errors left the factor nearly singular) and it is built again with it (a few
/// cost nothing measurable, many can cost thousands of CG iterations: benchmarks/inverse.md).
constexpr int kMaxCappedUncompensated = 8;

Teuchos::RCP<const HierarchicalFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>>
createHierarchicalFactorization(const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A,
                                const ParticleSet& particles, double alpha, double smoothingLength, const H2Params& h2,
                                const Teuchos::ParameterList& list) {
  using Op = HierarchicalFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  Teuchos::ParameterList q = validatedList(list, *Op::getValidParameters(), "Hierarchical factorization: ");
  checkParticles(A.getRangeMap(), particles);
  requireUniformVolumes(particles, "Hierarchical factorization");
  const std::vector<double>& V = particles.volumes;
  const double tolOp = q.get<double>("Operator tolerance");
  if (!(tolOp < 1.0)) throw std::invalid_argument("Hierarchical factorization: \"Operator tolerance\" must be < 1");
  const auto K = wholeMatrixForInverse(A, particles, alpha, smoothingLength, h2, tolOp);
  CompressionParams cp;
  cp.eps = tolOp;
  cp.print_warning = false;
  const H2Matrix<HostDevice> Kf = compress(*K, cp);
  HierarchicalFactorizationParams fp;
  fp.tolerance = q.get<double>("Tolerance");
  fp.max_rank = q.get<int>("Maximum rank");
  fp.oversampling = q.get<int>("Oversampling");
  const std::string comp = q.get<std::string>("Compensation");
  fp.compensate = comp == "On";
  fp.seed = static_cast<unsigned>(q.get<int>("Random seed"));
  const double sigma = q.get<double>("Regularization");
  auto F = std::make_shared<const HierarchicalFactorization<HostDevice>>(Kf, -V[0], sigma, fp);
  std::string note;
  if (comp == "Automatic" && F->stats().clamped_values > kMaxCappedUncompensated) {
    note = "built again with Compensation = On (" + std::to_string(F->stats().clamped_values) +
           " scaled singular values capped without it, " + std::to_string(F->stats().seconds_total) + " s)";
    fp.compensate = true;
    F = std::make_shared<const HierarchicalFactorization<HostDevice>>(Kf, -V[0], sigma, fp);
  }
  auto op = Teuchos::rcp(new Op(A.getRangeMap(), F));
  op->setNote(note);
  return op;
}

Teuchos::RCP<const SkeletonFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>>
createSkeletonFactorization(const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A,
                            const ParticleSet& particles, double alpha, double smoothingLength, const H2Params& h2,
                            const Teuchos::ParameterList& list) {
  using Op = SkeletonFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  Teuchos::ParameterList q = validatedList(list, *Op::getValidParameters(), "Skeleton factorization: ");
  checkParticles(A.getRangeMap(), particles);
  requireUniformVolumes(particles, "Skeleton factorization");
  const std::vector<double>& V = particles.volumes;
  const double tolOp = q.get<double>("Operator tolerance");
  if (!(tolOp < 1.0)) throw std::invalid_argument("Skeleton factorization: \"Operator tolerance\" must be < 1");
  // 0: A's own matrix as it is (on several ranks the whole one, built at kWholeMatrixTolerance).
  constexpr double kWholeMatrixTolerance = 1e-6;
  std::shared_ptr<const H2Matrix<HostDevice>> K =
      wholeMatrixForInverse(A, particles, alpha, smoothingLength, h2, tolOp > 0 ? tolOp : kWholeMatrixTolerance);
  if (tolOp > 0) {
    CompressionParams cp;
    cp.eps = tolOp;
    cp.print_warning = false;
    K = std::make_shared<const H2Matrix<HostDevice>>(compress(*K, cp));
  }
  SkeletonFactorizationParams sp;
  sp.tolerance = q.get<double>("Tolerance");
  const double sigma = q.get<double>("Regularization");
  auto F = std::make_shared<const SkeletonFactorization<HostDevice>>(*K, -V[0], sigma, sp);
  return Teuchos::rcp(new Op(A.getRangeMap(), F));
}

Teuchos::RCP<ApproximateInverse<Scalar, LocalOrdinal, GlobalOrdinal, Node>> createApproximateInverse(
    const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A, const ParticleSet& particles,
    double alpha, double smoothingLength, const H2Params& h2, const Teuchos::ParameterList& inverseList) {
  using Inverse = ApproximateInverse<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  // (validated first: the whole matrix is built at its Operator tolerance)
  Teuchos::ParameterList q = validatedList(inverseList, *Inverse::getValidParameters(), "Approximate inverse: ");
  // On several ranks the inverse is built distributed from A's parts where the tree's split
  // level lies at or above its top coupling level (FracH2_Hyperpower.hpp: the shared levels
  // would otherwise need distributed bases); else from the whole matrix on every rank.
  // Where A's split lies deeper (3 ranks: a balanced split of 3 lies below), each rank builds
  // its part of K again on a coarser split at or above that level (inversePartOfMatrix); only
  // where none exists (fewer nodes there than ranks) the whole matrix on every rank.
  std::shared_ptr<const H2Matrix<HostDevice>> K;
  const double tolOp = q.get<double>("Operator tolerance");
  if (!A.part().share().whole() && distributedInverseApplies(A.part())) {
    checkParticles(A.getRangeMap(), particles);
    K = A.partPtr();
  } else if (!A.part().share().whole() && A.part().isSymmetric() &&
             splitsAtOrAboveTopCoupling(A.part().clusterTree(), A.part().blockTree(), A.part().share().parts)) {
    K = inversePartOfMatrix(A, particles, alpha, smoothingLength, h2, tolOp);
  } else {
    K = wholeMatrixForInverse(A, particles, alpha, smoothingLength, h2, tolOp);
  }
  auto P = Teuchos::rcp(new Inverse(A.getRangeMap(), K, particles.volumes));
  P->setParameters(q);
  P->initialize();
  P->compute();
  return P;
}

void requireH2Placement(const Teuchos::ParameterList& hp, const Teuchos::Comm<int>& comm) {
  const auto place = h2PlacementFromList(hp);
  if (place.first == "Host") return;
  const std::string what = "Operator/H2/Execution space = \"" + place.first + "\"";
  if (comm.getSize() > 1)
    throw std::invalid_argument(what + " runs the whole H2 matrix on one GPU, i.e. frach2 on one MPI rank; this run has " +
                                std::to_string(comm.getSize()) + " (use Execution space = \"Host\" with MPI)");
  requireDeviceLibrary(place.first, place.second, what);
}

std::pair<std::string, std::string> h2PlacementFromList(const Teuchos::ParameterList& hp) {
  return {hp.isParameter("Execution space") ? hp.get<std::string>("Execution space") : std::string("Host"),
          hp.isParameter("Device library") ? hp.get<std::string>("Device library") : std::string()};
}

H2Params h2ParamsFromList(const Teuchos::ParameterList& hp, double smoothingLength) {
  // (Execution space is not an H2Params field: DistributedH2Operator::setExecutionSpace places the
  // built matrix, h2PlacementFromList)
  H2Params h2;
  h2.leaf_size = hp.get<int>("Leaf size");
  h2.eta = hp.get<double>("Eta");
  h2.cheb_points = hp.get<int>("Chebyshev points per dimension");
  h2.min_gap = hp.get<double>("Minimum gap") * smoothingLength;
  h2.share_congruent_dense =
      !hp.isParameter("Share congruent dense blocks") || hp.get<bool>("Share congruent dense blocks");
  return h2;
}

FractionalSystem createFractionalSystem(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                        double alpha, double smoothingLength, const Teuchos::ParameterList& params) {
  const Teuchos::ParameterList p = validatedSystemParameters(params);
  checkParticles(map, particles);
  const DDKernel<> kernel(particles.dim, alpha, smoothingLength);  // checks alpha, s
  // Ifpack2's and MueLu's own lists, checked before the operator is built (a typo costs nothing)
  try {
    if (p.get<std::string>("Preconditioner") == "Ifpack2")
      validateIfpack2Parameters(p.get<std::string>("Ifpack2 type"), p.sublist("Ifpack2"));
    if (p.get<std::string>("Preconditioner") == "MueLu") validateMueLuParameters(p.sublist("MueLu"));
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string("createFractionalSystem: ") + e.what());
  }
  // The one factory of H2 operators (FracH2_KernelOperator.hpp): each rank builds (and
  // compresses) its part, measures it, rebuilds with a larger m where it misses its tolerance.
  KernelOperator op = createKernelOperator(map, particles, kernel, smoothingLength, p.sublist("H2"),
                                           p.get<bool>("Automatic m"));
  FractionalSystem sys;
  sys.A = op.A;
  sys.operatorSampledError = op.sampledError;
  sys.operatorSeconds = op.seconds;
  sys.operatorChebyshevPoints = op.chebyshevPoints;
  sys.automaticMNote = op.automaticMNote;
  sys.warnings = op.warnings;
  sys.operatorMemory = sys.A->part().memoryStats();
  sys.negA = negatedOperator(sys.A);
  createPreconditioner(sys, particles, alpha, smoothingLength, params);
  return sys;
}

template void requireSameMap<LocalOrdinal, GlobalOrdinal, Node>(
    const map_type&, const map_type&, const std::string&);

}  // namespace frach2
