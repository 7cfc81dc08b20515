// collectiveStage's agreement (FracH2_CollectiveStage.hpp).
#include "FracH2_CollectiveStage.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Teuchos_DefaultMpiComm.hpp>

#include <mpi.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <vector>

namespace frach2 {

namespace {
MPI_Comm rawComm(const Teuchos::Comm<int>& comm) {
  const auto* mpi = dynamic_cast<const Teuchos::MpiComm<int>*>(&comm);
  if (!mpi) throw std::logic_error("collectiveStage: a communicator of several ranks that is not an MPI one");
  return (*mpi->getRawMpiComm())();
}
// comm -> its agreement communicator (a duplicate: its collectives never match the stage's own)
std::map<MPI_Comm, MPI_Comm>& agreementComms() {
  static std::map<MPI_Comm, MPI_Comm> comms;
  return comms;
}
double stageWaitSeconds() {
  const char* w = std::getenv("FRACH2_STAGE_WAIT");
  if (!w) return 10.0;
  char* end = nullptr;
  const double v = std::strtod(w, &end);
  return end != w && v > 0 ? v : 10.0;
}
}  // namespace

void testFailPoint(const std::string& stage, int rank) {
  const char* spec = std::getenv("FRACH2_TEST_FAIL");
  if (!spec || !*spec) return;
  std::stringstream all(spec);
  std::string item;
  while (std::getline(all, item, ',')) {
    const auto colon = item.rfind(':');
    if (colon == std::string::npos) continue;
    if (item.substr(0, colon) == stage && std::atoi(item.c_str() + colon + 1) == rank)
      throw std::runtime_error("FRACH2_TEST_FAIL: injected failure in stage " + stage + " on rank " +
                               std::to_string(rank));
  }
}

void prepareStageAgreement(const Teuchos::Comm<int>& comm) {
  if (comm.getSize() == 1) return;
  const MPI_Comm c = rawComm(comm);
  auto& comms = agreementComms();
  const auto it = comms.find(c);
  if (it != comms.end()) {
    // (a handle can be reused for a new communicator once the old one is freed: keep the
    // duplicate only if it still has this communicator's ranks in this order; a local check)
    int same = MPI_UNEQUAL;
    MPI_Comm_compare(it->second, c, &same);
    if (same == MPI_CONGRUENT) return;
  }
  MPI_Comm dup;
  MPI_Comm_dup(c, &dup);
  comms[c] = dup;
}

void agreeOnStage(const Teuchos::Comm<int>& comm, const std::string& stage, bool failed, const std::string& message,
                  bool invalid) {
  const int size = comm.getSize(), rank = comm.getRank();
  if (size == 1) {
    if (failed && invalid) throw std::invalid_argument(message);
    if (failed) throw std::runtime_error(message);
    return;
  }
  const MPI_Comm c = rawComm(comm);
  const auto it = agreementComms().find(c);
  if (it == agreementComms().end())
    throw std::logic_error("collectiveStage \"" + stage + "\": prepareStageAgreement was not called for this communicator");
  const MPI_Comm agree = it->second;
  int mine = failed ? rank : size, who = size;
  MPI_Request req;
  MPI_Iallreduce(&mine, &who, 1, MPI_INT, MPI_MIN, agree, &req);
  int done = 0;
  if (failed) {
    const auto t0 = std::chrono::steady_clock::now();
    const double wait = stageWaitSeconds();
    while (!done) {
      MPI_Test(&req, &done, MPI_STATUS_IGNORE);
      if (done) break;
      if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > wait) {
        // the others are inside the stage, waiting for this rank: stop them all
        std::fprintf(stderr, "frach2: error: rank %d failed in stage %s: %s; stopping all %d ranks\n", rank,
                     stage.c_str(), message.c_str(), size);
        std::fflush(stderr);
        MPI_Abort(c, 1);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  } else {
    MPI_Wait(&req, MPI_STATUS_IGNORE);
  }
  if (who == size) return;
  // every rank is here: the lowest failed rank's message, thrown everywhere
  int head[2] = {rank == who ? static_cast<int>(message.size()) : 0, rank == who && invalid ? 1 : 0};
  MPI_Bcast(head, 2, MPI_INT, who, agree);
  const int len = head[0];
  std::vector<char> buf(static_cast<std::size_t>(len) + 1, '\0');
  if (rank == who) std::copy(message.begin(), message.end(), buf.begin());
  MPI_Bcast(buf.data(), len + 1, MPI_CHAR, who, agree);
  if (head[1]) throw std::invalid_argument(std::string(buf.data(), static_cast<std::size_t>(len)));
  throw std::runtime_error(std::string(buf.data(), static_cast<std::size_t>(len)));
}

}  // namespace frach2
