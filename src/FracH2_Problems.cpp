// The problems of the frach2 application.  This translation unit (with the adapters'
// own) is where Tpetra's headers are compiled; keep the rest of src/ free of them.
#include "FracH2_Problems.hpp"

#include "FracH2_ApproximateInverse_decl.hpp"
#include "FracH2_BelosSolve.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_H2Matrix.hpp"
#include "FracH2_Hyperpower.hpp"
#include "FracH2_FractionalSystem.hpp"
#include "FracH2_HeatMap.hpp"
#include "FracH2_Collective.hpp"
#include "FracH2_ScaledOperator_decl.hpp"
#include "FracH2_OperatorFactory.hpp"
#include "FracH2_PreconditionerChoice.hpp"
#include "FracH2_TreeMap.hpp"

#include "FracH2_FundamentalSolution.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_ParticleSet.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Import.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>

#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <memory>
#include <ostream>
#include <random>
#include <sstream>
#include <stdexcept>

namespace frach2 {
namespace app {
namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

/// The particles and the kernel scaling of one run.
struct Discretization {
  ParticleSet particles;
  int dim = 2;
  double alpha = 1.5;
  double domainHalfWidth = 0;
  double h = 0;  ///< particle spacing
  double s = 0;  ///< smoothing length
  std::string particleKind;
};

double automaticHalfWidth(const std::string& problem, const Teuchos::ParameterList& p, double alpha) {
  if (problem == "Case 1 transient")
    return 4.0 * std::pow(p.sublist("Case 1").get<double>("Final time"), 1.0 / alpha) * R_alpha(alpha);
  if (problem == "Operator check") return 1.0;
  return 4.0;
}

Discretization makeDiscretization(const Teuchos::ParameterList& p) {
  const auto& d = p.sublist("Discretization");
  Discretization disc;
  disc.dim = d.get<int>("Dimension");
  disc.alpha = d.get<double>("Alpha");
  disc.particleKind = d.get<std::string>("Particles");
  const std::string problem = p.get<std::string>("Problem");
  disc.domainHalfWidth = d.get<double>("Domain half-width");
  if (disc.domainHalfWidth == 0) disc.domainHalfWidth = automaticHalfWidth(problem, p, disc.alpha);
  const double D = disc.domainHalfWidth;
  const std::int64_t nx = d.get<int>("Nx");
  std::array<double, 3> lo{-D, -D, -D}, hi{D, D, D};
  std::array<std::int64_t, 3> n{nx, nx, nx};
  if (disc.particleKind == "Grid") {
    disc.particles = d.get<std::string>("Grid") == "Cell" ? makeCellGrid(disc.dim, lo, hi, n)
                                                          : makeUniformGrid(disc.dim, lo, hi, n);
  } else if (disc.particleKind == "Disk") {
    if (disc.dim != 2)
      throw std::invalid_argument("Discretization/Particles = Disk needs Dimension = 2, got " +
                                  std::to_string(disc.dim));
    disc.particles = makeDiskGrid(2, D, nx);
  } else {
    const std::string file = d.get<std::string>("Particle file");
    if (file.empty())
      throw std::invalid_argument("Discretization/Particles = File needs Discretization/Particle file");
    disc.particles = readParticleCsv(file, disc.dim, d.get<double>("Particle volume"));
  }
  validateParticleSet(disc.particles, disc.particleKind == "File" ? d.get<std::string>("Particle file")
                                                                  : std::string("particle set"));
  disc.h = disc.particles.spacing;
  disc.s = d.get<double>("Smoothing ratio") * disc.h;
  return disc;
}

const double* point(const Discretization& disc, std::int64_t i) {
  return disc.particles.coords.data() + i * disc.dim;
}

double norm2(const double* x, int dim) {
  double r = 0;
  for (int k = 0; k < dim; ++k) r += x[k] * x[k];
  return std::sqrt(r);
}

std::int64_t nearestToOrigin(const Discretization& disc) {
  std::int64_t best = 0;
  double bestR = std::numeric_limits<double>::infinity();
  for (std::int64_t i = 0; i < disc.particles.size(); ++i) {
    const double r = norm2(point(disc, i), disc.dim);
    if (r < bestR) { bestR = r; best = i; }
  }
  return best;
}

using MV = multivector_type;

template <class F>
void fillLocal(MV& v, F f) {
  auto view = v.getLocalViewHost(Tpetra::Access::OverwriteAll);
  const auto& map = *v.getMap();
  for (std::size_t i = 0; i < map.getNodeNumElements(); ++i)
    view(i, 0) = f(map.getGlobalElement(static_cast<LocalOrdinal>(i)));
}

/// All entries of column 0 on rank 0 (empty elsewhere), in global index order.
std::vector<double> gatherToRoot(const MV& v) {
  const auto& map = v.getMap();
  const auto n = static_cast<GlobalOrdinal>(map->getGlobalNumElements());
  const bool root = map->getComm()->getRank() == 0;
  auto rootMap = Teuchos::rcp(new map_type(n, root ? static_cast<std::size_t>(n) : 0, 0, map->getComm()));
  MV all(rootMap, 1);
  Tpetra::Import<LocalOrdinal, GlobalOrdinal, Node> imp(map, rootMap);
  all.doImport(v, imp, Tpetra::INSERT);
  std::vector<double> out;
  if (root) {
    auto view = all.getLocalViewHost(Tpetra::Access::ReadOnly);
    out.assign(view.data(), view.data() + n);
  }
  return out;
}

/// Value of column 0 at global index g, on every rank.
double valueAt(const MV& v, GlobalOrdinal g) {
  const auto& map = *v.getMap();
  double local = 0;
  const LocalOrdinal l = map.getLocalElement(g);
  if (l != Teuchos::OrdinalTraits<LocalOrdinal>::invalid())
    local = v.getLocalViewHost(Tpetra::Access::ReadOnly)(l, 0);
  double global = 0;
  Teuchos::reduceAll(*map.getComm(), Teuchos::REDUCE_SUM, local, Teuchos::outArg(global));
  return global;
}

/// Largest |eigenvalue| of A by power iteration (A is similar to a symmetric matrix).
double spectralRadius(const operator_type& A, int iterations) {
  MV v(A.getDomainMap(), 1), w(A.getDomainMap(), 1);
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> u(0.5, 1.5);
  // The same pseudo-random vector on any number of ranks: draw by global index.
  fillLocal(v, [&](GlobalOrdinal g) {
    std::mt19937_64 r(12345 + 7919 * static_cast<std::uint64_t>(g));
    return u(r) * ((g % 2) ? 1.0 : -1.0);
  });
  double lambda = 0;
  Teuchos::Array<double> nrm(1);
  for (int it = 0; it < iterations; ++it) {
    v.norm2(nrm());
    v.scale(1.0 / nrm[0]);
    A.apply(v, w);
    w.norm2(nrm());
    lambda = nrm[0];
    v.update(1.0, w, 0.0);  // (Tpetra's assignment is shallow: no std::swap)
  }
  return lambda;
}

/// Safety factor on the power-iteration estimate of rho(A) for non-grid particle sets.
constexpr double kSpectralRadiusMargin = 1.1;

/// The transient accuracy rule's cap: where rho(A) T is small the operator is compressed to
/// this (the paper's tolerance; Table 3's L1 errors move by < 0.2 % at Nx = 321).
constexpr double kTransientToleranceCap = 1e-6;

/// The Fourier-symbol estimate of rho(A) on a uniform grid (ARCHITECTURE.md §5).
double uniformGridRadius(double alpha, double s) {
  return std::pow(2 * alpha, alpha / 2) * std::exp(-alpha / 2) * std::pow(s, -alpha);
}

struct TimeStepChoice {
  double dt = 0;
  long long steps = 0;
  double limit = 0;
  double rho = 0;
  int stages = 0;  ///< RKC: stages per step (chosen for stability); RK4: 4, Euler: 1
};

/// RKC's default step (Case 1/Time step not given): RKC is second order in time, and at this step
/// its difference from RK4 is far below the L1 error down to Nx = 1,281 at alpha = 1.9
/// (benchmarks/paper/README.md).
constexpr double kRkcTimeStepCap = 0.005;
/// The most RKC stages per step: rho(A) dt up to ~6.5e5.  (More would be a step far too long
/// for accuracy, and the stage recurrence's rounding grows with s.)
constexpr int kRkcMaxStages = 1000;

/// The second-order Runge-Kutta-Chebyshev method with damping eps = 2/13 (Sommeijer,
/// Shampine & Verwer, J. Comput. Appl. Math. 88 (1998) 315-326, eqs. (2.1)-(2.6)): s stages,
/// one product with A each, stable on [-beta(s), 0] with beta(s) ~ 0.65 s^2.  Why: Case 1's
/// explicit step is bound by rho(A) ~ h^-alpha (RK4's step count at alpha = 1.9 and
/// Nx = 1,281: benchmarks/paper/README.md); the solution is smooth in time, so an
/// accuracy-bound step with s ~ sqrt(dt rho / 0.65) stages costs far fewer products.
struct RkcCoefficients {
  static constexpr double kDamping = 2.0 / 13.0;
  int s = 0;
  double w0 = 0, w1 = 0;
  // stage j = 1..s (index j; entries 0 unused): Y_j = (1 - mu - nu) Y_0 + mu Y_{j-1} + nu Y_{j-2}
  //                                                  + mut dt F(Y_{j-1}) + gamt dt F(Y_0)
  std::vector<double> mu, nu, mut, gamt;

