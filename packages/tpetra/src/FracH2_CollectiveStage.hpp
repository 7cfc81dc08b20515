// FracH2_CollectiveStage.hpp -- a step that runs on every rank of a communicator ("stage":
// compression, block-jacobi, near-field, inverse, solve, output, ...) and fails on every rank or
// none.  An exception on one rank must not leave the others waiting forever in a collective:
//
//   auto K = frach2::collectiveStage(*comm, "compression", [&] { return build(...); });
//
// At the end of the stage every rank takes part in one agreement (a non-blocking MPI_Iallreduce
// on a communicator of its own, so that it can never match the stage's own collectives):
//   - if no rank failed, the stage's value is returned;
//   - if ranks failed and the others reached the end of the stage too (a failure the others did
//     not wait on, or one that every rank met), every rank throws std::runtime_error with the
//     lowest failed rank's message: the caller's usual error path, printed once;
//   - if a failed rank's agreement does not complete within "the wait" (FRACH2_STAGE_WAIT seconds,
//     default 10), the others are stuck inside the stage waiting for it: it prints
//     "frach2: error: rank R failed in stage S: <message>; stopping all N ranks" and calls
//     MPI_Abort, which ends every rank (exit code non-zero).
// On one rank it is the step itself (its exception passes through).
//
// Test hook: FRACH2_TEST_FAIL="<stage>:<rank>" (a comma-separated list for several) makes
// collectiveStage throw on that rank at the start of that stage (tests: cli_fault_*).
#pragma once

#include <Teuchos_Comm.hpp>

#include <exception>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

namespace frach2 {

/// Throws std::runtime_error "FRACH2_TEST_FAIL: injected failure in stage S on rank R" when the
/// environment names this stage and rank; otherwise nothing.
void testFailPoint(const std::string& stage, int rank);

/// The agreement at the end of a stage (see above); invalid: the failure was an
/// std::invalid_argument (rethrown as one), else std::runtime_error.  Collective over comm.
void agreeOnStage(const Teuchos::Comm<int>& comm, const std::string& stage, bool failed, const std::string& message,
                  bool invalid = false);

/// Prepares comm's agreement communicator (MPI_Comm_dup, once per communicator; collective the
/// first time).  collectiveStage calls it on entry, where every rank arrives.
void prepareStageAgreement(const Teuchos::Comm<int>& comm);

template <class F>
auto collectiveStage(const Teuchos::Comm<int>& comm, const std::string& stage, F&& step) -> decltype(step()) {
  using R = decltype(step());
  if constexpr (std::is_void_v<R>) {
    collectiveStage(comm, stage, [&] { step(); return 0; });
  } else {
    prepareStageAgreement(comm);  // (every rank enters the stage: collective the first time only)
    if (comm.getSize() == 1) {
      testFailPoint(stage, 0);
      return step();
    }
    std::string message;
    bool failed = false, invalid = false;
    R value{};
    try {
      testFailPoint(stage, comm.getRank());
      value = step();
    } catch (const std::invalid_argument& e) {
      failed = invalid = true;
      message = e.what();
    } catch (const std::exception& e) {
      failed = true;
      message = e.what();
    }
    agreeOnStage(comm, stage, failed, message, invalid);
    return value;
  }
}

}  // namespace frach2
