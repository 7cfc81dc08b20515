// Example: the steady fractional Poisson problem of the paper's §5.2.2 with FracH2
// operators and Belos, written the way a Trilinos application would use them.
//
//   Delta^alpha u = q on (-4, 4)^2, q = exp(-|x|^2/2) / (2 pi),
//   discretised by the DD particle scheme: A U = q with A_ij = V_j s^(-alpha-2) G(|x_i - x_j|/s).
//
// -A is symmetric positive definite on a uniform grid, so we solve (-A) U = -q with
// Belos' CG.  H2: one call (frach2::createFractionalSystem) builds the H2 operator at the
// steady solve's accuracy, -A and the preconditioner it predicts to be fastest (Automatic:
// Block Jacobi, the circulant on this grid, or the approximate inverse) from a ParameterList; Dense: the exact operator, -A by frach2::negatedOperator, no preconditioner.
//
//   fractional_poisson [Nx] [alpha] [Dense|H2] [u0_reference]   (defaults 41 1.5 H2)
//
// With u0_reference (e.g. the dense discrete solution's u(0)), the exit code says whether
// u(0) is within 1e-4 (relative) of it.
#include <FracH2_ApproximateInverse_decl.hpp>
#include <FracH2_DDKernel.hpp>
#include <FracH2_DenseOperator_decl.hpp>
#include <FracH2_FractionalSystem.hpp>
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
    const double s = 2 * ps.spacing;  // smoothing length s = 2h
    // 2. The operator -A (what CG solves with) and a preconditioner, on a Tpetra map of the
    //    points (rows spread over the ranks).
    auto map = Teuchos::rcp(new map_type(n, 0, comm));
    Teuchos::RCP<const operator_type> negA, prec;
    if (type == "Dense") {
      const DDKernel<> kernel(2, alpha, s);
      auto A = Teuchos::rcp(new DenseOperator<double, int, long long, Node>(map, [&](long long i, double* row) {
        for (long long j = 0; j < n; ++j) row[j] = kernel(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
      }));
      negA = negatedOperator(A);
    } else {
      // Defaults: H2 at 1e-10 and Preconditioner = "Automatic": Block Jacobi, the circulant (a
      // uniform grid, as here) or the approximate inverse, whichever is predicted to reach the
      // answer of "Number of solves" (1) solves soonest.  One solve on this grid gets the
      // circulant (elsewhere Block Jacobi); a program that reuses the preconditioner for many
      // right-hand sides sets "Number of solves" (or "Preconditioner" = "Approximate inverse").
      Teuchos::ParameterList params;
      params.sublist("Approximate inverse").set("Verbose", true);
      const FractionalSystem sys = createFractionalSystem(map, ps, alpha, s, params);
      negA = sys.negA;
      prec = sys.preconditioner;
      if (comm->getRank() == 0) {
        std::cout << "H2 operator " << sys.operatorMemory.totalBytes() / 1e6 << " MB (error "
                  << sys.operatorSampledError << "), built in " << sys.operatorSeconds << " s\n"
                  << "preconditioner: " << sys.choice.reason << "\n";
        if (!sys.approximateInverse.is_null())
          std::cout << "approximate inverse " << sys.approximateInverse->stats().memory.totalBytes() / 1e6 << " MB in "
                    << sys.preconditionerSeconds << " s\n";
      }
    }
    // 3. Right-hand side -q and the initial guess 0.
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
    // 4. Belos CG from the solver factory, right-preconditioned (any Belos solver works the same way).
    Belos::SolverFactory<double, multivector_type, operator_type> factory;
    auto params = Teuchos::rcp(new Teuchos::ParameterList);
    params->set("Convergence Tolerance", 1e-10);
    params->set("Maximum Iterations", 20000);
    auto solver = factory.create("CG", params);
    auto problem = Teuchos::rcp(new Belos::LinearProblem<double, multivector_type, operator_type>(negA, X, B));
    if (!prec.is_null()) problem->setRightPrec(prec);
    problem->setProblem();
    solver->setProblem(problem);
    const bool converged = solver->solve() == Belos::Converged;
    // 5. u at the origin (the grid's centre point for odd Nx).
    const long long centre = (n - 1) / 2;
    double u0 = 0, local = 0;
    const int l = map->getLocalElement(centre);
    if (l >= 0) local = X->getLocalViewHost(Tpetra::Access::ReadOnly)(l, 0);
    Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, local, Teuchos::outArg(u0));
    bool matches = true;
    if (argc > 4) matches = std::fabs(u0 - std::stod(argv[4])) <= 1e-4 * std::fabs(std::stod(argv[4]));
    if (comm->getRank() == 0) {
      std::cout.precision(15);
      std::cout << type << " operator, N = " << n << ", alpha = " << alpha << ": CG "
                << (converged ? "converged" : "did NOT converge") << " in " << solver->getNumIters()
                << " iterations, u(0) = " << u0 << "\n";
      if (argc > 4)
        std::cout << "u(0) " << (matches ? "matches" : "does NOT match") << " the reference " << argv[4]
                  << " to 1e-4\n";
    }
    status = converged && matches ? 0 : 1;
  }
  return status;
}