  explicit RkcCoefficients(int stages) : s(stages), mu(s + 1), nu(s + 1), mut(s + 1), gamt(s + 1) {
    if (s < 2) throw std::invalid_argument("RKC needs at least 2 stages");
    w0 = 1 + kDamping / (static_cast<double>(s) * s);
    // Chebyshev T_j(w0) and its first two derivatives, j = 0..s.
    std::vector<double> T(s + 1), dT(s + 1), ddT(s + 1);
    T[0] = 1, dT[0] = 0, ddT[0] = 0, T[1] = w0, dT[1] = 1, ddT[1] = 0;
    for (int j = 2; j <= s; ++j) {
      T[j] = 2 * w0 * T[j - 1] - T[j - 2];
      dT[j] = 2 * T[j - 1] + 2 * w0 * dT[j - 1] - dT[j - 2];
      ddT[j] = 4 * dT[j - 1] + 2 * w0 * ddT[j - 1] - ddT[j - 2];
    }
    w1 = dT[s] / ddT[s];
    std::vector<double> b(s + 1);
    for (int j = 2; j <= s; ++j) b[j] = ddT[j] / (dT[j] * dT[j]);
    b[0] = b[1] = b[2];
    auto a = [&](int j) { return 1 - b[j] * T[j]; };
    mut[1] = b[1] * w1;
    for (int j = 2; j <= s; ++j) {
      mu[j] = 2 * b[j] * w0 / b[j - 1];
      nu[j] = -b[j] / b[j - 2];
      mut[j] = 2 * b[j] * w1 / b[j - 1];
      gamt[j] = -a(j - 1) * mut[j];
    }
    beta = (w0 + 1) * ddT[s] / dT[s];
  }
  double beta = 0;  ///< the real stability boundary: stable for dt * rho(A) <= beta

  /// The fewest stages (>= 2) stable for dt * rho <= 0.9 beta(s); 0 if more than kRkcMaxStages.
  static int stagesFor(double dtRho) {
    if (!(dtRho <= 0.9 * 0.6 * kRkcMaxStages * kRkcMaxStages)) return 0;  // beta(s) > 0.6 s^2 (s >= 2)
    // beta(s) < (2/3) s^2: start just below the answer
    int s = std::max(2, static_cast<int>(std::sqrt(dtRho / (0.9 * 2.0 / 3.0))) - 1);
    while (s <= kRkcMaxStages && RkcCoefficients(s).beta * 0.9 < dtRho) ++s;
    return s <= kRkcMaxStages ? s : 0;
  }
};

/// The number of steps of a given dt over `duration`; an error if dt does not divide it.
long long wholeSteps(const std::string& where, double givenDt, double duration) {
  const auto steps = static_cast<long long>(std::llround(duration / givenDt));
  if (steps < 1 || std::abs(steps * givenDt - duration) > 1e-9 * duration) {
    std::ostringstream msg;
    msg << where << "/Time step = " << givenDt << " does not divide the interval " << duration
        << " into whole steps";
    throw std::invalid_argument(msg.str());
  }
  return steps;
}

TimeStepChoice chooseTimeStep(const std::string& where, const std::string& integrator, double duration,
                              bool given, double givenDt, double cap, const operator_type& A,
                              const Discretization& disc) {
  TimeStepChoice c;
  // Power iteration approaches rho(A) from below; a time step just above the true limit
  // must not pass.  Grids: the Fourier-symbol value is an upper bound.  Other sets (Disk,
  // File): a 10 % margin over 40 iterations (on a disk they come well within it).
  c.rho = spectralRadius(A, 40);
  if (disc.particleKind == "Grid")
    c.rho = std::max(c.rho, uniformGridRadius(disc.alpha, disc.s));
  else
    c.rho *= kSpectralRadiusMargin;
  if (integrator == "RKC") {
    // Stable for any dt with enough stages: dt is the accuracy cap (or the given step).
    c.steps = given ? wholeSteps(where, givenDt, duration) : static_cast<long long>(std::ceil(duration / cap - 1e-12));
    c.dt = duration / c.steps;
    c.stages = RkcCoefficients::stagesFor(c.dt * c.rho);
    if (c.stages == 0) {
      std::ostringstream msg;
      msg << where << "/Time step = " << c.dt << " needs more than " << kRkcMaxStages
          << " RKC stages (rho(A) dt = " << c.rho * c.dt << "): expected dt <= "
          << 0.9 * 0.6 * kRkcMaxStages * kRkcMaxStages / c.rho;
      throw std::invalid_argument(msg.str());
    }
    c.limit = 0.9 * RkcCoefficients(c.stages).beta / c.rho;
    return c;
  }
  const double factor = integrator == "RK4" ? 2.78 : 2.0;
  c.stages = integrator == "RK4" ? 4 : 1;
  c.limit = factor / c.rho;
  if (given) {
    if (givenDt > c.limit) {
      std::ostringstream msg;
      msg << where << "/Time step = " << givenDt << " is unstable for " << integrator
          << ": expected dt < " << factor << "/rho(A) = " << c.limit << " (rho(A) = " << c.rho << ")";
      throw std::invalid_argument(msg.str());
    }
    c.dt = givenDt;
    c.steps = wholeSteps(where, givenDt, duration);
  } else {
    const double target = std::min(cap, 0.9 * c.limit);
    c.steps = static_cast<long long>(std::ceil(duration / target - 1e-12));
    c.dt = duration / c.steps;
  }
  return c;
}

/// One step of u' = A u - q (q may be null) by explicit Euler, RK4 or RKC (s stages).
class Integrator {
 public:
  Integrator(const operator_type& A, const MV* q, const std::string& method, int stages = 0)
      : A_(A), q_(q), rk4_(method == "RK4"),
        k1_(A.getDomainMap(), 1), k2_(A.getDomainMap(), 1), k3_(A.getDomainMap(), 1),
        k4_(A.getDomainMap(), 1), tmp_(A.getDomainMap(), 1) {
    if (method == "RKC") rkc_ = std::make_unique<RkcCoefficients>(stages);
  }

