// Example: one problem on several MPI ranks -- the tree map, the memory per rank, the same answer.
//
// The steady fractional Poisson problem of fractional_poisson.cpp (Delta^alpha u = q on
// (-4, 4)^2), run with `mpirun -n P`.  Three things a distributed user needs to see:
//
//  1. The map.  FracH2's H2 operator splits its cluster tree into whole subtrees, one run of them
//     per rank.  frach2::makeTreeMap gives each rank exactly the points of its subtrees, so the
//     operator applies with halo exchanges only (no Import of the whole vector), and Block Jacobi's
//     blocks (k-d tree leaves) are never cut between ranks.  Any other map with global indices
//     0 .. N-1 works too, through one Import and one Export per apply.
//  2. The memory.  Each rank builds, compresses and stores only its part of the operator; the
//     program prints every rank's part and its peak resident memory.
//  3. The answer.  After the distributed solve, rank 0 solves the same problem alone (on a
//     communicator of its own) and compares the two solutions entry by entry: exit code 0 only if
//     they agree to 1e-8 (relative, max norm).
//
//   mpirun -n 2 distributed [Nx] [alpha]      (defaults 81 1.5)
#include <FracH2_BelosSolve.hpp>
#include <FracH2_ClusterTree.hpp>
#include <FracH2_FractionalSystem.hpp>
#include <FracH2_Memory.hpp>
#include <FracH2_ParticleSet.hpp>
#include <FracH2_TreeMap.hpp>

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>

#include <cmath>
#include <iomanip>
#include <iostream>
#include <string>
#include <vector>

namespace {
using namespace frach2;

struct Solution {
  std::vector<double> u;  // all N entries, on every rank of the communicator
  int iterations = 0;
  bool converged = false;
};

// The steady problem -A u = -q on `comm`'s ranks, on the tree map, with Block Jacobi CG.
Solution solveSteady(const Teuchos::RCP<const Teuchos::Comm<int>>& comm, const ParticleSet& ps, double alpha,
                     bool report) {
  const double s = 2 * ps.spacing;
  // The tree map: the same k-d tree as the operator's (its "Leaf size", 64 by default).
  ClusterTreeParams tp;
  tp.leaf_size = 64;
  const ClusterTree tree(ps.coords.data(), ps.size(), ps.dim, tp);
  const auto map = makeTreeMap<LocalOrdinal, GlobalOrdinal, Node>(tree, comm);

  Teuchos::ParameterList params;
  params.set("Preconditioner", std::string("Block Jacobi"));
  const FractionalSystem sys = createFractionalSystem(map, ps, alpha, s, params);

  auto B = Teuchos::rcp(new multivector_type(map, 1));
  auto X = Teuchos::rcp(new multivector_type(map, 1));
  {
    auto b = B->getLocalViewHost(Tpetra::Access::OverwriteAll);
    for (std::size_t i = 0; i < map->getNodeNumElements(); ++i) {
      const long long g = map->getGlobalElement(i);
      b(i, 0) = -std::exp(-0.5 * (ps.coords[2 * g] * ps.coords[2 * g] + ps.coords[2 * g + 1] * ps.coords[2 * g + 1])) /
                (2 * M_PI);
    }
  }
  X->putScalar(0.0);
  Teuchos::ParameterList belos;
  belos.set("Convergence Tolerance", 1e-10);
  belos.set("Maximum Iterations", 5000);
  const SolveResult r = solveWithBelos(sys.negA, sys.preconditioner, B, X, "CG", belos);

  // What each rank holds: its rows, its part of the operator, its peak memory.
  const int P = comm->getSize();
  std::vector<double> mine = {double(map->getNodeNumElements()), double(sys.operatorMemory.totalBytes()),
                              double(peakResidentBytes())};
  std::vector<double> all(3 * P);
  Teuchos::gatherAll(*comm, 3, mine.data(), 3 * P, all.data());
  if (report && comm->getRank() == 0) {
    std::cout << "on " << P << " rank(s): operator built in " << sys.operatorSeconds << " s, CG "
              << (r.converged ? "converged" : "did NOT converge") << " in " << r.iterations << " iterations\n";
    for (int q = 0; q < P; ++q)
      std::cout << "  rank " << q << ": " << static_cast<long long>(all[3 * q]) << " rows, operator part "
                << std::fixed << std::setprecision(1) << all[3 * q + 1] / 1e6 << " MB, peak memory "
                << all[3 * q + 2] / 1e6 << " MB\n" << std::defaultfloat;
  }
  // The whole solution on every rank, by global index.
  Solution out;
  out.iterations = r.iterations;
  out.converged = r.converged;
  std::vector<double> local(ps.size(), 0.0);
  auto x = X->getLocalViewHost(Tpetra::Access::ReadOnly);
  for (std::size_t i = 0; i < map->getNodeNumElements(); ++i) local[map->getGlobalElement(i)] = x(i, 0);
  out.u.assign(local.size(), 0.0);
  Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, static_cast<int>(local.size()), local.data(), out.u.data());
  return out;
}
}  // namespace

int main(int argc, char** argv) {
  Tpetra::ScopeGuard guard(&argc, &argv);
  int status = 0;
  try {
    auto comm = Tpetra::getDefaultComm();
    const bool root = comm->getRank() == 0;
    const int nx = argc > 1 ? std::stoi(argv[1]) : 81;
    const double alpha = argc > 2 ? std::stod(argv[2]) : 1.5;
    // Every rank holds the particles (O(N) geometry); the operator is what is distributed.
    const ParticleSet ps = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {nx, nx, 1});
    if (root) std::cout << "steady fractional Poisson, N = " << ps.size() << ", alpha = " << alpha << "\n";

    const Solution distributed = solveSteady(comm, ps, alpha, true);

    // Rank 0 alone: a communicator of one rank (the others wait at the broadcast below).
    const auto self = comm->split(root ? 0 : 1, comm->getRank());
    int agree = 0;
    if (root) {
      const Solution alone = solveSteady(self, ps, alpha, true);
      double diff = 0, ref = 0;
      for (std::size_t i = 0; i < alone.u.size(); ++i) {
        diff = std::max(diff, std::fabs(distributed.u[i] - alone.u[i]));
        ref = std::max(ref, std::fabs(alone.u[i]));
      }
      const long long centre = (ps.size() - 1) / 2;
      agree = distributed.converged && alone.converged && diff <= 1e-8 * ref;
      std::cout << std::setprecision(12) << "u(0): " << distributed.u[centre] << " on " << comm->getSize()
                << " rank(s), " << alone.u[centre] << " on one; max |difference| / max |u| = " << std::setprecision(3)
                << diff / ref << (agree ? " (within 1e-8)" : " (NOT within 1e-8)") << "\n";
    }
    Teuchos::broadcast(*comm, 0, Teuchos::outArg(agree));
    status = agree ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "distributed: error: " << e.what() << "\n";
    status = 1;
  }
  return status;
}
