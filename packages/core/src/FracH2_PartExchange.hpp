// FracH2_PartExchange.hpp -- the collective operations a distributed H^2 construction needs
// between the parts of a TreePartition (one object per part, i.e. per MPI rank).
//
// The engine knows nothing of MPI: the distributed construction and compression
// (buildCompressedH2MatrixPart, FracH2_BuildCompressedH2.hpp) call only allToAll below, in the same
// sequence on every part; the Tpetra adapter implements it over the application's
// Teuchos::Comm (FracH2_MpiPartExchange, packages/tpetra), SinglePartExchange is the one-part
// case.  What travels is small per-cluster factors (R of the orthogonalisation, ranks, the
// truncation's G and the projectors H of the halo clusters), never a block row.
//
// Errors: a part that fails where the others go on would leave them waiting in the next
// collective.  Failures that can differ between parts (a memory check of the part's own size)
// go through anyFailed() first, so that every part throws together.
#ifndef FRACH2_PART_EXCHANGE_HPP
#define FRACH2_PART_EXCHANGE_HPP

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace frach2 {

class PartExchange {
 public:
  virtual ~PartExchange() = default;
  virtual int part() const = 0;
  virtual int parts() const = 0;
  /// send[q] goes to part q (send.size() == parts(); send[part()] is handed back as is);
  /// returns recv with recv[p] = what part p sent to this one.  Collective.
  virtual std::vector<std::vector<double>> allToAll(const std::vector<std::vector<double>>& send) = 0;

  /// Elementwise sum over all parts, in place, added in part order on every part (so that
  /// every part takes the same decisions from it, bit for bit).  Collective.
  void sumAll(std::vector<double>& v) {
    const std::vector<std::vector<double>> all = allToAll(std::vector<std::vector<double>>(parts(), v));
    for (std::size_t i = 0; i < v.size(); ++i) {
      double s = 0;
      for (const auto& r : all) {
        if (r.size() != v.size()) throw std::logic_error("frach2::PartExchange::sumAll: parts sent different sizes");
        s += r[i];
      }
      v[i] = s;
    }
  }
  double sumAll(double x) {
    std::vector<double> v(1, x);
    sumAll(v);
    return v[0];
  }
  /// Elementwise maximum over all parts, in place (collective).
  void maxAll(std::vector<double>& v) {
    const std::vector<std::vector<double>> all = allToAll(std::vector<std::vector<double>>(parts(), v));
    for (const auto& r : all) {
      if (r.size() != v.size()) throw std::logic_error("frach2::PartExchange::maxAll: parts sent different sizes");
      for (std::size_t i = 0; i < v.size(); ++i) v[i] = std::max(v[i], r[i]);
    }
  }
  /// Whether any part passed true (collective): lets every part throw together.
  bool anyFailed(bool failed) { return sumAll(failed ? 1.0 : 0.0) > 0.0; }
};

/// The whole matrix as one part: allToAll hands the message back.
class SinglePartExchange final : public PartExchange {
 public:
  int part() const override { return 0; }
  int parts() const override { return 1; }
  std::vector<std::vector<double>> allToAll(const std::vector<std::vector<double>>& send) override {
    if (send.size() != 1) throw std::invalid_argument("frach2::SinglePartExchange::allToAll: expected one message");
    return send;
  }
};

}  // namespace frach2

#endif
