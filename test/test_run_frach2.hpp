// Runs frach2 in-process for tests: --set style assignments, no output files.
#pragma once

#include "FracH2_AppParameters.hpp"
#include "FracH2_Problems.hpp"

#include <Tpetra_Core.hpp>

#include <sstream>
#include <string>
#include <vector>

namespace frach2test {

/// On the default communicator, or on `comm` (a split one: the 1-rank reference of a test
/// that compares rank counts).
inline frach2::app::RunOutput runFrach2(const std::vector<std::string>& sets,
                                        Teuchos::RCP<const Teuchos::Comm<int>> comm = Teuchos::null) {
  Teuchos::ParameterList user("FracH2");
  for (const auto& s : sets) frach2::app::applySetOption(user, s);
  user.sublist("Output").set("Profile file", std::string());
  user.sublist("Output").set("VTK file", std::string());
  user.sublist("Output").set("PNG file", std::string());
  user.sublist("Output").set("Progress", false);
  if (!user.sublist("Case 2 transient").isParameter("History file"))
    user.sublist("Case 2 transient").set("History file", std::string());
  auto p = frach2::app::validateAndFill(user);
  std::ostringstream progress;
  return frach2::app::runProblem(*p, comm.is_null() ? Tpetra::getDefaultComm() : comm, progress);
}

}  // namespace frach2test