  void step(MV& u, double dt) {
    if (rkc_) {
      rkcStep(u, dt);
      return;
    }
    if (!rk4_) {
      rhs(u, k1_);
      u.update(dt, k1_, 1.0);
      return;
    }
    rhs(u, k1_);
    tmp_.update(1.0, u, 0.5 * dt, k1_, 0.0);
    rhs(tmp_, k2_);
    tmp_.update(1.0, u, 0.5 * dt, k2_, 0.0);
    rhs(tmp_, k3_);
    tmp_.update(1.0, u, dt, k3_, 0.0);
    rhs(tmp_, k4_);
    u.update(dt / 6, k1_, dt / 3, k2_, 1.0);
    u.update(dt / 3, k3_, dt / 6, k4_, 1.0);
  }

 private:
  // Y_0 = u; F_0 = F(u) in k1_; the stages rotate through tmp_, k3_, k4_ (Y_{j-1}, Y_{j-2}, Y_j).
  void rkcStep(MV& u, double dt) {
    const RkcCoefficients& c = *rkc_;
    MV* prev2 = &k3_;  // Y_{j-2}
    MV* prev1 = &tmp_; // Y_{j-1}
    MV* next = &k4_;   // Y_j
    rhs(u, k1_);
    prev2->update(1.0, u, 0.0);
    prev1->update(1.0, u, c.mut[1] * dt, k1_, 0.0);
    for (int j = 2; j <= c.s; ++j) {
      rhs(*prev1, k2_);
      next->update(1 - c.mu[j] - c.nu[j], u, c.mu[j], *prev1, 0.0);
      next->update(c.nu[j], *prev2, c.mut[j] * dt, k2_, 1.0);
      next->update(c.gamt[j] * dt, k1_, 1.0);
      std::swap(prev2, prev1);  // Y_{j-1} becomes Y_{j-2} ...
      std::swap(prev1, next);   // ... and Y_j becomes Y_{j-1}
    }
    u.update(1.0, *prev1, 0.0);
  }

  void rhs(const MV& u, MV& out) {
    A_.apply(u, out);
    if (q_) out.update(-1.0, *q_, 1.0);
  }
  const operator_type& A_;
  const MV* q_;
  bool rk4_;
  MV k1_, k2_, k3_, k4_, tmp_;
  std::unique_ptr<RkcCoefficients> rkc_;
};

class Progress {
 public:
  Progress(std::ostream& out, bool enabled, bool root, std::string what)
      : out_(out), on_(enabled && root), what_(std::move(what)), t0_(Clock::now()), last_(t0_) {}
  void update(long long step, long long total, const std::string& extra) {
    if (!on_) return;
    const auto now = Clock::now();
    if (step != total && std::chrono::duration<double>(now - last_).count() < 2.0) return;
    last_ = now;
    const double el = secondsSince(t0_);
    out_ << what_ << ": step " << step << "/" << total << " (" << std::fixed << std::setprecision(1)
         << 100.0 * step / total << "%), " << el << " s elapsed, ~"
         << (step ? el * (total - step) / step : 0.0) << " s left" << std::defaultfloat
         << (extra.empty() ? "" : ", " + extra) << std::endl;
  }

 private:
  std::ostream& out_;
  bool on_;
  std::string what_;
  Clock::time_point t0_, last_;
};

std::string fmt(double v, int prec = 6) {
  std::ostringstream o;
  o << std::setprecision(prec) << v;
  return o.str();
}

class Table {
 public:
  void row(const std::string& k, const std::string& v) { rows_.emplace_back(k, v); }
  std::string str() const {
    std::size_t w = 0;
    for (const auto& r : rows_) w = std::max(w, r.first.size());
    std::ostringstream o;
    o << std::string(w + 26, '-') << "\n";
    for (const auto& r : rows_) o << "  " << std::left << std::setw(w) << r.first << "  " << r.second << "\n";
    o << std::string(w + 26, '-') << "\n";
    return o.str();
  }

