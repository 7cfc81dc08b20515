// Example: implicit time steps of fractional diffusion, one approximate inverse for all of them.
//
// The paper's Case 1 (§5.1): u_t = Delta^alpha u on [-D, D]^2 from the fundamental solution
// u(x, 0.5) = G_alpha(x, 0.5) to t = 1.5.  frach2 integrates it explicitly (RK4), whose step is
// bounded by the stability limit 2.78 / rho(A), and rho(A) grows like h^-alpha.  An implicit
// scheme has no such bound.  Crank-Nicolson,
//
//   (I - tau/2 A) u_new = (I + tau/2 A) u_old,   i.e.   (sigma I - A) u_new = (sigma I + A) u_old,
//
// with sigma = 2/tau, solves one linear system per step, always with the same matrix
// sigma I - A, which is symmetric positive definite on a grid: Belos CG.  Its approximate inverse
// is what FracH2's hyperpower preconditioner builds when its "Regularization" is sigma
// (X ~ (-A + sigma I)^{-1}), so we build it once and reuse it for every step.  That is where the
// inverse pays for itself: its construction is shared by all the steps' solves.
//
// Whether it pays depends on the step: sigma I - A has condition number ~ 1 + tau rho(A) / 2, so
// for steps that keep Crank-Nicolson accurate plain CG needs only a few iterations, and the
// inverse (which costs more per application than A) pays only when tau rho(A) is large.  The
// program measures it instead of assuming it (benchmarks/examples.md has the numbers).
//
// The program does the steps twice, with the inverse and with plain CG, and prints the iterations
// and times of both, the inverse's construction time and the number of steps after which it has
// paid for itself.  With a reference (frach2's RK4 profile along y = 0, a CSV "x,u,exact") it
// checks the final solution against it: exit code 0 only if max |u - u_RK4| <= 1e-4 max |u_RK4|.
//
//   implicit_diffusion [Nx] [alpha] [tau] [reference.csv]      (defaults 41 1.5 0.01)
#include <FracH2_ApproximateInverse_decl.hpp>
#include <FracH2_BelosSolve.hpp>
#include <FracH2_FractionalSystem.hpp>
#include <FracH2_FundamentalSolution.hpp>
#include <FracH2_ParticleSet.hpp>

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>

#include <chrono>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <sstream>
#include <string>

namespace {
double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
// The "x,u" columns of a profile CSV (frach2's Output/Profile file).
std::map<double, double> readProfile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read the reference profile '" + path + "'");
  std::map<double, double> u;
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    std::istringstream row(line);
    std::string x, v;
    if (std::getline(row, x, ',') && std::getline(row, v, ',')) u[std::stod(x)] = std::stod(v);
  }
  if (u.empty()) throw std::runtime_error("the reference profile '" + path + "' has no rows");
  return u;
}
}  // namespace

