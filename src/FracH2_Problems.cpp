// The problems of the frach2 application.  This translation unit (with the adapters'
// own) is where Tpetra's headers are compiled; keep the rest of src/ free of them.
#include "FracH2_Problems.hpp"

#include "FracH2_Discretization.hpp"
#include "FracH2_TimeIntegration.hpp"

#include "FracH2_ApproximateInverse_decl.hpp"
#include "FracH2_BelosSolve.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_H2Matrix.hpp"
#include "FracH2_Hyperpower.hpp"
#include "FracH2_FractionalSystem.hpp"
#include "FracH2_HeatMap.hpp"
#include "FracH2_Collective.hpp"
#include "FracH2_ShiftedOperator_decl.hpp"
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
  double operatorSeconds = 0;  ///< the operator's construction (Automatic's skeleton factorization model)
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
  auto negA = Teuchos::rcp(new ShiftedOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(op.A, -1.0));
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
  sys.operatorSeconds = ctx.operatorSeconds;
  Teuchos::ParameterList lp;
  {
    Teuchos::ParameterList h2List(p.sublist("Operator").sublist("H2"));
    h2List.remove("Block structure PNG", false);  // (frach2's own output)
    lp.set("H2", h2List);
    lp.set("Automatic m", p.sublist("Operator").get<bool>("Automatic m"));
    lp.set("Preconditioner", requested);
    lp.set("Number of solves", nSolves);
    lp.set("Consider skeleton factorization", c.get<bool>("Consider skeleton factorization"));
    lp.set("Convergence tolerance", cgTol);
    lp.set("Block size", c.get<int>("Block size"));
    lp.set("Circulant type", c.get<std::string>("Circulant type"));
    lp.set("Circulant size", c.get<std::string>("Circulant size"));
    lp.set("Near field drop tolerance", c.get<double>("Near field drop tolerance"));
    lp.set("Near field diagonal shift", c.get<double>("Near field diagonal shift"));
    lp.set("Ifpack2 type", c.get<std::string>("Ifpack2 type"));
    lp.set("Approximate inverse", c.sublist("Approximate inverse"));
    lp.set("Hierarchical factorization", c.sublist("Hierarchical factorization"));
    lp.set("Skeleton factorization", c.sublist("Skeleton factorization"));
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
        .set("block_jacobi_probe_iterations", static_cast<long long>(choice.bj_probe_iterations))
        .set("block_jacobi_probe_stopped", choice.bj_probe_stopped)
        .set("inverse_predicted_seconds", choice.inverseTotal())
        .set("inverse_predicted_construction_seconds", choice.inverse_construction_seconds)
        .set("inverse_predicted_iterations", static_cast<long long>(choice.inverse_iterations))
        .set("inverse_predicted_hyperpower_iterations", static_cast<long long>(choice.hyperpower_iterations))
        .set("inverse_predicted_columns_per_iteration", static_cast<long long>(choice.columns_per_iteration))
        .set("inverse_predicted_residual", choice.inverse_residual)
        .set("dense_sampling_columns", static_cast<long long>(choice.dense_columns))
        .set("coupling_levels", static_cast<long long>(choice.coupling_levels))
        .set("column_seconds", choice.column_seconds)
        .set("column_seconds_measured", choice.column_seconds_measured)
        .set("break_even_solves", std::isfinite(choice.break_even_solves) ? choice.break_even_solves : -1.0)
        .set("circulant_considered", choice.circulant_considered);
    if (choice.circulant_considered)
      jc.set("circulant_predicted_seconds", choice.circulantTotal())
          .set("circulant_predicted_iterations", static_cast<long long>(choice.circulant_iterations))
          .set("circulant_iteration_seconds", choice.circulant_iteration_seconds)
          .set("circulant_condition_estimate", choice.circulant_condition_estimate)
          .set("circulant_probe_iterations", static_cast<long long>(choice.circulant_probe_iterations))
          .set("circulant_probe_stopped", choice.circulant_probe_stopped);
    else
      jc.set("circulant_note", choice.circulant_note);
    jc.set("skeleton_considered", choice.skeleton_considered);
    if (choice.skeleton_considered)
      jc.set("skeleton_predicted_seconds", choice.skeletonTotal())
          .set("skeleton_predicted_construction_seconds", choice.skeleton_construction_seconds)
          .set("skeleton_predicted_iterations", static_cast<long long>(choice.skeleton_iterations))
          .set("skeleton_predicted_iteration_seconds", choice.skeleton_iteration_seconds);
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
        .set("execution_space", inv->deviceMatrix() ? "Cuda" : "Host")
        .set("built", inv->builtDistributed() ? "distributed" : comm->getSize() > 1 ? "whole on every rank" : "one rank")
        .set("split_level", inv->splitLevel())
        .set("split_imbalance", inv->splitImbalance());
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
                                                              : std::string()) +
                                         (inv->builtDistributed()
                                              ? ", built distributed over " + std::to_string(comm->getSize()) +
                                                    " ranks (parts split at level " +
                                                    std::to_string(inv->splitLevel()) + ", the largest " +
                                                    fmt(inv->splitImbalance(), 3) + "x the mean)"
                                              : comm->getSize() > 1
                                                    ? ", built whole on every rank (the tree's top coupling level has "
                                                      "fewer clusters than " +
                                                          std::to_string(comm->getSize()) + " ranks)"
                                                    : std::string()));
  }
  if (pcName == "Hierarchical factorization") {
    const auto& F = *sys.hierarchicalFactorization;
    const auto& fs = F.stats();
    int rmax = 0;
    std::string ranks;
    for (std::size_t l = 0; l < fs.max_rank_per_level.size(); ++l) {
      rmax = std::max(rmax, fs.max_rank_per_level[l]);
      ranks += (l ? " " : "") + std::to_string(fs.max_rank_per_level[l]);
    }
    timings.set("hierarchical_factorization", fs.seconds_total);
    js.object("hierarchical_factorization")
        .set("seconds", fs.seconds_total)
        .set("setup_seconds", sys.preconditionerSeconds)
        .set("bytes", static_cast<long long>(fs.bytes))
        .set("max_rank", static_cast<long long>(rmax))
        .set("max_rank_per_level", ranks)
        .set("product_columns", static_cast<long long>(fs.product_columns))
        .set("capped_blocks", static_cast<long long>(fs.capped_nodes))
        .set("capped_values", static_cast<long long>(fs.clamped_values));
    table.row("hierarchical factorization", "max rank per level " + ranks + ", " +
                                                std::to_string(fs.product_columns) + " product columns, " +
                                                fmt(fs.seconds_total, 4) + " s (products " + fmt(fs.seconds_products, 3) +
                                                " s, solves " + fmt(fs.seconds_solves, 3) + " s, bases " +
                                                fmt(fs.seconds_algebra, 3) + " s; setup with the operator's recompression " +
                                                fmt(sys.preconditionerSeconds, 4) + " s), " + fmt(fs.bytes / 1e6, 4) +
                                                " MB");
  }
  if (pcName == "Skeleton factorization") {
    const auto& fs = sys.skeletonFactorization->stats();
    int smax = 0;
    std::string skel;
    for (std::size_t l = 0; l < fs.max_skeleton_per_level.size(); ++l) {
      smax = std::max(smax, fs.max_skeleton_per_level[l]);
      skel += (l ? " " : "") + std::to_string(fs.max_skeleton_per_level[l]);
    }
    timings.set("skeleton_factorization", fs.seconds_total);
    js.object("skeleton_factorization")
        .set("seconds", fs.seconds_total)
        .set("setup_seconds", sys.preconditionerSeconds)
        .set("bytes", static_cast<long long>(fs.bytes))
        .set("max_skeleton", static_cast<long long>(smax))
        .set("max_skeleton_per_level", skel)
        .set("root_unknowns", static_cast<long long>(fs.root_unknowns))
        .set("fill_blocks", static_cast<long long>(fs.fill_blocks))
        .set("repaired_pivots", static_cast<long long>(fs.repaired_pivots));
    table.row("skeleton factorization", "largest skeleton per level " + skel + ", root " +
                                            std::to_string(fs.root_unknowns) + " unknowns, " + fmt(fs.seconds_total, 4) +
                                            " s (weights " + fmt(fs.seconds_weights, 3) + " s, skeletons " +
                                            fmt(fs.seconds_skeletons, 3) + " s, elimination " +
                                            fmt(fs.seconds_elimination, 3) + " s, assembly " +
                                            fmt(fs.seconds_assembly, 3) + " s; setup with the operator's recompression " +
                                            fmt(sys.preconditionerSeconds, 4) + " s), " + fmt(fs.bytes / 1e6, 4) +
                                            " MB" +
                                            (fs.repaired_pivots ? ", " + std::to_string(fs.repaired_pivots) +
                                                                      " pivot block(s) made positive definite"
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
  const ProblemContext ctx{p, comm, progressOut, root, problem, disc, N, rowMap, op, A, origin, table, js, timings, t0,
                           tOperator};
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