 private:
  std::vector<std::pair<std::string, std::string>> rows_;
};

void writeFieldFiles(const Teuchos::ParameterList& p, const Discretization& disc, const MV& u,
                     const std::string& title, bool root, Table& table,
                     const std::function<double(const double*)>& exact = nullptr) {
  const auto& out = p.sublist("Output");
  const std::string profile = out.get<std::string>("Profile file");
  const std::string vtk = out.get<std::string>("VTK file");
  // A heat map needs a plane: 1D runs write none (documented with the parameter).
  const std::string png = disc.dim >= 2 ? out.get<std::string>("PNG file") : std::string();
  if (profile.empty() && vtk.empty() && png.empty()) return;
  // Rank 0 writes after the gather; a failed write stops every rank with its message.
  collectively(*u.getMap()->getComm(), "output", [&] {
    const auto all = gatherToRoot(u);
    if (!root) return;
    if (!profile.empty())
      writeFileAtomically(profile, profileCsv(disc.dim, disc.particles.coords, all, disc.h, exact));
    if (!vtk.empty())
      writeFileAtomically(vtk, fieldVtk(disc.dim, disc.particles.coords, {{"u", all}}, title));
    if (!png.empty()) {
      std::string note;
      writeFileAtomically(png, fieldPng(disc.dim, disc.particles.coords, all, disc.h, "u", &note));
      table.row("heat map", png + ": " + note);
    }
  });
}

/// What every problem runs on: the parameters, the particles, the operator and its map, and
/// where the results go (the summary table and JSON).  runProblem builds it; one function per
/// problem below uses it.
struct ProblemContext {
  const Teuchos::ParameterList& p;
  const Teuchos::RCP<const Teuchos::Comm<int>>& comm;
  std::ostream& progressOut;
  bool root;
  const std::string& problem;
  const Discretization& disc;
  GlobalOrdinal N;
  const Teuchos::RCP<const map_type>& rowMap;
  const OperatorBundle& op;
  const operator_type& A;
  std::int64_t origin;
  Table& table;
  JsonObject& js;
  JsonObject& timings;
  Clock::time_point& t0;
};

/// Case 1 transient (paper §5.1): from the fundamental solution at t0 to tf, the L1 error (21).
void runCase1Transient(const ProblemContext& ctx) {
  const Teuchos::ParameterList& p = ctx.p;
  const Teuchos::RCP<const Teuchos::Comm<int>>& comm = ctx.comm;
  std::ostream& progressOut = ctx.progressOut;
  const bool root = ctx.root;
  const Discretization& disc = ctx.disc;
  const Teuchos::RCP<const map_type>& rowMap = ctx.rowMap;
  const operator_type& A = ctx.A;
  const std::int64_t origin = ctx.origin;
  Table& table = ctx.table;
  JsonObject& js = ctx.js;
  JsonObject& timings = ctx.timings;
  Clock::time_point& t0 = ctx.t0;
  const auto& c = p.sublist("Case 1");
  const double tInit = c.get<double>("Initial time"), tFinal = c.get<double>("Final time");
  if (!(tFinal > tInit))
    throw std::invalid_argument("Case 1/Final time = " + fmt(tFinal) +
                                " must be larger than Case 1/Initial time = " + fmt(tInit));
  const std::string method = c.get<std::string>("Integrator");
  const auto ts = chooseTimeStep("Case 1", method, tFinal - tInit, c.isParameter("Time step"),
                                 c.isParameter("Time step") ? c.get<double>("Time step") : 0.0,
                                 method == "RKC" ? kRkcTimeStepCap : 0.01, A, disc);
  MV u(rowMap, 1);
  fillLocal(u, [&](GlobalOrdinal g) {
    return fundamentalSolution(disc.dim, disc.alpha, norm2(point(disc, g), disc.dim), tInit);
  });
  Integrator integ(A, nullptr, method, ts.stages);
  Progress prog(progressOut, p.sublist("Output").get<bool>("Progress"), root, "Case 1");
  for (long long s = 1; s <= ts.steps; ++s) {
    integ.step(u, ts.dt);
    prog.update(s, ts.steps, "t = " + fmt(tInit + s * ts.dt, 4));
  }
  // The L1 error (21) over the box [-a, a]^d.
  const double a = c.get<double>("Error box half-width");
  double local = 0;
  {
    auto v = u.getLocalViewHost(Tpetra::Access::ReadOnly);
    for (std::size_t i = 0; i < rowMap->getNodeNumElements(); ++i) {
      const auto g = rowMap->getGlobalElement(static_cast<LocalOrdinal>(i));
      const double* x = point(disc, g);
      bool inside = true;
      for (int k = 0; k < disc.dim; ++k) inside = inside && std::abs(x[k]) <= a * (1 + 1e-12);
      if (!inside) continue;
      const double exact = fundamentalSolution(disc.dim, disc.alpha, norm2(x, disc.dim), tFinal);
      local += disc.particles.volumes[g] * std::abs(v(i, 0) - exact);
    }
  }
  double sum = 0;
  Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, local, Teuchos::outArg(sum));
  const double l1 = sum / fundamentalSolutionBoxIntegral(disc.dim, disc.alpha, tFinal, a);
  const double uCenter = valueAt(u, origin);
  const double tSolve = secondsSince(t0);
  timings.set("time_integration", tSolve);
  js.set("integrator", method).set("time_step", ts.dt).set("steps", ts.steps).set("stages", ts.stages)
      .set("spectral_radius", ts.rho).set("stability_limit", ts.limit)
      .set("l1_error", l1).set("u_origin", uCenter);
  table.row("integrator", method + ", dt = " + fmt(ts.dt) + ", " + std::to_string(ts.steps) + " steps" +
                              (method == "RKC" ? " of " + std::to_string(ts.stages) + " stages" : "") +
                              " (limit " + fmt(ts.limit, 4) + ")");
  table.row("time integration", fmt(tSolve, 4) + " s");
  table.row("L1 error (21)", fmt(l1, 12));
  table.row("u(0, tf)", fmt(uCenter, 12));
  writeFieldFiles(p, disc, u, "FracH2 Case 1 u(tf)", root, table, [&](const double* x) {
    return fundamentalSolution(disc.dim, disc.alpha, norm2(x, disc.dim), tFinal);
  });
}

/// Case 2 transient (paper §5.2.1): explicit Euler pseudo-transient to tf, the history of (25).
void runCase2Transient(const ProblemContext& ctx) {
  const Teuchos::ParameterList& p = ctx.p;
  const Teuchos::RCP<const Teuchos::Comm<int>>& comm = ctx.comm;
  std::ostream& progressOut = ctx.progressOut;
  const bool root = ctx.root;
  const Discretization& disc = ctx.disc;
  const Teuchos::RCP<const map_type>& rowMap = ctx.rowMap;
  const operator_type& A = ctx.A;
  const std::int64_t origin = ctx.origin;
  Table& table = ctx.table;
  JsonObject& js = ctx.js;
  JsonObject& timings = ctx.timings;
  Clock::time_point& t0 = ctx.t0;
  MV q(rowMap, 1);
  fillLocal(q, [&](GlobalOrdinal g) { return case2Source(disc.dim, norm2(point(disc, g), disc.dim)); });
  MV u(rowMap, 1);
  u.putScalar(0.0);
  const auto& c = p.sublist("Case 2 transient");
  const double tFinal = c.get<double>("Final time");
  const auto ts = chooseTimeStep("Case 2 transient", "Explicit Euler", tFinal, true,
                                 c.get<double>("Time step"), 0, A, disc);
  const int every = c.get<int>("History interval");
  Integrator integ(A, &q, "Explicit Euler");
  Progress prog(progressOut, p.sublist("Output").get<bool>("Progress"), root, "Case 2 transient");
  std::ostringstream history;
  history << "step,t,u_origin,delta_u\n" << std::setprecision(17);
  double uLast = 0, deltaLast = 0;
  long long recorded = 0;
  for (long long s = 1; s <= ts.steps; ++s) {
    const bool record = s % every == 0 || s == ts.steps || s == 1;
    const double uBefore = record ? valueAt(u, origin) : 0.0;
    integ.step(u, ts.dt);
    if (record) {
      // (25): relative change of u at the origin over this step.
      uLast = valueAt(u, origin);
      deltaLast = uBefore != 0 ? uLast / uBefore - 1 : std::numeric_limits<double>::infinity();
      history << s << "," << s * ts.dt << "," << uLast << "," << deltaLast << "\n";
      ++recorded;
    }
    prog.update(s, ts.steps, "t = " + fmt(s * ts.dt, 5) + ", u(0) = " + fmt(uLast, 6));
  }
  const double tSolve = secondsSince(t0);
  timings.set("time_integration", tSolve);
  js.set("integrator", "Explicit Euler").set("time_step", ts.dt).set("steps", ts.steps)
      .set("spectral_radius", ts.rho).set("stability_limit", ts.limit)
      .set("u_origin", uLast).set("final_delta_u", deltaLast);
  table.row("integrator", "Explicit Euler, dt = " + fmt(ts.dt) + ", " + std::to_string(ts.steps) +
                              " steps (limit " + fmt(ts.limit, 4) + ")");
  table.row("time integration", fmt(tSolve, 4) + " s");
  table.row("u(0, t_final)", fmt(uLast, 12));
  table.row("delta u (25) at the end", fmt(deltaLast, 4));
  const std::string historyFile = c.get<std::string>("History file");
  // Written by rank 0, agreed by all: a failed write stops every rank with the same
  // message (no rank waits in the gather below for one that threw).
  collectively(*comm, "output", [&] {
    if (root && !historyFile.empty()) writeFileAtomically(historyFile, history.str());
  });
  if (!historyFile.empty()) table.row("history", historyFile + " (" + std::to_string(recorded) + " rows)");
  writeFieldFiles(p, disc, u, "FracH2 Case 2 transient u", root, table);
}

/// Case 2 steady (paper §5.2.2): a Belos solve of -A U = -q with the chosen preconditioner.
void runCase2Steady(const ProblemContext& ctx) {
  const Teuchos::ParameterList& p = ctx.p;
  const Teuchos::RCP<const Teuchos::Comm<int>>& comm = ctx.comm;
  std::ostream& progressOut = ctx.progressOut;
  const bool root = ctx.root;
  const Discretization& disc = ctx.disc;
  const GlobalOrdinal N = ctx.N;
  const Teuchos::RCP<const map_type>& rowMap = ctx.rowMap;
  const OperatorBundle& op = ctx.op;
  const operator_type& A = ctx.A;
  const std::int64_t origin = ctx.origin;
  Table& table = ctx.table;
  JsonObject& js = ctx.js;
  JsonObject& timings = ctx.timings;
  Clock::time_point& t0 = ctx.t0;
  MV q(rowMap, 1);
  fillLocal(q, [&](GlobalOrdinal g) { return case2Source(disc.dim, norm2(point(disc, g), disc.dim)); });
  MV u(rowMap, 1);
  u.putScalar(0.0);
  const auto& c = p.sublist("Case 2 steady");
  const std::string solver = c.get<std::string>("Solver");
  // A = K diag(V) is symmetric only for uniform volumes: CG on a non-symmetric -A
  // returns a meaningless answer without a word, so it is refused by name.
  // (the circulant refuses unequal volumes itself, by its own name)
  if (solver == "CG" && c.get<std::string>("Preconditioner") != "Circulant") {
    const auto& vol = disc.particles.volumes;
    for (std::size_t i = 1; i < vol.size(); ++i)
      if (std::fabs(vol[i] - vol[0]) > 1e-12 * std::fabs(vol[0]))
        throw std::invalid_argument(
            "Case 2 steady/Solver = CG needs a symmetric operator, but the particle volumes differ (V_0 = " +
            fmt(vol[0], 6) + ", V_" + std::to_string(i) + " = " + fmt(vol[i], 6) +
            "): -A = -K diag(V) is not symmetric; use Case 2 steady/Solver = GMRES (with a named Preconditioner: "
            "Block Jacobi, Diagonal or None)");
  }
  auto negA = Teuchos::rcp(new ScaledOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(op.A, -1.0));
  using DistOp = DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  const std::string requested = c.get<std::string>("Preconditioner");
  const int nSolves = c.get<int>("Number of solves");
  const double cgTol = c.sublist("Belos").get<double>("Convergence Tolerance");
  if (requested == "Automatic" && solver != "CG") {
    belosValidParameters(solver);  // (an unknown solver is named as such first)
    throw std::invalid_argument("Case 2 steady/Preconditioner = Automatic cannot judge Solver = \"" + solver +
                                "\": its model predicts CG's iterations (and the approximate inverse needs CG's "
                                "symmetric operator); name the Preconditioner (e.g. \"Block Jacobi\") for this solver");
  }
  // The library's factory builds the preconditioner (createPreconditioner, FracH2_FractionalSystem.hpp):
  // from the H2 operator when A is one, else (Dense, FFT) from an H2 operator it builds with
  // Operator/H2 for the preconditioners that need one.  frach2's names map one to one onto its list.
  FractionalSystem sys;
  sys.A = Teuchos::rcp_dynamic_cast<const DistOp>(op.A);
  sys.negA = negA;
  Teuchos::ParameterList lp;
  {
    Teuchos::ParameterList h2List(p.sublist("Operator").sublist("H2"));
    h2List.remove("Block structure PNG", false);  // (frach2's own output)
    lp.set("H2", h2List);
    lp.set("Automatic m", p.sublist("Operator").get<bool>("Automatic m"));
    lp.set("Preconditioner", requested);
    lp.set("Number of solves", nSolves);
    lp.set("Convergence tolerance", cgTol);
    lp.set("Block size", c.get<int>("Block size"));
    lp.set("Circulant type", c.get<std::string>("Circulant type"));
    lp.set("Circulant size", c.get<std::string>("Circulant size"));
    lp.set("Near field drop tolerance", c.get<double>("Near field drop tolerance"));
    lp.set("Near field diagonal shift", c.get<double>("Near field diagonal shift"));
    lp.set("Ifpack2 type", c.get<std::string>("Ifpack2 type"));
    lp.set("Approximate inverse", c.sublist("Approximate inverse"));
    for (const char* sub : {"Ifpack2", "MueLu"})
      if (c.isSublist(sub)) lp.set(sub, c.sublist(sub));
  }
  try {
    createPreconditioner(sys, disc.particles, disc.alpha, disc.s, lp);
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    if (requested != "Circulant" || msg.find("uniform grid") == std::string::npos) throw;
    throw std::invalid_argument(msg + " (Discretization/Particles = Grid; this particle set: " +
                                disc.particles.description + ")");
  }
  for (const auto& w : sys.warnings) {
    if (solver != "CG" && w.find("solve with GMRES, not CG") != std::string::npos) continue;  // (it does)
    if (root) progressOut << "frach2: warning: " << w << std::endl;
  }
  const Teuchos::RCP<const operator_type> prec = sys.preconditioner;
  const std::string pcName = requested == "Automatic" ? sys.choice.choice : requested;
  timings.set("preconditioner_setup", sys.preconditionerSeconds);
  if (sys.preconditionerBlocks > 0) js.set("preconditioner_blocks", static_cast<long long>(sys.preconditionerBlocks));
  if (requested == "Automatic") {
    const auto& choice = sys.choice;
    timings.set("preconditioner_choice", choice.probe_seconds + choice.source_seconds);
    auto& jc = js.object("preconditioner_choice");
    jc.set("choice", choice.choice).set("number_of_solves", static_cast<long long>(nSolves))
        .set("reason", choice.reason).set("probe_seconds", choice.probe_seconds)
        .set("source_seconds", choice.source_seconds)
        .set("block_jacobi_predicted_seconds", choice.blockJacobiTotal())
        .set("block_jacobi_predicted_iterations", static_cast<long long>(choice.bj_iterations))
        .set("block_jacobi_iteration_seconds", choice.bj_iteration_seconds)
        .set("condition_estimate", choice.condition_estimate)
        .set("inverse_predicted_seconds", choice.inverseTotal())
        .set("inverse_predicted_construction_seconds", choice.inverse_construction_seconds)
        .set("inverse_predicted_iterations", static_cast<long long>(choice.inverse_iterations))
        .set("inverse_predicted_hyperpower_iterations", static_cast<long long>(choice.hyperpower_iterations))
        .set("inverse_predicted_columns_per_iteration", static_cast<long long>(choice.columns_per_iteration))
        .set("inverse_predicted_residual", choice.inverse_residual)
        .set("dense_sampling_columns", static_cast<long long>(choice.dense_columns))
        .set("coupling_levels", static_cast<long long>(choice.coupling_levels))
        .set("column_seconds", choice.column_seconds)
        .set("break_even_solves", std::isfinite(choice.break_even_solves) ? choice.break_even_solves : -1.0);
    table.row("preconditioner choice", "Automatic: " + choice.reason + " (probe " + fmt(choice.probe_seconds, 3) + " s)");
  }
  if (pcName == "Block Jacobi" || pcName == "Diagonal") {
    table.row("preconditioner setup", pcName + ", " + fmt(sys.preconditionerSeconds, 4) + " s");
  } else if (pcName == "Circulant") {
    const auto& e = Teuchos::rcp_dynamic_cast<const CirculantOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>>(
                        prec, true)->engine();
    js.object("circulant")
        .set("type", c.get<std::string>("Circulant type"))
        .set("size_rule", c.get<std::string>("Circulant size"))
        .set("size", static_cast<long long>(e.circulantSize()[0]))
        .set("lambda_min", e.minEigenvalue())
        .set("lambda_max", e.maxEigenvalue())
        .set("bytes_per_rank", static_cast<long long>(e.memoryBytes()))
        .set("setup_seconds", sys.preconditionerSeconds);
    table.row("preconditioner setup", e.description() + ", " + fmt(e.memoryBytes() / 1e6, 4) + " MB per rank, " +
                                          fmt(sys.preconditionerSeconds, 4) + " s");
  } else if (pcName == "Ifpack2" || pcName == "MueLu") {
    const auto& ns = sys.nearFieldStats;
    double bytes = ns.local_bytes, maxBytes = 0;
    Teuchos::reduceAll(*comm, Teuchos::REDUCE_MAX, 1, &bytes, &maxBytes);
    const std::string what = pcName == "Ifpack2" ? "Ifpack2 " + c.get<std::string>("Ifpack2 type") : "MueLu";
    js.object("near_field")
        .set("entries", static_cast<long long>(ns.global_entries))
        .set("dropped_entries", static_cast<long long>(ns.dropped_entries))
        .set("drop_tolerance", c.get<double>("Near field drop tolerance"))
        .set("max_bytes_per_rank", maxBytes)
        .set("matrix_seconds", ns.seconds)
        .set("preconditioner", what)
        .set("setup_seconds", sys.preconditionerSeconds);
    table.row("near field", fmt(static_cast<double>(ns.global_entries), 4) + " entries (" +
                                fmt(static_cast<double>(ns.global_entries) / static_cast<double>(N), 4) +
                                " per row, " + fmt(static_cast<double>(ns.dropped_entries), 4) + " dropped), " +
                                fmt(maxBytes / 1e6, 4) + " MB on the largest rank, " + fmt(ns.seconds, 3) + " s");
    table.row("preconditioner setup", what + " on the near field, " + fmt(sys.preconditionerSeconds, 4) + " s");
  } else if (pcName == "Approximate inverse") {
    const auto& inv = sys.approximateInverse;
    const auto& hs = inv->stats();
    const double tInverse = sys.approximateInverseSeconds;
    // (the parts' bytes added over the ranks)
    auto mem = inv->inverse().memoryStats();
    {
      std::int64_t* f[5] = {&mem.dense_bytes, &mem.basis_bytes, &mem.transfer_bytes, &mem.coupling_bytes,
                            &mem.index_bytes};
      long long m[5], all[5];
      for (int k = 0; k < 5; ++k) m[k] = static_cast<long long>(*f[k]);
      Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, 5, m, all);
      for (int k = 0; k < 5; ++k) *f[k] = static_cast<std::int64_t>(all[k]);
    }
    timings.set("approximate_inverse", tInverse);
    auto& ji = js.object("approximate_inverse");
    ji.set("iterations", static_cast<long long>(hs.iterations.size()))
        .set("residual_estimate", hs.final_residual)
        .set("returned_iteration", static_cast<long long>(hs.returned_iteration))
        .set("diverged", hs.diverged)
        .set("stopped_for_time_to_solution", hs.stopped_for_time)
        .set("final_tolerance_rejected", hs.final_tolerance_rejected)
        .set("lambda_max", hs.lambda_max)
        .set("seconds", tInverse)
        .set("dense_bytes", static_cast<long long>(mem.dense_bytes))
        .set("low_rank_bytes", static_cast<long long>(mem.lowRankBytes()))
        .set("execution_space", inv->deviceMatrix() ? "Cuda" : "Host");
    if (inv->deviceMatrix()) ji.set("device", inv->deviceMatrix()->description());
    std::string res;
    for (const auto& it : hs.iterations) res += (res.empty() ? "" : " ") + fmt(it.residual, 3);
    ji.set("residual_per_iteration", res);
    table.row("approximate inverse", std::to_string(hs.iterations.size()) + " hyperpower iterations" +
                                         (hs.stopped_for_time ? " (stopped for time to solution)" : "") +
                                         ", ||(-A + sigma I) X - I||_2 ~ " +
                                         fmt(hs.final_residual, 3) + ", " + fmt(tInverse, 4) + " s, " +
                                         fmt(mem.totalBytes() / 1e6, 4) + " MB (dense " + fmt(mem.dense_bytes / 1e6, 4) +
                                         ", low rank " + fmt(mem.lowRankBytes() / 1e6, 4) + ")" +
                                         (inv->deviceMatrix() ? ", applied on " + inv->deviceMatrix()->description()
                                                              : std::string()));
  }
  if (sys.preconditionerSourceSeconds > 0)
    table.row("preconditioner's H2 operator", "built for the preconditioner (Operator/H2), " +
                                                  fmt(sys.preconditionerSourceSeconds, 4) + " s");
  auto B = Teuchos::rcp(new MV(rowMap, 1));
  B->update(-1.0, q, 0.0);
  auto X = Teuchos::rcp(new MV(rowMap, 1));
  X->putScalar(0.0);
  // The steady solve amplifies operator errors by up to cond(A) (~1e6 here, set by the
  // grid-scale modes): an H2 error of 1e-7 already moves u(0) by percents.
  if (op.sampledRelativeError > 1e-9) {
    std::ostringstream w;
    w << "frach2: warning: the operator's relative error " << std::setprecision(2) << op.sampledRelativeError
      << " is large for a steady solve (cond(A) ~ 1e6 amplifies it; expect u to be off by up to "
         "percents); leave Operator/H2/Chebyshev points per dimension and Compression tolerance at their "
         "steady defaults (14, 1e-10) or use the Dense operator";
    if (root) progressOut << w.str() << std::endl;
    js.set("warning", w.str().substr(16));
  }
  const auto tBelos = Clock::now();
  const SolveResult sr =
      collectively(*comm, "solve", [&] { return solveWithBelos(negA, prec, B, X, solver, c.sublist("Belos")); });
  const double tSolve = secondsSince(t0);
  timings.set("krylov_solve", secondsSince(tBelos));
  // The true residual ||A U - q|| / ||q||, not Belos' estimate.
  MV r(rowMap, 1);
  A.apply(*X, r);
  r.update(-1.0, q, 1.0);
  Teuchos::Array<double> nr(1), nq(1);
  r.norm2(nr());
  q.norm2(nq());
  const double rel = nr[0] / nq[0];
  const double u0 = valueAt(*X, origin);
  timings.set("solve", tSolve);
  js.set("solver", solver).set("preconditioner", pcName)
      .set("converged", sr.converged).set("iterations", sr.iterations)
      .set("final_relative_residual", rel).set("u_origin", u0);
  table.row("solver", "Belos " + solver + ", preconditioner " + pcName);
  table.row("iterations", std::to_string(sr.iterations) + (sr.converged ? " (converged)" : " (NOT converged)"));
  table.row("||A U - q|| / ||q||", fmt(rel, 4));
  table.row("solve", fmt(tSolve, 4) + " s");
  table.row("u(0)", fmt(u0, 15));
  writeFieldFiles(p, disc, *X, "FracH2 Case 2 steady u", root, table);
  if (!sr.converged)
    throw std::runtime_error("Belos " + solver + " did not converge in " + std::to_string(sr.iterations) +
                             " iterations (relative residual " + fmt(rel, 3) +
                             "); raise Case 2 steady/Belos/Maximum Iterations or use a preconditioner");
}

