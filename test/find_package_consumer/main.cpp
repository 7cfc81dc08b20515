// A Trilinos application using an installed FracH2 (headers under include/frach2/): the H2
// operator and the approximate inverse through the library's factory (createFractionalSystem),
// solved with Belos CG from the application's own code; the solution is checked against the
// dense operator's residual, and one dense entry against the kernel evaluated directly.  Then an
// H2 operator of the application's own kernel (createKernelOperator: the library's compiled build
// behind AnyKernel, no engine header installed) against the dense product of that kernel.
#include <frach2/FracH2_DDKernel.hpp>
#include <frach2/FracH2_DenseOperator_decl.hpp>
#include <frach2/FracH2_FractionalSystem.hpp>
#include <frach2/FracH2_KernelOperator.hpp>
#include <frach2/FracH2_ParticleSet.hpp>

#include <BelosLinearProblem.hpp>
#include <BelosSolverFactory.hpp>
#include <BelosSolverFactory_Tpetra.hpp>
#include <BelosTpetraAdapter.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>

#include <algorithm>
#include <cmath>
#include <iostream>

// The application's own kernel: k(x, y) = (2 + x.y / 16) exp(-|x - y|^2), symmetric, not a
// function of x - y alone (FracH2_Kernels.hpp: the kernel concept).
struct ScaledGaussian {
  static constexpr bool is_symmetric = true;
  int dim() const { return 2; }
  double operator()(const double* x, const double* y) const {
    const double dx = x[0] - y[0], dy = x[1] - y[1];
    return (2.0 + (x[0] * y[0] + x[1] * y[1]) / 16.0) * std::exp(-(dx * dx + dy * dy));
  }
};

int main(int argc, char** argv) {
  Tpetra::ScopeGuard guard(&argc, &argv);
  int rc = 0;
  {
    using namespace frach2;
    using MV = multivector_type;
    auto comm = Tpetra::getDefaultComm();
    const auto ps = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {17, 17, 1});
    const double alpha = 1.5, s = 2 * ps.spacing;
    const DDKernel<> k(2, alpha, s);
    auto map = Teuchos::rcp(new map_type(ps.size(), 0, comm));
    // The dense operator (exact): one entry against the kernel, and the reference residual below.
    auto dense = Teuchos::rcp(new DenseOperator<double, int, long long, Node>(map, [&](long long i, double* row) {
      for (long long j = 0; j < ps.size(); ++j) row[j] = k(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
    }));
    const long long g = map->getGlobalElement(0);
    const double expect = k(&ps.coords[2 * g], &ps.coords[2 * 5]) * ps.volumes[5];
    if (!(std::abs(dense->localEntry(0, 5) - expect) <= 1e-14 * std::abs(expect))) rc = 1;
    // The factory: the H2 operator at the steady defaults and the approximate inverse.
    Teuchos::ParameterList p;
    p.set("Preconditioner", std::string("Approximate inverse"));
    p.sublist("Approximate inverse").set("Iterations", 4);
    const FractionalSystem sys = createFractionalSystem(map, ps, alpha, s, p);
    std::cout << sys.A->description() << "\n" << sys.approximateInverse->description() << "\n";
    // Belos CG on -A U = -q, preconditioned by the inverse.
    auto B = Teuchos::rcp(new MV(map, 1)), X = Teuchos::rcp(new MV(map, 1));
    {
      auto b = B->getLocalViewHost(Tpetra::Access::OverwriteAll);
      for (std::size_t i = 0; i < map->getNodeNumElements(); ++i) {
        const double* x = &ps.coords[2 * map->getGlobalElement(i)];
        b(i, 0) = -std::exp(-0.5 * (x[0] * x[0] + x[1] * x[1])) / (2 * M_PI);
      }
    }
    X->putScalar(0.0);
    auto problem = Teuchos::rcp(new Belos::LinearProblem<double, MV, operator_type>(sys.negA, X, B));
    problem->setRightPrec(sys.preconditioner);
    problem->setProblem();
    auto params = Teuchos::rcp(new Teuchos::ParameterList);
    params->set("Convergence Tolerance", 1e-10);
    params->set("Maximum Iterations", 1000);
    Belos::SolverFactory<double, MV, operator_type> factory;
    auto solver = factory.create("CG", params);
    solver->setProblem(problem);
    const bool converged = solver->solve() == Belos::Converged;
    // The residual of the exact operator: || A U - q || / || q || (the H2 error ~1e-10 amplified).
    MV r(map, 1);
    dense->apply(*X, r);
    r.update(1.0, *B, 1.0);  // A U + (-q)
    Teuchos::Array<double> nr(1), nb(1);
    r.norm2(nr());
    B->norm2(nb());
    std::cout << "CG " << (converged ? "converged" : "did NOT converge") << " in " << solver->getNumIters()
              << " iterations; ||A U - q|| / ||q|| = " << nr[0] / nb[0] << " (dense A)\n";
    if (!converged || !(nr[0] / nb[0] < 1e-7) || solver->getNumIters() > 60) rc = 1;

    // The application's own kernel (symmetric, not translation invariant): its H2 operator at 1e-8
    // against the dense product of the same kernel.
    const ScaledGaussian mine{};
    Teuchos::ParameterList h2;
    h2.set("Leaf size", 32);
    h2.set("Compression tolerance", 1e-8);
    const KernelOperator K = createKernelOperator(map, ps, mine, 0.0, h2);
    auto denseMine = createDenseKernelOperator(map, ps, mine);
    MV x(map, 2), y(map, 2), yd(map, 2);
    x.randomize();
    K.A->apply(x, y);
    denseMine->apply(x, yd);
    y.update(-1.0, yd, 1.0);
    Teuchos::Array<double> ne(2), nd(2);
    y.normInf(ne());
    yd.normInf(nd());
    const double err = std::max(ne[0] / nd[0], ne[1] / nd[1]);
    std::cout << "own kernel: H2 operator in " << K.seconds << " s, ||K x - K_dense x|| / ||K_dense x|| = " << err
              << " (64 sampled rows: " << K.sampledError << ")\n";
    if (!(err < 1e-6) || !K.warnings.empty()) rc = 1;
  }
  return rc;
}