int main(int argc, char** argv) {
  Tpetra::ScopeGuard guard(&argc, &argv);
  int status = 0;
  try {
    using namespace frach2;
    auto comm = Tpetra::getDefaultComm();
    const bool root = comm->getRank() == 0;
    const int nx = argc > 1 ? std::stoi(argv[1]) : 41;
    const double alpha = argc > 2 ? std::stod(argv[2]) : 1.5;
    const double tau = argc > 3 ? std::stod(argv[3]) : 0.01;
    const double t0 = 0.5, tf = 1.5;
    const int steps = static_cast<int>(std::lround((tf - t0) / tau));
    if (!(tau > 0) || std::fabs(steps * tau - (tf - t0)) > 1e-9)
      throw std::invalid_argument("tau = " + std::to_string(tau) + ": expected a positive step that divides 1");

    // 1. The particles: frach2's Case 1 grid (D = 4 tf^(1/alpha) R_alpha, nodal, s = 2h).
    const double D = 4.0 * std::pow(tf, 1.0 / alpha) * R_alpha(alpha);
    const ParticleSet ps = makeUniformGrid(2, {-D, -D, 0}, {D, D, 0}, {nx, nx, 1});
    const double s = 2 * ps.spacing;
    auto map = Teuchos::rcp(new map_type(ps.size(), 0, comm));

    // 2. The H2 operator A and the approximate inverse of sigma I - A, built once.  "Time-to-solution
    //    solves" = the number of steps: the hyperpower iteration stops where one more iteration would
    //    cost more than it saves over all the steps' CG solves.
    const double sigma = 2.0 / tau;
    Teuchos::ParameterList params;
    params.set("Preconditioner", std::string("Approximate inverse"));
    auto& inv = params.sublist("Approximate inverse");
    inv.set("Regularization", sigma);
    inv.set("Time-to-solution solves", steps);
    inv.set("CG tolerance", 1e-10);
    const FractionalSystem sys = createFractionalSystem(map, ps, alpha, s, params);
    for (const auto& w : sys.warnings)
      if (root) std::cout << "warning: " << w << "\n";
    const auto M = shiftedOperator(sys.A, -1.0, sigma);   // sigma I - A: what each step solves with
    const auto R = shiftedOperator(sys.A, 1.0, sigma);    // sigma I + A: the step's right-hand side
    if (root)
      std::cout << "Case 1, N = " << ps.size() << ", alpha = " << alpha << ", Crank-Nicolson, tau = " << tau << " ("
                << steps << " steps), sigma = 2/tau = " << sigma << "\n"
                << "H2 operator built in " << sys.operatorSeconds << " s (error " << sys.operatorSampledError
                << "); approximate inverse of sigma I - A in " << sys.preconditionerSeconds << " s ("
                << sys.approximateInverse->stats().iterations.size() << " hyperpower iterations)\n";

    // 3. The steps: u = G_alpha(x, 0.5), then one CG solve per step, from the previous u.
    auto initial = Teuchos::rcp(new multivector_type(map, 1));
    {
      auto u = initial->getLocalViewHost(Tpetra::Access::OverwriteAll);
      for (std::size_t i = 0; i < map->getNodeNumElements(); ++i) {
        const long long g = map->getGlobalElement(i);
        u(i, 0) = fundamentalSolution(2, alpha, std::hypot(ps.coords[2 * g], ps.coords[2 * g + 1]), t0);
      }
    }
    Teuchos::ParameterList belos;
    belos.set("Convergence Tolerance", 1e-10);
    belos.set("Maximum Iterations", 2000);
    struct Run { double seconds = 0; int iterations = 0; Teuchos::RCP<multivector_type> u; };
    auto integrate = [&](const Teuchos::RCP<const operator_type>& prec, const char* name) {
      Run run;
      run.u = Teuchos::rcp(new multivector_type(*initial, Teuchos::Copy));
      auto rhs = Teuchos::rcp(new multivector_type(map, 1));
      const auto start = std::chrono::steady_clock::now();
      for (int k = 1; k <= steps; ++k) {
        R->apply(*run.u, *rhs);  // (sigma I + A) u_old; u_old is also the initial guess
        const SolveResult r = solveWithBelos(M, prec, rhs, run.u, "CG", belos);
        if (!r.converged) throw std::runtime_error(std::string(name) + ": CG did not converge at step " + std::to_string(k));
        run.iterations += r.iterations;
        if (root && (k == 1 || k % (steps / 4 > 0 ? steps / 4 : 1) == 0))
          std::cout << "  " << name << ": step " << std::setw(4) << k << ", t = " << t0 + k * tau << ", CG "
                    << r.iterations << " iterations\n";
      }
      run.seconds = secondsSince(start);
      return run;
    };
    const Run withInverse = integrate(sys.preconditioner, "approximate inverse");
    const Run plain = integrate(Teuchos::null, "plain CG");

    // 4. What the inverse saved, and when it paid for itself.
    const double saved = (plain.seconds - withInverse.seconds) / steps;  // per step
    if (root) {
      std::cout << std::setprecision(4) << "approximate inverse: " << withInverse.iterations << " CG iterations ("
                << double(withInverse.iterations) / steps << " per step) in " << withInverse.seconds << " s + "
                << sys.preconditionerSeconds << " s construction\n"
                << "plain CG:            " << plain.iterations << " CG iterations (" << double(plain.iterations) / steps
                << " per step) in " << plain.seconds << " s\n";
      if (saved > 0)
        std::cout << "the inverse saves " << saved * 1e3 << " ms per step: it pays for itself after "
                  << std::ceil(sys.preconditionerSeconds / saved) << " steps (this run: " << steps << ")\n";
      else
        std::cout << "the inverse saves no time per step here (plain CG converges as fast): it never pays\n";
    }
    // The two runs solve the same systems: their answers agree to the solves' tolerance.
    auto diff = Teuchos::rcp(new multivector_type(*withInverse.u, Teuchos::Copy));
    diff->update(-1.0, *plain.u, 1.0);
    Teuchos::Array<double> dn(1), un(1);
    diff->normInf(dn());
    withInverse.u->normInf(un());
    if (root) std::cout << "the two runs differ by " << dn[0] / un[0] << " (max norm, relative)\n";
    if (!(dn[0] <= 1e-7 * un[0])) status = 1;

    // 5. Against frach2's RK4 run: the profile along y = 0 (nx odd: the grid's middle row).
    if (argc > 4) {
      const auto ref = readProfile(argv[4]);
      double local = 0, refMax = 0, maxDiff = 0;
      int matched = 0, matchedAll = 0;
      auto u = withInverse.u->getLocalViewHost(Tpetra::Access::ReadOnly);
      for (std::size_t i = 0; i < map->getNodeNumElements(); ++i) {
        const long long g = map->getGlobalElement(i);
        if (std::fabs(ps.coords[2 * g + 1]) > 0.25 * ps.spacing) continue;
        auto it = ref.lower_bound(ps.coords[2 * g] - 0.25 * ps.spacing);
        if (it == ref.end() || std::fabs(it->first - ps.coords[2 * g]) > 0.25 * ps.spacing) continue;
        local = std::max(local, std::fabs(u(i, 0) - it->second));
        ++matched;
      }
      for (const auto& r : ref) refMax = std::max(refMax, std::fabs(r.second));
      Teuchos::reduceAll(*comm, Teuchos::REDUCE_MAX, local, Teuchos::outArg(maxDiff));
      Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, matched, Teuchos::outArg(matchedAll));
      const bool ok = matchedAll == static_cast<int>(ref.size()) && maxDiff <= 1e-4 * refMax;
      if (root)
        std::cout << "against frach2's RK4 profile (" << matchedAll << " of " << ref.size() << " points): max |u - u_RK4| = "
                  << maxDiff / refMax << " x max |u_RK4| " << (ok ? "(within 1e-4)" : "(NOT within 1e-4)") << "\n";
      if (!ok) status = 1;
    }
  } catch (const std::exception& e) {
    std::cerr << "implicit_diffusion: error: " << e.what() << "\n";
    status = 1;
  }
  return status;
}