/// Operator check: A x against exact sums on sampled rows.
void runOperatorCheck(const ProblemContext& ctx) {
  const Teuchos::ParameterList& p = ctx.p;
  const Teuchos::RCP<const Teuchos::Comm<int>>& comm = ctx.comm;
  const Discretization& disc = ctx.disc;
  const GlobalOrdinal N = ctx.N;
  const Teuchos::RCP<const map_type>& rowMap = ctx.rowMap;
  const operator_type& A = ctx.A;
  Table& table = ctx.table;
  JsonObject& js = ctx.js;
  JsonObject& timings = ctx.timings;
  Clock::time_point& t0 = ctx.t0;
  const auto& c = p.sublist("Operator check");
  const double fraction = c.get<double>("Sample fraction");
  const int seed = c.get<int>("Random seed");
  MV x(rowMap, 1), y(rowMap, 1);
  fillLocal(x, [&](GlobalOrdinal g) {
    std::mt19937_64 r(static_cast<std::uint64_t>(seed) * 1000003ULL + static_cast<std::uint64_t>(g));
    return std::uniform_real_distribution<double>(-1, 1)(r);
  });
  A.apply(x, y);
  const auto xAll = [&] {
    // Every rank needs all of x for its exact rows.
    std::vector<double> v(static_cast<std::size_t>(N));
    for (GlobalOrdinal g = 0; g < N; ++g) {
      std::mt19937_64 r(static_cast<std::uint64_t>(seed) * 1000003ULL + static_cast<std::uint64_t>(g));
      v[g] = std::uniform_real_distribution<double>(-1, 1)(r);
    }
    return v;
  }();
  const DDKernel<> kernel(disc.dim, disc.alpha, disc.s);
  const GlobalOrdinal stride = std::max<GlobalOrdinal>(1, static_cast<GlobalOrdinal>(std::llround(1.0 / fraction)));
  double errLocal = 0, refLocal = 0;
  long long sampledLocal = 0;
  {
    auto yv = y.getLocalViewHost(Tpetra::Access::ReadOnly);
    for (std::size_t i = 0; i < rowMap->getNodeNumElements(); ++i) {
      const auto g = rowMap->getGlobalElement(static_cast<LocalOrdinal>(i));
      if (g % stride != 0) continue;
      double exact = 0;
      for (GlobalOrdinal j = 0; j < N; ++j)
        exact += kernel(point(disc, g), point(disc, j)) * disc.particles.volumes[j] * xAll[j];
      errLocal += (yv(i, 0) - exact) * (yv(i, 0) - exact);
      refLocal += exact * exact;
      ++sampledLocal;
    }
  }
  double err = 0, ref = 0;
  long long sampled = 0;
  Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, errLocal, Teuchos::outArg(err));
  Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, refLocal, Teuchos::outArg(ref));
  Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, sampledLocal, Teuchos::outArg(sampled));
  const double rel = std::sqrt(err / ref);
  timings.set("check", secondsSince(t0));
  js.set("sampled_rows", sampled).set("relative_error", rel);
  table.row("sampled rows", std::to_string(sampled));
  table.row("relative error", fmt(rel, 4));
}

}  // namespace

