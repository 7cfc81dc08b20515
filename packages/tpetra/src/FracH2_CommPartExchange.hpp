// FracH2_CommPartExchange.hpp -- frach2::PartExchange (FracH2_PartExchange.hpp, packages/core)
// over an application's Teuchos::Comm: part = rank.  allToAll is one MPI_Alltoall of the
// message sizes and one MPI_Alltoallv of the values (the distributed construction calls it a
// few dozen times, with per-cluster factors: a few MB at N = 10^6); a serial Comm (one rank)
// hands the message back.
#pragma once

#include "FracH2_PartExchange.hpp"

#include <Teuchos_Comm.hpp>
#include <Teuchos_RCP.hpp>
#include <Teuchos_config.h>
#ifdef HAVE_TEUCHOS_MPI
#include <Teuchos_DefaultMpiComm.hpp>
#include <mpi.h>
#endif

#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace frach2 {

class CommPartExchange final : public PartExchange {
 public:
  explicit CommPartExchange(const Teuchos::RCP<const Teuchos::Comm<int>>& comm) : comm_(comm) {
    if (comm_.is_null()) throw std::invalid_argument("frach2::CommPartExchange: the communicator is null");
  }
  int part() const override { return comm_->getRank(); }
  int parts() const override { return comm_->getSize(); }

  std::vector<std::vector<double>> allToAll(const std::vector<std::vector<double>>& send) override {
    const int P = parts();
    if (static_cast<int>(send.size()) != P)
      throw std::invalid_argument("frach2::CommPartExchange::allToAll: " + std::to_string(send.size()) +
                                  " messages, expected one per rank (" + std::to_string(P) + ")");
    if (P == 1) return send;
#ifdef HAVE_TEUCHOS_MPI
    auto mpi = Teuchos::rcp_dynamic_cast<const Teuchos::MpiComm<int>>(comm_);
    if (mpi.is_null()) throw std::logic_error("frach2::CommPartExchange: more than one rank but not an MpiComm");
    MPI_Comm raw = *mpi->getRawMpiComm();
    std::vector<int> scount(P), rcount(P), sdisp(P + 1, 0), rdisp(P + 1, 0);
    for (int q = 0; q < P; ++q) {
      if (send[q].size() > static_cast<std::size_t>(std::numeric_limits<int>::max()))
        throw std::length_error("frach2::CommPartExchange::allToAll: a message exceeds 2^31 values");
      scount[q] = static_cast<int>(send[q].size());
    }
    MPI_Alltoall(scount.data(), 1, MPI_INT, rcount.data(), 1, MPI_INT, raw);
    for (int q = 0; q < P; ++q) {
      sdisp[q + 1] = sdisp[q] + scount[q];
      rdisp[q + 1] = rdisp[q] + rcount[q];
    }
    std::vector<double> sbuf(static_cast<std::size_t>(sdisp[P])), rbuf(static_cast<std::size_t>(rdisp[P]));
    for (int q = 0; q < P; ++q) std::copy(send[q].begin(), send[q].end(), sbuf.begin() + sdisp[q]);
    MPI_Alltoallv(sbuf.data(), scount.data(), sdisp.data(), MPI_DOUBLE, rbuf.data(), rcount.data(), rdisp.data(),
                  MPI_DOUBLE, raw);
    std::vector<std::vector<double>> recv(P);
    for (int p = 0; p < P; ++p) recv[p].assign(rbuf.begin() + rdisp[p], rbuf.begin() + rdisp[p + 1]);
    return recv;
#else
    throw std::logic_error("frach2::CommPartExchange: more than one rank in a Trilinos built without MPI");
#endif
  }

 private:
  Teuchos::RCP<const Teuchos::Comm<int>> comm_;
};

}  // namespace frach2
