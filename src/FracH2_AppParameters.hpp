// The frach2 application's parameters: one table of specifications (path, type,
// default, meaning, allowed values or range) from which the valid Teuchos list, the
// --help-parameters text, the validation of XML files and of --set options all come.
#pragma once

#include <Teuchos_ParameterList.hpp>
#include <Teuchos_RCP.hpp>

#include <string>
#include <vector>

namespace frach2 {
namespace app {

enum class ParamType { Int, Double, Bool, String };

struct ParamSpec {
  std::string path;  ///< "Sublist/Name" (top-level parameters have no '/')
  ParamType type;
  std::string defaultValue;  ///< as text; "" for an empty string default
  std::string doc;
  std::vector<std::string> choices;  ///< strings: the allowed values (empty: any)
  // Numbers: the allowed range; open bounds exclude the end point.
  double lo = -1e300, hi = 1e300;
  bool loOpen = false, hiOpen = false;
  std::string defaultDoc;  ///< shown instead of defaultValue when set ("automatic ...")
  bool setByDefault = true;  ///< false: absent unless the user gives it (e.g. "Time step": automatic)
};

/// All parameters of frach2.
const std::vector<ParamSpec>& parameterSpecs();

/// Names of sublists whose content is validated elsewhere (the Belos solver list).
bool isBelosSublist(const std::string& path);

/// Sublists given to another package as they are (Case 2 steady/Ifpack2, /MueLu): not checked
/// against FracH2's table; Ifpack2 / MueLu validate them (validateIfpack2Parameters, ...).
bool isPassThroughSublist(const std::string& path);

/// The valid list with every default set.
Teuchos::RCP<Teuchos::ParameterList> defaultParameters();

/// Reads an XML parameter list strictly: a missing or malformed file, a duplicated
/// name, or a number with trailing characters ("12abc") is an error naming the file.
Teuchos::RCP<Teuchos::ParameterList> readParameterFile(const std::string& path);

/// Applies "--set Sublist/Name=value" (typed and validated like the XML).
void applySetOption(Teuchos::ParameterList& user, const std::string& assignment);

/// Validates the user list against the specifications (unknown names list the valid
/// ones, types, ranges, choices), then fills in defaults.  Returns the full list.
Teuchos::RCP<Teuchos::ParameterList> validateAndFill(const Teuchos::ParameterList& user);

/// The accuracy rule of the steady solve (README "Accuracy"): Case 2 steady with the H2
/// operator amplifies the operator's relative error by ~1e5 (cond(-A) ~ 1e6, near-null
/// checkerboard modes), so unless the user set them, m = 14 and a compression to 1e-10
/// (u(0) within 1e-4 of the dense solution at alpha 1.1..1.9: benchmarks/inverse.md, "Case 2
/// steady (2D), the H² operator with the steady accuracy rule").  Transient problems keep the defaults.  Returns whether it
/// changed `full`.  (Called by validateAndFill.)
inline constexpr int kSteadyChebyshevPoints = 14;
inline constexpr double kSteadyCompressionTolerance = 1e-10;
bool applySteadyAccuracyRule(const Teuchos::ParameterList& user, Teuchos::ParameterList& full);

/// Text for --help-parameters.
std::string parameterHelp();

/// Whether the user explicitly gave `path` (e.g. "Case 1/Time step").
bool userGave(const Teuchos::ParameterList& user, const std::string& path);

}  // namespace app
}  // namespace frach2
