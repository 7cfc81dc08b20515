// frach2: runs one fractional-diffusion problem described by a Teuchos XML parameter
// list (or the embedded default: Case 2 steady, alpha = 1.5, Nx = 81).
//
//   frach2 [file.xml] [--set "Sublist/Name=value"]... [--summary out.json]
//   frach2 --help-parameters
#include "FracH2_AppParameters.hpp"
#include "FracH2_Collective.hpp"
#include "FracH2_Problems.hpp"

#include <Teuchos_XMLParameterListHelpers.hpp>
#include <Tpetra_Core.hpp>

#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

namespace {
const char* kUsage =
    "usage: frach2 [file.xml] [--set \"Sublist/Name=value\"]... [--summary out.json]\n"
    "       frach2 --help-parameters    (every parameter: type, default, meaning)\n"
    "       frach2 --print-parameters [file.xml] [--set ...]   (the full list as XML, then exit)\n"
    "Without a file, runs the default problem: Case 2 steady, alpha = 1.5, Nx = 81.\n";
}

int main(int argc, char** argv) {
  // --help is answered before Kokkos starts: Kokkos::initialize would print its own help
  // first (Kokkos' options: --kokkos-help).  MPI is not up yet: print on the launcher's rank 0.
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      const char* rank = std::getenv("OMPI_COMM_WORLD_RANK");
      if (!rank) rank = std::getenv("PMI_RANK");
      if (!rank || std::string(rank) == "0")
        std::cout << kUsage << "Kokkos' own options: frach2 --kokkos-help\n";
      return 0;
    }
  }
  Tpetra::ScopeGuard guard(&argc, &argv);
  int status = 0;
  {
    auto comm = Tpetra::getDefaultComm();
    const bool root = comm->getRank() == 0;
    frach2::prepareStageAgreement(*comm);  // (every step below is a stage: FracH2_CollectiveStage.hpp)
    try {
      std::string xmlFile, summaryFile;
      std::vector<std::string> sets;
      bool printParams = false;
      for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto next = [&](const std::string& opt) -> std::string {
          if (i + 1 >= argc) throw std::invalid_argument(opt + " needs a value");
          return argv[++i];
        };
        if (a == "--help-parameters") {
          if (root) std::cout << frach2::app::parameterHelp();
          return 0;
        } else if (a == "--print-parameters") {
          printParams = true;
        } else if (a == "--set") {
          sets.push_back(next(a));
        } else if (a.compare(0, 6, "--set=") == 0) {
          sets.push_back(a.substr(6));
        } else if (a == "--summary") {
          summaryFile = next(a);
        } else if (!a.empty() && a[0] == '-') {
          throw std::invalid_argument("unknown option \"" + a + "\" (see frach2 --help)");
        } else if (xmlFile.empty()) {
          xmlFile = a;
        } else {
          throw std::invalid_argument("more than one XML file given: \"" + xmlFile + "\" and \"" + a + "\"");
        }
      }
      // Every rank reads the XML file: one that cannot (a file visible on some nodes only)
      // must not leave the others waiting in the problem's first collective.
      auto params = frach2::app::collectively(*comm, "parameters", [&] {
        auto user = xmlFile.empty() ? Teuchos::rcp(new Teuchos::ParameterList("FracH2"))
                                    : frach2::app::readParameterFile(xmlFile);
        for (const auto& s : sets) frach2::app::applySetOption(*user, s);
        if (!summaryFile.empty()) user->sublist("Output").set("Summary file", summaryFile);
        return frach2::app::validateAndFill(*user);
      });
      if (printParams) {
        if (root) Teuchos::writeParameterListToXmlOStream(*params, std::cout);
        return 0;
      }
      auto out = frach2::app::runProblem(*params, comm, std::cerr);
      if (root) {
        std::cout << "FracH2 " << params->get<std::string>("Problem") << "\n" << out.table;
      }
      // (rank 0 writes the summary; a failed write stops every rank with its message)
      frach2::app::collectively(*comm, "output", [&] {
        const std::string sf = params->sublist("Output").get<std::string>("Summary file");
        if (!root || sf.empty()) return;
        frach2::app::writeFileAtomically(sf, out.summary.str() + "\n");
        std::cout << "summary written to " << sf << "\n";
      });
    } catch (const std::exception& e) {
      if (root) {
        std::string msg = e.what();
        for (auto& c : msg) if (c == '\n') c = ' ';
        std::cerr << "frach2: error: " << msg << std::endl;
      }
      status = 1;
    }
  }
  return status;
}
