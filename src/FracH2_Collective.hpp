// Errors that may happen on some ranks only (memory, files) must not leave the
// other ranks waiting in a collective: run the step everywhere, agree on the
// outcome, and throw the same message on every rank.
#pragma once

#include <Teuchos_Comm.hpp>
#include <Teuchos_CommHelpers.hpp>

#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace frach2 {
namespace app {

/// Throws on every rank the message of the lowest rank that failed, if any did.
inline void agreeOnFailure(const Teuchos::Comm<int>& comm, bool failed, const std::string& message) {
  const int mine = failed ? comm.getRank() : comm.getSize();
  int who = comm.getSize();
  Teuchos::reduceAll(comm, Teuchos::REDUCE_MIN, mine, Teuchos::outArg(who));
  if (who == comm.getSize()) return;
  int len = static_cast<int>(message.size());
  Teuchos::broadcast(comm, who, Teuchos::outArg(len));
  std::vector<char> buf(message.begin(), message.end());
  buf.resize(static_cast<std::size_t>(len) + 1);
  Teuchos::broadcast(comm, who, len + 1, buf.data());
  throw std::runtime_error(std::string(buf.data(), static_cast<std::size_t>(len)));
}

/// Runs step() on every rank; if it throws anywhere, throws the same error everywhere.
template <class F>
auto collectively(const Teuchos::Comm<int>& comm, F&& step) -> decltype(step()) {
  using R = decltype(step());
  std::string message;
  bool failed = false;
  if constexpr (std::is_void_v<R>) {
    try { step(); } catch (const std::exception& e) { failed = true; message = e.what(); }
    agreeOnFailure(comm, failed, message);
  } else {
    R value{};
    try { value = step(); } catch (const std::exception& e) { failed = true; message = e.what(); }
    agreeOnFailure(comm, failed, message);
    return value;
  }
}

}  // namespace app
}  // namespace frach2
