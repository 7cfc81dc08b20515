/// \file
/// FracH2_Timers.hpp -- FracH2's phases as Teuchos timers, so that an application's
/// Teuchos::TimeMonitor::summarize() lists them beside its own and Belos':
///
///   FracH2: H2 build               createKernelOperator (interpolation, compression, automatic m)
///   FracH2: H2 apply               DistributedH2Operator::apply
///   FracH2: approximate inverse compute / apply
///   FracH2: Block Jacobi setup / apply
///   FracH2: near field matrix      nearFieldMatrix (the CrsMatrix for Ifpack2 / MueLu)
#pragma once

#include <Teuchos_TimeMonitor.hpp>

#include <string>

namespace frach2 {

/// The Teuchos timer "FracH2: <phase>" (created on first use, then the same one).
inline Teuchos::RCP<Teuchos::Time> frach2Timer(const std::string& phase) {
  const std::string name = "FracH2: " + phase;
  Teuchos::RCP<Teuchos::Time> t = Teuchos::TimeMonitor::lookupCounter(name);
  return t.is_null() ? Teuchos::TimeMonitor::getNewCounter(name) : t;
}

}  // namespace frach2
