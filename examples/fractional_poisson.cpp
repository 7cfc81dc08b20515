// Example: the steady fractional Poisson problem of the paper's §5.2.2 with FracH2
// operators and Belos, written the way a Trilinos application would use them.
//
//   Delta^alpha u = q on (-4, 4)^2, q = exp(-|x|^2/2) / (2 pi),
//   discretised by the DD particle scheme: A U = q with A_ij = V_j s^(-alpha-2) G(|x_i - x_j|/s).
//
// -A is symmetric positive definite on a uniform grid, so we solve (-A) U = -q with
// Belos' CG.  Run:  fractional_poisson [Nx] [alpha] [Dense|H2]   (defaults 41 1.5 H2)
#include <FracH2_DDKernel.hpp>
#include <FracH2_DenseOperator_decl.hpp>
#include <FracH2_H2Build.hpp>
#include <FracH2_H2Operator_decl.hpp>
#include <FracH2_ParticleSet.hpp>

#include <BelosLinearProblem.hpp>
#include <BelosSolverFactory.hpp>
#include <BelosSolverFactory_Tpetra.hpp>
#include <BelosTpetraAdapter.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>

#include <cmath>
#include <iostream>
#include <string>

int main(int argc, char** argv) {
  Tpetra::ScopeGuard guard(&argc, &argv);  // MPI + Kokkos; every Tpetra object dies before it
  int status = 0;
  {
    using namespace frach2;
    auto comm = Tpetra::getDefaultComm();
    const int nx = argc > 1 ? std::stoi(argv[1]) : 41;
    const double alpha = argc > 2 ? std::stod(argv[2]) : 1.5;
    const std::string type = argc > 3 ? argv[3] : "H2";

    // 1. Particles: a nodal grid on [-4, 4]^2 (boundary particles are unknowns too).
    const ParticleSet ps = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {nx, nx, 1});
    const long long n = ps.size();
    // 2. The kernel, smoothing length s = 2h.
    const DDKernel<> kernel(2, alpha, 2 * ps.spacing);
    // 3. The operator A on a Tpetra map of the points (rows spread over the ranks).
    auto map = Teuchos::rcp(new map_type(n, 0, comm));
    Teuchos::RCP<operator_type> A;
    if (type == "Dense") {
      A = Teuchos::rcp(new DenseOperator<double, int, long long, Node>(map, [&](long long i, double* row) {
        for (long long j = 0; j < n; ++j) row[j] = kernel(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
      }));
    } else {
      H2Params h2;  // leaf 64, eta 0.8, m = 10 Chebyshev points per dimension
      h2.min_gap = 4 * kernel.smoothingLength();  // as frach2: no low-rank pair closer than 4 s
      auto K = std::make_shared<const H2Matrix<HostDevice>>(
          buildH2Matrix<HostDevice>(ps.coords.data(), n, 2, kernel, h2));
      A = Teuchos::rcp(new H2Operator<double, int, long long, Node>(map, K, ps.volumes));
    }
    // 4. Right-hand side -q and the initial guess 0.
    auto B = Teuchos::rcp(new multivector_type(map, 1));
    auto X = Teuchos::rcp(new multivector_type(map, 1));
    {
      auto b = B->getLocalViewHost(Tpetra::Access::OverwriteAll);
      for (std::size_t i = 0; i < map->getNodeNumElements(); ++i) {
        const long long g = map->getGlobalElement(i);
        const double r2 = ps.coords[2 * g] * ps.coords[2 * g] + ps.coords[2 * g + 1] * ps.coords[2 * g + 1];
        b(i, 0) = -std::exp(-0.5 * r2) / (2 * M_PI);
      }
    }
    X->putScalar(0.0);
    // 5. -A as an operator: a Tpetra::Operator that negates A's apply.
    struct Negated : operator_type {
      Teuchos::RCP<const operator_type> A;
      Teuchos::RCP<const map_type> getDomainMap() const override { return A->getDomainMap(); }
      Teuchos::RCP<const map_type> getRangeMap() const override { return A->getRangeMap(); }
      void apply(const multivector_type& x, multivector_type& y, Teuchos::ETransp mode, double a,
                 double b) const override { A->apply(x, y, mode, -a, b); }
    };
    auto negA = Teuchos::rcp(new Negated);
    negA->A = A;
    // 6. Belos CG from the solver factory.
    Belos::SolverFactory<double, multivector_type, operator_type> factory;
    auto params = Teuchos::rcp(new Teuchos::ParameterList);
    params->set("Convergence Tolerance", 1e-10);
    params->set("Maximum Iterations", 20000);
    auto solver = factory.create("CG", params);
    auto problem = Teuchos::rcp(new Belos::LinearProblem<double, multivector_type, operator_type>(negA, X, B));
    problem->setProblem();
    solver->setProblem(problem);
    const bool converged = solver->solve() == Belos::Converged;
    // 7. u at the origin (the grid's centre point for odd Nx).
    const long long centre = (n - 1) / 2;
    double u0 = 0, local = 0;
    const int l = map->getLocalElement(centre);
    if (l >= 0) local = X->getLocalViewHost(Tpetra::Access::ReadOnly)(l, 0);
    Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, local, Teuchos::outArg(u0));
    if (comm->getRank() == 0)
      std::cout << type << " operator, N = " << n << ", alpha = " << alpha << ": CG "
                << (converged ? "converged" : "did NOT converge") << " in " << solver->getNumIters()
                << " iterations, u(0) = " << u0 << "\n";
    status = converged ? 0 : 1;
  }
  return status;
}
