// Belos glue: solve A X = B with a Belos solver chosen by name, its parameters
// validated (a misspelled Belos parameter is an error, not silently ignored).
#pragma once

#include "FracH2_TpetraTypes.hpp"

#include <Teuchos_ParameterList.hpp>
#include <Teuchos_RCP.hpp>

#include <string>

namespace frach2 {

struct SolveResult {
  bool converged = false;
  int iterations = 0;
  double achievedTolerance = 0;  ///< Belos' own residual estimate at the end
};

/// The valid parameters of the Belos solver `solverName` (as Belos::SolverFactory
/// names it, e.g. "CG", "GMRES"); throws std::invalid_argument for an unknown solver.
Teuchos::RCP<const Teuchos::ParameterList> belosValidParameters(const std::string& solverName);

/// Checks every entry of `params` against the solver's valid parameters; throws
/// std::invalid_argument naming the first unknown entry and listing the valid ones.
void validateBelosParameters(const std::string& solverName, const Teuchos::ParameterList& params);

/// Solves A X = B (X holds the initial guess).  prec may be null.
SolveResult solveWithBelos(const Teuchos::RCP<const operator_type>& A,
                           const Teuchos::RCP<const operator_type>& prec,
                           const Teuchos::RCP<const multivector_type>& B,
                           const Teuchos::RCP<multivector_type>& X, const std::string& solverName,
                           const Teuchos::ParameterList& params);

}  // namespace frach2
