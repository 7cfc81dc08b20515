// The problems frach2 runs (the paper's §5 cases and an operator check), on Tpetra
// vectors with any FracH2 operator.
#pragma once

#include "FracH2_Output.hpp"

#include <Teuchos_Comm.hpp>
#include <Teuchos_ParameterList.hpp>

#include <iosfwd>
#include <string>

namespace frach2 {
namespace app {

struct RunOutput {
  JsonObject summary;        ///< the JSON summary (complete on rank 0)
  std::string table;         ///< the human summary table (rank 0)
};

/// Runs the problem described by the validated, default-filled list `params`.
/// Collective over `comm`; a bad input throws std::exception on every rank alike.
/// Progress lines go to `progress` on rank 0.
RunOutput runProblem(const Teuchos::ParameterList& params, const Teuchos::RCP<const Teuchos::Comm<int>>& comm,
                     std::ostream& progress);

}  // namespace app
}  // namespace frach2
