// The only translation unit that includes Belos (its templates are slow to compile).
#include "FracH2_BelosSolve.hpp"
#include "FracH2_CollectiveStage.hpp"

#include <BelosLinearProblem.hpp>
#include <BelosSolverFactory.hpp>
#include <BelosSolverFactory_Tpetra.hpp>
#include <BelosTpetraAdapter.hpp>
#include <Tpetra_MultiVector.hpp>

#include <sstream>
#include <stdexcept>

namespace frach2 {
namespace {
using solver_type = Belos::SolverManager<Scalar, multivector_type, operator_type>;

Teuchos::RCP<solver_type> createSolver(const std::string& name) {
  Belos::SolverFactory<Scalar, multivector_type, operator_type> factory;
  if (!factory.isSupported(name)) {
    std::ostringstream msg;
    msg << "Solver type \"" << name << "\" is not a Belos solver; valid names:";
    const auto names = factory.supportedSolverNames();
    for (std::size_t i = 0; i < names.size(); ++i) msg << (i ? ", " : " ") << names[i];
    throw std::invalid_argument(msg.str());
  }
  // Created with a null list: Belos validates names only from the second
  // setParameters call (ARCHITECTURE.md §6), so we validate ourselves before setting.
  return factory.create(name, Teuchos::null);
}
}  // namespace

Teuchos::RCP<const Teuchos::ParameterList> belosValidParameters(const std::string& solverName) {
  return createSolver(solverName)->getValidParameters();
}

void validateBelosParameters(const std::string& solverName, const Teuchos::ParameterList& params) {
  auto valid = belosValidParameters(solverName);
  for (auto it = params.begin(); it != params.end(); ++it) {
    const std::string& key = params.name(it);
    if (!valid->isParameter(key)) {
      std::ostringstream msg;
      msg << "Belos " << solverName << " has no parameter \"" << key << "\"; valid names:";
      bool first = true;
      for (auto v = valid->begin(); v != valid->end(); ++v) {
        msg << (first ? " " : ", ") << valid->name(v);
        first = false;
      }
      throw std::invalid_argument(msg.str());
    }
    const auto& want = valid->getEntry(key);
    const auto& got = params.entry(it);
    if (!want.isList() && want.getAny().type() != got.getAny().type()) {
      std::ostringstream msg;
      msg << "Belos " << solverName << " parameter \"" << key << "\" has type "
          << got.getAny().typeName() << ", expected " << want.getAny().typeName();
      throw std::invalid_argument(msg.str());
    }
  }
}

SolveResult solveWithBelos(const Teuchos::RCP<const operator_type>& A,
                           const Teuchos::RCP<const operator_type>& prec,
                           const Teuchos::RCP<const multivector_type>& B,
                           const Teuchos::RCP<multivector_type>& X, const std::string& solverName,
                           const Teuchos::ParameterList& params) {
  validateBelosParameters(solverName, params);
  auto solver = createSolver(solverName);
  solver->setParameters(Teuchos::rcp(new Teuchos::ParameterList(params)));
  auto problem = Teuchos::rcp(
      new Belos::LinearProblem<Scalar, multivector_type, operator_type>(A, X, B));
  if (!prec.is_null()) problem->setLeftPrec(prec);
  if (!problem->setProblem())
    throw std::runtime_error("Belos: the linear problem could not be set up");
  solver->setProblem(problem);
  // (a stage: an exception on one rank inside Belos' collectives stops every rank)
  const auto& comm = *B->getMap()->getComm();
  prepareStageAgreement(comm);
  return collectiveStage(comm, "solve", [&] {
    SolveResult r;
    r.converged = solver->solve() == Belos::Converged;
    r.iterations = solver->getNumIters();
    try {
      r.achievedTolerance = solver->achievedTol();
    } catch (...) {
      r.achievedTolerance = -1;
    }
    return r;
  });
}

}  // namespace frach2
