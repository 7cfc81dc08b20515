#include "FracH2_AppParameters.hpp"

#include "FracH2_ApproximateInverse_decl.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_BelosSolve.hpp"
#include "FracH2_FractionalSystem.hpp"
#include "FracH2_TpetraTypes.hpp"

#include <Teuchos_StandardParameterEntryValidators.hpp>

#include <Teuchos_FileInputSource.hpp>
#include <Teuchos_XMLObject.hpp>
#include <Teuchos_XMLParameterListReader.hpp>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

namespace frach2 {
namespace app {
namespace {

std::vector<ParamSpec> makeSpecs() {
  using T = ParamType;
  std::vector<ParamSpec> s;
  auto add = [&](std::string path, T type, std::string def, std::string doc) -> ParamSpec& {
    s.push_back(ParamSpec{std::move(path), type, std::move(def), std::move(doc)});
    return s.back();
  };
  auto range = [](ParamSpec& p, double lo, bool loOpen, double hi, bool hiOpen) {
    p.lo = lo; p.loOpen = loOpen; p.hi = hi; p.hiOpen = hiOpen;
  };
  // A library class's own parameter list (one meaning, one place): names, types, defaults,
  // docs, ranges and choices of its validators, under prefix.
  auto addLibraryList = [&](const std::string& prefix, const Teuchos::ParameterList& valid) {
    for (auto it = valid.begin(); it != valid.end(); ++it) {
      const std::string& name = valid.name(it);
      const auto& e = valid.entry(it);
      const std::string path = prefix + name;
      std::ostringstream def;
      def << std::setprecision(17);
      ParamSpec* ps = nullptr;
      if (e.isType<int>()) {
        def << Teuchos::getValue<int>(e);
        ps = &add(path, T::Int, def.str(), e.docString());
        if (auto v = Teuchos::rcp_dynamic_cast<const Teuchos::EnhancedNumberValidator<int>>(e.validator()))
          range(*ps, v->getMin(), false, v->getMax(), false);
      } else if (e.isType<double>()) {
        // the shortest text that reads back as the same double (0.8, not 0.80000000000000004)
        const double v = Teuchos::getValue<double>(e);
        for (int digits = 6; digits <= 17; ++digits) {
          std::ostringstream t;
          t << std::setprecision(digits) << v;
          if (std::stod(t.str()) == v || digits == 17) {
            def.str(t.str());
            break;
          }
        }
        ps = &add(path, T::Double, def.str(), e.docString());
        if (auto v = Teuchos::rcp_dynamic_cast<const Teuchos::EnhancedNumberValidator<double>>(e.validator()))
          range(*ps, v->getMin(), false, v->getMax(), false);
      } else if (e.isType<bool>()) {
        ps = &add(path, T::Bool, Teuchos::getValue<bool>(e) ? "true" : "false", e.docString());
      } else if (e.isType<std::string>()) {
        ps = &add(path, T::String, Teuchos::getValue<std::string>(e), e.docString());
        if (auto v = Teuchos::rcp_dynamic_cast<const Teuchos::StringValidator>(e.validator()))
          ps->choices.assign(v->validStringValues()->begin(), v->validStringValues()->end());
      } else {
        throw std::logic_error("parameter table: \"" + path + "\" has a type the table does not know");
      }
    }
  };
  auto spec = [&](const std::string& path) -> ParamSpec& {
    for (auto& p : s)
      if (p.path == path) return p;
    throw std::logic_error("parameter table: no \"" + path + "\"");
  };
  add("Problem", T::String, "Case 2 steady",
      "Which problem to run: the paper's Case 1 (transient, fundamental-solution initial "
      "condition, L1 error (21)), Case 2 transient (explicit pseudo-transient to steady "
      "state), Case 2 steady (solve A U = q with Belos), or an operator accuracy check")
      .choices = {"Case 1 transient", "Case 2 transient", "Case 2 steady", "Operator check"};

  range(add("Discretization/Dimension", T::Int, "2", "Space dimension d of the particles"),
        1, false, 3, false);
  range(add("Discretization/Alpha", T::Double, "1.5",
            "Order alpha of the fractional Laplacian, 0 < alpha < 2"),
        0, true, 2, true);
  range(add("Discretization/Nx", T::Int, "81",
            "Grid points per dimension (grid and disk particle sets), >= 2"),
        2, false, 1e7, false);
  add("Discretization/Grid", T::String, "Nodal",
      "Grid kind: Nodal (points at x_i = -D + 2D i/(Nx-1), boundary points are unknowns) or "
      "Cell (Nx cell centres)")
      .choices = {"Nodal", "Cell"};
  add("Discretization/Particles", T::String, "Grid",
      "Particle set: Grid (uniform on [-D, D]^d), Disk (grid points inside |x| <= D, d = 2) "
      "or File (read 'Particle file')")
      .choices = {"Grid", "Disk", "File"};
  add("Discretization/Particle file", T::String, "",
      "CSV file of particles, lines x,y[,z][,volume] (Particles = File)");
  {
    auto& p = add("Discretization/Domain half-width", T::Double, "0",
                  "Half-width D of the domain [-D, D]^d; 0 = automatic: Case 1 uses "
                  "D = 4 tf^(1/alpha) R_alpha (20), Case 2 uses 4, Operator check 1");
    range(p, 0, false, 1e300, false);
    p.defaultDoc = "0 (automatic)";
  }
  range(add("Discretization/Smoothing ratio", T::Double, "2",
            "Smoothing length s = ratio * h (the paper uses s = 2h)"),
        0, true, 1e300, false);
  {
    auto& p = add("Discretization/Particle volume", T::Double, "0",
                  "Volume of each particle read from a file without a volume column "
                  "(0 = the file must have one)");
    range(p, 0, false, 1e300, false);
  }

  add("Operator/Type", T::String, "Dense",
      "The operator A: Dense (exact N x N reference, small N), H2 (hierarchical) or FFT (exact, "
      "Discretization/Particles = Grid only: on a uniform grid A is block Toeplitz, applied by FFT in "
      "O(N log N) time and O(N) memory; every rank holds the whole spectrum)")
      .choices = {"Dense", "H2", "FFT"};
  // Operator/H2: the library's list (H2Operator::getValidParameters), with the open range
  // ends its validators cannot express and the steady solve's accuracy rule.
  addLibraryList("Operator/H2/", *H2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters());
  range(spec("Operator/H2/Eta"), 0, true, 1e300, false);
  spec("Operator/H2/Chebyshev points per dimension").doc +=
      "; Case 2 steady: 14 unless given (the steady solve amplifies operator errors ~1e5, see README 'Accuracy')";
  {
    auto& p = spec("Operator/H2/Compression tolerance");
    range(p, 0, false, 1, true);
    p.doc += "; the interpolation is never held uncompressed. Case 2 steady: 1e-10 unless given; "
             "transient problems: chosen by Operator/Transient accuracy unless given";
    p.defaultDoc = "0 (no compression; see the rules)";
  }
  add("Operator/Automatic m", T::Bool, "true",
      "With a Compression tolerance eps: when the operator's error measured on 64 rows against "
      "direct kernel sums exceeds 0.8 eps, rebuild it with Chebyshev points per dimension m + 2, "
      "at most twice (irregular clouds can need more than m = 10 for 1e-6); for eps >= 1e-9 (the steady "
      "rule's 1e-10 keeps m = 14); false: keep m and warn");
  range(add("Operator/Transient accuracy", T::Double, "3e-05",
            "Transient problems (Case 1, Case 2 transient) with the H2 operator and no Operator/H2/"
            "Compression tolerance given: compress to eps = min(1e-6, this / (rho(A) T)), rho(A) the "
            "Fourier-symbol bound of the spectral radius, T the integrated time. Why: the operator's "
            "error moves u, and with it Case 1's L1 error, in proportion to eps rho(A) T; the default "
            "holds that L1 error within 1 % of the exact discrete solution's at alpha 1.1 .. 1.9, Nx <= "
            "1,281 (benchmarks/paper/case1-default-accuracy.md); 0: off (the interpolation uncompressed)"),
        0, false, 1, true);
  add("Operator/H2/Block structure PNG", T::String, "",
      "Write the block structure (dense and low-rank blocks per level, like the paper's Fig. 4) "
      "to this PNG file; empty: none");

  range(add("Case 1/Initial time", T::Double, "0.5", "Initial time t0 of Case 1"), 0, true, 1e300, false);
  range(add("Case 1/Final time", T::Double, "1.5", "Final time tf of Case 1"), 0, true, 1e300, false);
  add("Case 1/Integrator", T::String, "RK4",
      "Time integrator: RK4, Explicit Euler, or RKC (second-order Runge-Kutta-Chebyshev, "
      "s stages of one product each, s the fewest stable for the step: the step is "
      "set by accuracy, not by rho(A) ~ h^-alpha; fewer products where rho(A) dt is large, "
      "e.g. alpha = 1.9 on fine grids)")
      .choices = {"RK4", "Explicit Euler", "RKC"};
  {
    auto& p = add("Case 1/Time step", T::Double, "0",
                  "Time step; when not given: the largest dt <= min(0.01, 0.9 x the "
                  "stability limit) that divides tf - t0 into whole steps (RKC: the largest "
                  "dt <= 0.005 that does, with enough stages). A given dt above "
                  "the stability limit is an error (RK4, Explicit Euler)");
    range(p, 0, true, 1e300, false);
    p.defaultDoc = "automatic";
    p.setByDefault = false;
  }
  range(add("Case 1/Error box half-width", T::Double, "5",
            "The L1 error (21) is taken over [-a, a]^d"),
        0, true, 1e300, false);

  range(add("Case 2 transient/Final time", T::Double, "64", "Pseudo-transient final time"),
        0, true, 1e300, false);
  range(add("Case 2 transient/Time step", T::Double, "0.0025",
            "Explicit Euler time step (the paper: 2.5e-3); above the stability limit "
            "2/rho(A) is an error"),
        0, true, 1e300, false);
  range(add("Case 2 transient/History interval", T::Int, "100",
            "Record the relative change (25) at the origin every this many steps"),
        1, false, 1e12, false);
  add("Case 2 transient/History file", T::String, "frach2-history.csv",
      "CSV file of the history (step, t, u_origin, delta_u); empty: none");

  add("Case 2 steady/Solver", T::String, "CG",
      "Belos solver (Belos::SolverFactory name) for -A U = -q");
  add("Case 2 steady/Preconditioner", T::String, "Automatic",
      "Preconditioner: Automatic (Block Jacobi, the circulant on a full grid, the skeleton factorization or the "
      "approximate inverse, whichever is predicted "
      "to reach the answers of 'Number of solves' CG solves sooner, from a probe of a few CG "
      "iterations and timed applies; the summary's 'preconditioner choice' row says which and "
      "why; CG only), None, Diagonal (point Jacobi), Block Jacobi (exact inverses of the "
      "diagonal blocks of the k-d tree's leaf clusters of 'Block size' points) or Approximate "
      "inverse (the paper's hyperpower H2 inverse of -A + sigma I, sublist 'Approximate inverse'; "
      "with Operator/Type = Dense it is built from an H2 matrix of the same kernel with the "
      "Operator/H2 parameters), Hierarchical factorization (-A + sigma I ~ L L^T on the cluster tree, "
      "built from O(rank) products per level: far cheaper to build than the approximate inverse, sublist "
      "'Hierarchical factorization'; benchmarks/inverse.md), Skeleton factorization (-A + sigma I ~ F F^T by "
      "strong recursive skeletonization on the H2 matrix's own trees: no products, a few CG iterations; "
      "ahead of Block Jacobi for one solve at Nx = 161 and at 513 except alpha = 1.1, sublist 'Skeleton factorization'), Ifpack2 (Ifpack2's 'Ifpack2 type' on -A's near field as a Tpetra::CrsMatrix, "
      "sublist 'Ifpack2'), MueLu (algebraic multigrid on the near field, sublist 'MueLu') or Circulant "
      "(Strang's or T. Chan's circulant of -A applied by FFT, 'Circulant type' and 'Circulant size': "
      "Discretization/Particles = Grid only, a uniform grid of equal volumes; with any Operator/Type; "
      "fewer CG iterations than Block Jacobi: benchmarks/circulant.md)")
      .choices = {"Automatic", "None", "Diagonal", "Block Jacobi", "Approximate inverse", "Hierarchical factorization",
                  "Skeleton factorization", "Ifpack2", "MueLu", "Circulant"};
  range(add("Case 2 steady/Number of solves", T::Int, "1",
            "Preconditioner = Automatic: the number of solves with this matrix the choice is made "
            "for (the approximate inverse's construction pays off over many right-hand sides)"),
        1, false, 1e9, false);
  add("Case 2 steady/Consider skeleton factorization", T::Bool, "true",
      "Preconditioner = Automatic: the skeleton factorization is one of the candidates (predicted from "
      "measured ratios, built only where chosen)");
  // The approximate inverse's parameters: the library's own list (one meaning, one place).
  addLibraryList("Case 2 steady/Approximate inverse/",
                 *ApproximateInverse<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters());
  addLibraryList("Case 2 steady/Hierarchical factorization/",
                 *HierarchicalFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters());
  addLibraryList("Case 2 steady/Skeleton factorization/",
                 *SkeletonFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters());
  range(add("Case 2 steady/Block size", T::Int, "256",
            "Block Jacobi: maximum points per block (leaf size of the k-d tree that defines the blocks)"),
        1, false, 100000, false);
  // The near-field preconditioners: the library's parameters (one meaning, one place).
  {
    const auto lib = getValidFractionalSystemParameters();
    for (const char* name : {"Near field drop tolerance", "Near field diagonal shift", "Ifpack2 type",
                             "Circulant type", "Circulant size"}) {
      Teuchos::ParameterList one;
      one.setEntry(name, lib->getEntry(name));
      addLibraryList("Case 2 steady/", one);
    }
  }
  // The Belos sublist: validated against the chosen solver's own valid parameters.
  range(add("Case 2 steady/Belos/Convergence Tolerance", T::Double, "1e-10",
            "Belos: relative residual tolerance"),
        0, true, 1, true);
  range(add("Case 2 steady/Belos/Maximum Iterations", T::Int, "20000", "Belos: iteration limit"),
        1, false, 1e9, false);

  range(add("Operator check/Sample fraction", T::Double, "0.05",
            "Fraction of rows on which A x is compared with the exact dense product"),
        0, true, 1, false);
  range(add("Operator check/Random seed", T::Int, "1", "Seed of the random x"), 0, false, 2147483647, false);

  add("Output/Summary file", T::String, "", "JSON summary file (also --summary); empty: none");
  add("Output/Profile file", T::String, "frach2-profile.csv",
      "CSV profile of the solution along y = 0 (x,u; Case 1 adds the analytic solution as \"exact\"); empty: none");
  add("Output/VTK file", T::String, "frach2-field.vtk",
      "VTK (legacy, ParaView) file of the particle field; empty: none");
  add("Output/PNG file", T::String, "frach2-field.png",
      "PNG heat map of the solution field (viridis, minimum dark blue, maximum yellow, colour bar at the right; "
      "3D runs: the plane of particles nearest z = 0; 1D runs: none); empty: none");
  add("Output/Progress", T::Bool, "true", "Print progress lines during long time integrations");
  return s;
}

const ParamSpec* findSpec(const std::string& path) {
  for (const auto& p : parameterSpecs())
    if (p.path == path) return &p;
  return nullptr;
}

std::string typeName(ParamType t) {
  switch (t) {
    case ParamType::Int: return "int";
    case ParamType::Double: return "double";
    case ParamType::Bool: return "bool";
    default: return "string";
  }
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

// Strict number parsing: the whole text must be the number ("12abc" is an error).
bool parseInt(const std::string& text, int& out) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(t.c_str(), &end, 10);
  if (errno != 0 || *end != '\0' || v < -2147483647L - 1 || v > 2147483647L) return false;
  out = static_cast<int>(v);
  return true;
}
bool parseDouble(const std::string& text, double& out) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(t.c_str(), &end);
  if (errno == ERANGE || *end != '\0') return false;
  out = v;
  return true;
}
bool parseBool(const std::string& text, bool& out) {
  const std::string t = trim(text);
  if (t == "true" || t == "1") { out = true; return true; }
  if (t == "false" || t == "0") { out = false; return true; }
  return false;
}

void setTyped(Teuchos::ParameterList& list, const std::string& name, ParamType type,
              const std::string& text, const std::string& where) {
  switch (type) {
    case ParamType::Int: {
      int v;
      if (!parseInt(text, v))
        throw std::invalid_argument(where + ": \"" + text + "\" is not an int");
      list.set(name, v);
      break;
    }
    case ParamType::Double: {
      double v;
      if (!parseDouble(text, v))
        throw std::invalid_argument(where + ": \"" + text + "\" is not a double");
      list.set(name, v);
      break;
    }
    case ParamType::Bool: {
      bool v;
      if (!parseBool(text, v))
        throw std::invalid_argument(where + ": \"" + text + "\" is not a bool (true/false)");
      list.set(name, v);
      break;
    }
    case ParamType::String: list.set(name, text); break;
  }
}

Teuchos::ParameterList& sublistAt(Teuchos::ParameterList& root, const std::vector<std::string>& parts,
                                  std::size_t count) {
  Teuchos::ParameterList* l = &root;
  for (std::size_t i = 0; i < count; ++i) l = &l->sublist(parts[i]);
  return *l;
}

std::vector<std::string> splitPath(const std::string& path) {
  std::vector<std::string> parts;
  std::string cur;
  for (char c : path) {
    if (c == '/') { parts.push_back(cur); cur.clear(); }
    else cur += c;
  }
  parts.push_back(cur);
  return parts;
}

// Valid names directly below `prefix` ("" = top level), sublists with a trailing '/'.
std::vector<std::string> validNamesBelow(const std::string& prefix) {
  std::vector<std::string> names;
  std::set<std::string> seen;
  for (const auto& p : parameterSpecs()) {
    if (p.path.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string rest = p.path.substr(prefix.size());
    const auto slash = rest.find('/');
    const std::string name = slash == std::string::npos ? rest : rest.substr(0, slash) + "/";
    if (seen.insert(name).second) names.push_back(name);
  }
  return names;
}

std::string join(const std::vector<std::string>& v) {
  std::string out;
  for (std::size_t i = 0; i < v.size(); ++i) out += (i ? ", " : "") + ("\"" + v[i] + "\"");
  return out;
}

std::string belosSolverName(const Teuchos::ParameterList& user) {
  if (user.isSublist("Case 2 steady") && user.sublist("Case 2 steady").isType<std::string>("Solver"))
    return user.sublist("Case 2 steady").get<std::string>("Solver");
  return findSpec("Case 2 steady/Solver")->defaultValue;
}

void checkValue(const ParamSpec& spec, const Teuchos::ParameterEntry& e) {
  const std::string& where = spec.path;
  auto wrongType = [&](const std::string& got) {
    throw std::invalid_argument("parameter \"" + where + "\" has type " + got + ", expected " +
                                typeName(spec.type));
  };
  double v = 0;
  switch (spec.type) {
    case ParamType::Int:
      if (!e.isType<int>()) wrongType(e.getAny().typeName());
      v = e.getValue<int>(nullptr);
      break;
    case ParamType::Double:
      if (e.isType<int>()) wrongType("int (write it as a double, e.g. 2.0)");
      if (!e.isType<double>()) wrongType(e.getAny().typeName());
      v = e.getValue<double>(nullptr);
      if (!std::isfinite(v))
        throw std::invalid_argument("parameter \"" + where + "\" must be finite");
      break;
    case ParamType::Bool:
      if (!e.isType<bool>()) wrongType(e.getAny().typeName());
      return;
    case ParamType::String: {
      if (!e.isType<std::string>()) wrongType(e.getAny().typeName());
      const std::string s = e.getValue<std::string>(nullptr);
      if (!spec.choices.empty()) {
        bool ok = false;
        for (const auto& c : spec.choices) ok = ok || c == s;
        if (!ok)
          throw std::invalid_argument("parameter \"" + where + "\" = \"" + s +
                                      "\" is not one of " + join(spec.choices));
      }
      return;
    }
  }
  const bool belowLo = spec.loOpen ? !(v > spec.lo) : !(v >= spec.lo);
  const bool aboveHi = spec.hiOpen ? !(v < spec.hi) : !(v <= spec.hi);
  if (belowLo || aboveHi) {
    std::ostringstream msg;
    msg << "parameter \"" << where << "\" = " << v << " is out of range: expected ";
    const bool hasHi = spec.hi < 1e299;
    if (hasHi)
      msg << spec.lo << (spec.loOpen ? " < " : " <= ") << "value" << (spec.hiOpen ? " < " : " <= ")
          << spec.hi;
    else
      msg << "value" << (spec.loOpen ? " > " : " >= ") << spec.lo;
    throw std::invalid_argument(msg.str());
  }
}

void validateList(const Teuchos::ParameterList& list, const std::string& prefix,
                  const Teuchos::ParameterList& root) {
  for (auto it = list.begin(); it != list.end(); ++it) {
    const std::string& name = list.name(it);
    const auto& entry = list.entry(it);
    const std::string path = prefix + name;
    if (entry.isList()) {
      if (isPassThroughSublist(path)) continue;  // (Ifpack2 / MueLu validate it: checkPassThroughSublists)
      if (isBelosSublist(path)) {
        const auto& belos = Teuchos::getValue<Teuchos::ParameterList>(entry);
        validateBelosParameters(belosSolverName(root), belos);
        // FracH2's own range checks for the Belos parameters it documents.
        for (auto b = belos.begin(); b != belos.end(); ++b)
          if (const ParamSpec* spec = findSpec(path + "/" + belos.name(b))) checkValue(*spec, belos.entry(b));
        continue;
      }
      const auto below = validNamesBelow(path + "/");
      if (below.empty()) {
        throw std::invalid_argument("unknown parameter sublist \"" + path +
                                    "\"; valid names here: " + join(validNamesBelow(prefix)));
      }
      validateList(Teuchos::getValue<Teuchos::ParameterList>(entry), path + "/", root);
      continue;
    }
    const ParamSpec* spec = findSpec(path);
    if (!spec)
      throw std::invalid_argument("unknown parameter \"" + path + "\"; valid names " +
                                  (prefix.empty() ? std::string("at the top level")
                                                  : "in \"" + prefix.substr(0, prefix.size() - 1) + "\"") +
                                  ": " + join(validNamesBelow(prefix)));
    checkValue(*spec, entry);
  }
}

void checkXmlStrict(const Teuchos::XMLObject& obj, const std::string& file, const std::string& prefix) {
  std::set<std::string> names;
  for (int i = 0; i < obj.numChildren(); ++i) {
    const Teuchos::XMLObject& c = obj.getChild(i);
    if (c.getTag() != "Parameter" && c.getTag() != "ParameterList") continue;
    if (!c.hasAttribute("name"))
      throw std::invalid_argument(file + ": a <" + c.getTag() + "> element has no name attribute");
    const std::string name = c.getAttribute("name");
    if (!names.insert(name).second)
      throw std::invalid_argument(file + ": parameter \"" + prefix + name +
                                  "\" is given twice in the same list");
    if (c.getTag() == "ParameterList") {
      checkXmlStrict(c, file, prefix + name + "/");
      continue;
    }
    const std::string type = c.hasAttribute("type") ? c.getAttribute("type") : "";
    const std::string value = c.hasAttribute("value") ? c.getAttribute("value") : "";
    const std::string where = file + ": parameter \"" + prefix + name + "\"";
    int iv; double dv; bool bv;
    if (type == "int" && !parseInt(value, iv))
      throw std::invalid_argument(where + ": \"" + value + "\" is not an int");
    if (type == "double" && !parseDouble(value, dv))
      throw std::invalid_argument(where + ": \"" + value + "\" is not a double");
    if (type == "bool" && !parseBool(value, bv))
      throw std::invalid_argument(where + ": \"" + value + "\" is not a bool (true/false)");
  }
}

std::string firstLine(const std::string& s) {
  std::istringstream in(s);
  std::string line, out;
  while (std::getline(in, line)) {
    line = trim(line);
    if (!line.empty()) { out = line; break; }
  }
  return out;
}

}  // namespace

const std::vector<ParamSpec>& parameterSpecs() {
  static const std::vector<ParamSpec> specs = makeSpecs();
  return specs;
}

bool isBelosSublist(const std::string& path) { return path == "Case 2 steady/Belos"; }

bool isPassThroughSublist(const std::string& path) {
  return path == "Case 2 steady/Ifpack2" || path == "Case 2 steady/MueLu";
}

bool userGave(const Teuchos::ParameterList& user, const std::string& path) {
  const auto parts = splitPath(path);
  const Teuchos::ParameterList* l = &user;
  for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
    if (!l->isSublist(parts[i])) return false;
    l = &l->sublist(parts[i]);
  }
  return l->isParameter(parts.back());
}

Teuchos::RCP<Teuchos::ParameterList> defaultParameters() {
  auto list = Teuchos::rcp(new Teuchos::ParameterList("FracH2"));
  for (const auto& p : parameterSpecs()) {
    if (!p.setByDefault) continue;
    const auto parts = splitPath(p.path);
    setTyped(sublistAt(*list, parts, parts.size() - 1), parts.back(), p.type, p.defaultValue, p.path);
  }
  return list;
}

Teuchos::RCP<Teuchos::ParameterList> readParameterFile(const std::string& path) {
  {
    std::ifstream probe(path);
    if (!probe) throw std::invalid_argument(path + ": cannot open the XML parameter file");
  }
  Teuchos::XMLObject obj;
  try {
    Teuchos::FileInputSource src(path);
    obj = src.getObject();
  } catch (const std::exception& e) {
    throw std::invalid_argument(path + ": malformed XML: " + firstLine(e.what()));
  }
  if (obj.getTag() != "ParameterList")
    throw std::invalid_argument(path + ": expected a <ParameterList> root element, got <" +
                                obj.getTag() + ">");
  checkXmlStrict(obj, path, "");
  try {
    Teuchos::XMLParameterListReader reader;
    return Teuchos::rcp(new Teuchos::ParameterList(reader.toParameterList(obj)));
  } catch (const std::exception& e) {
    throw std::invalid_argument(path + ": invalid parameter list: " + firstLine(e.what()));
  }
}

void applySetOption(Teuchos::ParameterList& user, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw std::invalid_argument("--set \"" + assignment + "\": expected \"Sublist/Name=value\"");
  const std::string path = trim(assignment.substr(0, eq));
  const std::string value = assignment.substr(eq + 1);
  const auto parts = splitPath(path);
  const std::string where = "--set " + path;
  // Belos parameters: type from the chosen solver's valid list.
  const std::string belosPrefix = "Case 2 steady/Belos/";
  if (path.compare(0, belosPrefix.size(), belosPrefix) == 0) {
    const std::string name = path.substr(belosPrefix.size());
    auto valid = belosValidParameters(belosSolverName(user));
    if (!valid->isParameter(name)) {
      // Let validation produce the full message (with the valid names).
      Teuchos::ParameterList probe;
      probe.set(name, value);
      validateBelosParameters(belosSolverName(user), probe);
    }
    const auto& want = valid->getEntry(name);
    ParamType t = want.isType<int>() ? ParamType::Int
                  : want.isType<double>() ? ParamType::Double
                  : want.isType<bool>() ? ParamType::Bool : ParamType::String;
    setTyped(sublistAt(user, parts, parts.size() - 1), parts.back(), t, value, where);
    return;
  }
  for (const char* pass : {"Case 2 steady/Ifpack2/", "Case 2 steady/MueLu/"}) {
    const std::string prefix = pass;
    if (path.compare(0, prefix.size(), prefix) != 0 || parts.size() != 3) continue;
    // Ifpack2 / MueLu parameters: typed as the text reads (an int, a double, true/false, else a
    // string); they validate the list themselves.
    int iv;
    double dv;
    bool bv;
    const ParamType t = parseInt(value, iv) ? ParamType::Int
                        : parseDouble(value, dv) ? ParamType::Double
                        : parseBool(value, bv) ? ParamType::Bool : ParamType::String;
    setTyped(sublistAt(user, parts, parts.size() - 1), parts.back(), t, value, where);
    return;
  }
  const ParamSpec* spec = findSpec(path);
  if (!spec) {
    std::string prefix;
    for (std::size_t i = 0; i + 1 < parts.size(); ++i) prefix += parts[i] + "/";
    throw std::invalid_argument(where + ": unknown parameter; valid names " +
                                (prefix.empty() ? std::string("at the top level") : "in \"" + prefix + "\"") +
                                ": " + join(validNamesBelow(prefix)));
  }
  setTyped(sublistAt(user, parts, parts.size() - 1), parts.back(), spec->type, value, where);
}

Teuchos::RCP<Teuchos::ParameterList> validateAndFill(const Teuchos::ParameterList& user) {
  validateList(user, "", user);
  auto full = defaultParameters();
  full->setParameters(user);
  applySteadyAccuracyRule(user, *full);
  // A given compression tolerance wins over the transient rule (runProblem applies the rule,
  // which needs rho(A) and T; here only whether the user chose is known).
  if (userGave(user, "Operator/H2/Compression tolerance"))
    full->sublist("Operator").set("Transient accuracy", 0.0);
  // Ifpack2's and MueLu's own lists: checked by them now, before anything is built.
  if (full->get<std::string>("Problem") == "Case 2 steady") {
    const auto& c = full->sublist("Case 2 steady");
    const std::string pc = c.get<std::string>("Preconditioner");
    const auto lib = getValidFractionalSystemParameters();
    for (const char* sub : {"Ifpack2", "MueLu"}) {
      if (pc != sub) continue;
      const Teuchos::ParameterList& given =
          c.isSublist(sub) ? c.sublist(sub) : Teuchos::getValue<Teuchos::ParameterList>(lib->getEntry(sub));
      try {
        if (pc == "Ifpack2")
          validateIfpack2Parameters(c.get<std::string>("Ifpack2 type"), given);
        else
          validateMueLuParameters(given);
      } catch (const std::exception& e) {
        throw std::invalid_argument("Case 2 steady/" + pc + ": " + e.what());
      }
    }
  }
  return full;
}

bool applySteadyAccuracyRule(const Teuchos::ParameterList& user, Teuchos::ParameterList& full) {
  if (full.get<std::string>("Problem") != "Case 2 steady" ||
      full.sublist("Operator").get<std::string>("Type") != "H2")
    return false;
  bool changed = false;
  auto& h2 = full.sublist("Operator").sublist("H2");
  if (!userGave(user, "Operator/H2/Chebyshev points per dimension")) {
    h2.set("Chebyshev points per dimension", kSteadyChebyshevPoints);
    changed = true;
  }
  if (!userGave(user, "Operator/H2/Compression tolerance")) {
    h2.set("Compression tolerance", kSteadyCompressionTolerance);
    changed = true;
  }
  return changed;
}

std::string parameterHelp() {
  std::ostringstream out;
  out << "frach2 parameters (XML <ParameterList> or --set \"Sublist/Name=value\"):\n";
  std::string lastGroup = "-";
  for (const auto& p : parameterSpecs()) {
    const auto slash = p.path.rfind('/');
    const std::string group = slash == std::string::npos ? "" : p.path.substr(0, slash);
    if (group != lastGroup) {
      out << "\n[" << (group.empty() ? std::string("top level") : group) << "]\n";
      lastGroup = group;
    }
    out << "  " << p.path.substr(slash == std::string::npos ? 0 : slash + 1) << "  ("
        << typeName(p.type) << ", default "
        << (p.defaultDoc.empty() ? (p.type == ParamType::String ? "\"" + p.defaultValue + "\"" : p.defaultValue)
                                 : p.defaultDoc)
        << ")\n      " << p.doc;
    if (!p.choices.empty()) out << "\n      one of: " << join(p.choices);
    out << "\n";
  }
  out << "\n[Case 2 steady/Ifpack2]\n  Parameters of the Ifpack2 preconditioner 'Ifpack2 type' (Preconditioner = "
         "Ifpack2), given to it as they are and validated by Ifpack2 before the operator is built; absent: "
         "Ifpack2's defaults (BLOCK_RELAXATION: blocks = the H2 operator's leaves).\n";
  out << "\n[Case 2 steady/MueLu]\n  MueLu's parameter list (Preconditioner = MueLu), validated by MueLu before "
         "the operator is built; absent: "
      << getValidFractionalSystemParameters()->getEntry("MueLu").docString() << "\n";
  out << "\n[Case 2 steady/Belos]\n  Any parameter of the chosen Belos solver "
         "(validated against its getValidParameters()); the two above are FracH2's defaults.\n";
  return out.str();
}

}  // namespace app
}  // namespace frach2
