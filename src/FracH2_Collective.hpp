// Errors that may happen on some ranks only (memory, files, a fault inside a collective step) must
// not leave the other ranks waiting: every step of frach2 that runs on all ranks is a named stage
// (FracH2_CollectiveStage.hpp): it fails on every rank with the same message, or, when the others
// are stuck inside it, the failed rank names itself and the stage and stops them all.
#pragma once

#include "FracH2_CollectiveStage.hpp"

#include <Teuchos_Comm.hpp>

#include <string>
#include <utility>

namespace frach2 {
namespace app {

/// Runs step() on every rank as the stage `stage` (collectiveStage).
template <class F>
auto collectively(const Teuchos::Comm<int>& comm, const std::string& stage, F&& step) -> decltype(step()) {
  return collectiveStage(comm, stage, std::forward<F>(step));
}

}  // namespace app
}  // namespace frach2