RunOutput runProblem(const Teuchos::ParameterList& p, const Teuchos::RCP<const Teuchos::Comm<int>>& comm,
                     std::ostream& progressOut) {
  const auto tStart = Clock::now();
  const bool root = comm->getRank() == 0;
  const std::string problem = p.get<std::string>("Problem");
  RunOutput result;
  JsonObject& js = result.summary;
  Table table;
  JsonObject& timings = js.object("timings");

  // --- particles ---------------------------------------------------------------
  auto t0 = Clock::now();
  // (every rank reads a particle file: the outcome is agreed on, see FracH2_Collective.hpp)
  const Discretization disc = collectively(*comm, "particles", [&] { return makeDiscretization(p); });
  const auto N = static_cast<GlobalOrdinal>(disc.particles.size());
  const double tParticles = secondsSince(t0);
  timings.set("particles", tParticles);

  js.set("problem", problem).set("dimension", disc.dim).set("N", static_cast<long long>(N))
      .set("alpha", disc.alpha).set("operator", p.sublist("Operator").get<std::string>("Type"))
      .set("particles", disc.particles.description).set("h", disc.h).set("smoothing_length", disc.s)
      .set("domain_half_width", disc.domainHalfWidth).set("mpi_ranks", comm->getSize());
  table.row("problem", problem);
  table.row("particles", disc.particles.description);
  table.row("N", std::to_string(N));
  table.row("alpha", fmt(disc.alpha));
  table.row("h, s", fmt(disc.h) + ", " + fmt(disc.s));
  table.row("MPI ranks", std::to_string(comm->getSize()));

  // --- operator ----------------------------------------------------------------
  // The rows of each rank: on several ranks whole subtrees of the H2 operator's cluster tree
  // (makeTreeMap: the distributed operator then needs no Import/Export per apply, and Block
  // Jacobi's leaves lie within one rank, so its apply needs no communication); one rank: 0 .. N-1.
  Teuchos::RCP<const map_type> rowMap = Teuchos::rcp(new map_type(N, 0, comm));
  if (comm->getSize() > 1) {
    ClusterTreeParams tp;
    tp.leaf_size = p.sublist("Operator").sublist("H2").get<int>("Leaf size");
    const ClusterTree tree(disc.particles.coords.data(), N, disc.dim, tp);
    if (tree.numLeaves() >= comm->getSize())  // (else the contiguous map; an H2 operator refuses)
      rowMap = makeTreeMap<LocalOrdinal, GlobalOrdinal, Node>(tree, comm);
  }
  // The transient accuracy rule (Operator/Transient accuracy): eps = min(1e-6, c / (rho(A) T)).
  Teuchos::ParameterList pOperator = p;
  if ((problem == "Case 1 transient" || problem == "Case 2 transient") &&
      p.sublist("Operator").get<std::string>("Type") == "H2" &&
      p.sublist("Operator").get<double>("Transient accuracy") > 0) {
    const double c = p.sublist("Operator").get<double>("Transient accuracy");
    const double T = problem == "Case 1 transient"
                         ? p.sublist("Case 1").get<double>("Final time") - p.sublist("Case 1").get<double>("Initial time")
                         : p.sublist("Case 2 transient").get<double>("Final time");
    const double rhoBound = uniformGridRadius(disc.alpha, disc.s);
    const double eps = std::min(kTransientToleranceCap, c / (rhoBound * T));
    pOperator.sublist("Operator").sublist("H2").set("Compression tolerance", eps);
    js.set("operator_tolerance", eps).set("operator_tolerance_rho_bound", rhoBound);
    table.row("operator accuracy", "eps = min(1e-6, " + fmt(c, 3) + " / (rho(A) T)) = " + fmt(eps, 3) +
                                       " (rho(A) <= " + fmt(rhoBound, 4) + ", T = " + fmt(T, 4) +
                                       "; Operator/Transient accuracy)");
  }
  t0 = Clock::now();
  const OperatorBundle op = makeOperator(pOperator, disc.particles, disc.dim, disc.alpha, disc.s, rowMap);
  const double tOperator = secondsSince(t0);
  timings.set("operator_construction", tOperator);
  if (problem == "Case 2 steady" && p.sublist("Operator").get<std::string>("Type") == "H2") {
    // The accuracy of u that this operator supports (README "Accuracy"): the steady solve
    // amplifies the operator's relative error by ~1e5 (5e5: the upper end of the range measured,
    // ARCHITECTURE.md §9).
    const double supported = std::max(5e5 * op.sampledRelativeError, 1e-6);
    table.row("accuracy of u", "~" + fmt(supported, 2) + " relative (operator error " + fmt(op.sampledRelativeError, 2) +
                                   " x 5e5, the steady solve's amplification)");
    js.set("supported_relative_accuracy_of_u", supported);
  }
  js.set("memory_bytes", static_cast<long long>(op.memoryBytes));
  op.describe(js.object("operator_details"));
  table.row("operator", op.name);
  table.row("operator memory", fmt(op.memoryBytes / 1e6, 4) + " MB" + op.memoryDetail);
  table.row("operator construction", fmt(tOperator, 4) + " s");
  if (op.sampledRelativeError > 0) table.row("operator error (64 rows)", fmt(op.sampledRelativeError, 3));
  if (!op.mNote.empty()) {
    table.row("automatic m", op.mNote);
    js.set("automatic_m", op.mNote);
  }
  const operator_type& A = *op.A;
  const std::int64_t origin = nearestToOrigin(disc);

  t0 = Clock::now();
  const ProblemContext ctx{p, comm, progressOut, root, problem, disc, N, rowMap, op, A, origin, table, js, timings, t0};
  if (problem == "Case 1 transient")
    runCase1Transient(ctx);
  else if (problem == "Case 2 transient")
    runCase2Transient(ctx);
  else if (problem == "Case 2 steady")
    runCase2Steady(ctx);
  else if (problem == "Operator check")
    runOperatorCheck(ctx);
  const double total = secondsSince(tStart);
  timings.set("total", total);
  table.row("total time", fmt(total, 4) + " s");
  result.table = table.str();
  return result;
}

}  // namespace app
}  // namespace frach2
