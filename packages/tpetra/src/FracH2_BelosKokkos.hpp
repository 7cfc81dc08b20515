// FracH2_BelosKokkos.hpp -- Belos on FracH2's own Kokkos Views, no Tpetra:
//
//   using MV = frach2::KokkosMultiVector<MemorySpace>;     // N x k, LayoutLeft, in MemorySpace
//   using OP = frach2::KokkosOperator<MemorySpace>;        // Y = Op X on such Views
//   Belos::LinearProblem<double, MV, OP> problem(A, X, B);  // A, X, B: RCPs
//   Belos::PseudoBlockCGSolMgr<double, MV, OP> solver(rcpFromRef(problem), params);
//
// Belos reaches a multivector only through Belos::MultiVecTraits and an operator through
// Belos::OperatorTraits (both specialised below), so with these every Belos solver runs on
// vectors that live where the H2 matrix lives: device memory in a CUDA build
// without a CUDA Tpetra.  Every operation is a Kokkos kernel on MemorySpace's execution space;
// only the small dense matrices of Belos' interface (Teuchos::SerialDenseMatrix: the k x k
// coefficients of MvTimesMatAddMv / MvTransMv) cross to and from the host.
//
// Columns: a multivector owns an N x K View and shows k of its columns (`columns`, strictly
// increasing or not); Belos' CloneView / CloneViewNonConst return views that share the
// storage (writes through them are seen by the parent), CloneCopy deep copies.  Kernels run
// over (row, shown column) with the column map in a small device View.
//
// Header-only and templated on the memory space, so that the same code compiles with nvcc;
// the Teuchos and Belos it includes must then be built against the same Kokkos (Debian's link
// Trilinos' own host-only Kokkos: a host build uses Kokkos::HostSpace, ARCHITECTURE.md §7).
#pragma once

#include <BelosMultiVecTraits.hpp>
#include <BelosOperatorTraits.hpp>
#include <BelosTypes.hpp>
#include <Kokkos_Core.hpp>
#include <Teuchos_Range1D.hpp>
#include <Teuchos_RCP.hpp>
#include <Teuchos_SerialDenseMatrix.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <ostream>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace frach2 {

template <class MemorySpace>
class KokkosMultiVector {
 public:
  using memory_space = MemorySpace;
  using execution_space = typename MemorySpace::execution_space;
  using view_type = Kokkos::View<double**, Kokkos::LayoutLeft, MemorySpace>;
  using const_view_type = Kokkos::View<const double**, Kokkos::LayoutLeft, MemorySpace>;
  using columns_type = Kokkos::View<int*, MemorySpace>;

  /// n rows, k columns, zero-initialised.
  KokkosMultiVector(std::int64_t n, int k)
      : data_("frach2::KokkosMultiVector", checkedExtent(n, k, n), checkedExtent(n, k, k)) {
    std::vector<int> c(k);
    for (int j = 0; j < k; ++j) c[j] = j;
    setColumns(std::move(c));
  }
  /// Shows (shares) the N x K View `data` whole.
  explicit KokkosMultiVector(const view_type& data) : data_(data) {
    std::vector<int> c(data.extent(1));
    for (int j = 0; j < static_cast<int>(c.size()); ++j) c[j] = j;
    setColumns(std::move(c));
  }
  /// A view of `parent`'s columns parent.columns()[index[j]] (shares the storage).
  KokkosMultiVector(const KokkosMultiVector& parent, const std::vector<int>& index) : data_(parent.data_) {
    std::vector<int> c(index.size());
    for (std::size_t j = 0; j < index.size(); ++j) {
      if (index[j] < 0 || index[j] >= parent.numVectors())
        throw std::invalid_argument("frach2::KokkosMultiVector: column index " + std::to_string(index[j]) +
                                    " of a view, expected one in [0, " + std::to_string(parent.numVectors()) + ")");
      c[j] = parent.columns_host_[index[j]];
    }
    setColumns(std::move(c));
  }

  std::int64_t length() const { return static_cast<std::int64_t>(data_.extent(0)); }
  int numVectors() const { return static_cast<int>(columns_host_.size()); }
  /// The storage's column of shown column j.
  const std::vector<int>& columns() const { return columns_host_; }
  const columns_type& deviceColumns() const { return columns_; }
  const view_type& storage() const { return data_; }
  /// Shown columns consecutive in the storage: then view() is a plain N x k View of them.
  bool contiguous() const { return contiguous_; }
  view_type view() const {
    if (!contiguous_) throw std::logic_error("frach2::KokkosMultiVector::view: the columns are not contiguous");
    const int c0 = columns_host_.empty() ? 0 : columns_host_[0];
    return Kokkos::subview(data_, Kokkos::ALL(), std::make_pair(c0, c0 + numVectors()));
  }

 private:
  // Before the View is made: Kokkos aborts the process on a negative extent.
  static std::size_t checkedExtent(std::int64_t n, int k, std::int64_t which) {
    if (n < 0 || k < 0)
      throw std::invalid_argument("frach2::KokkosMultiVector: n = " + std::to_string(n) + ", k = " + std::to_string(k) +
                                  ", expected n >= 0 and k >= 0");
    return static_cast<std::size_t>(which);
  }
  void setColumns(std::vector<int> c) {
    columns_host_ = std::move(c);
    contiguous_ = true;
    for (std::size_t j = 1; j < columns_host_.size(); ++j)
      contiguous_ = contiguous_ && columns_host_[j] == columns_host_[j - 1] + 1;
    columns_ = columns_type("frach2::KokkosMultiVector::columns", columns_host_.size());
    auto h = Kokkos::create_mirror_view(columns_);
    for (std::size_t j = 0; j < columns_host_.size(); ++j) h(j) = columns_host_[j];
    Kokkos::deep_copy(columns_, h);
  }
  view_type data_;
  std::vector<int> columns_host_;
  columns_type columns_;
  bool contiguous_ = true;
};

/// An operator on KokkosMultiVectors: Y = Op X for contiguous N x k Views (X and Y distinct).
template <class MemorySpace>
class KokkosOperator {
 public:
  using view_type = typename KokkosMultiVector<MemorySpace>::view_type;
  using const_view_type = typename KokkosMultiVector<MemorySpace>::const_view_type;
  virtual ~KokkosOperator() = default;
  virtual void apply(const const_view_type& X, const view_type& Y) const = 0;
};

/// The operator of a callable apply(X, Y) (an H2Matrix's scaled apply, a preconditioner).
template <class MemorySpace>
class KokkosFunctionOperator : public KokkosOperator<MemorySpace> {
 public:
  using typename KokkosOperator<MemorySpace>::view_type;
  using typename KokkosOperator<MemorySpace>::const_view_type;
  explicit KokkosFunctionOperator(std::function<void(const const_view_type&, const view_type&)> f) : f_(std::move(f)) {
    if (!f_) throw std::invalid_argument("frach2::KokkosFunctionOperator: an empty function");
  }
  void apply(const const_view_type& X, const view_type& Y) const override { f_(X, Y); }

 private:
  std::function<void(const const_view_type&, const view_type&)> f_;
};

namespace detail {
// The kernels of the traits below: functions of their own (CUDA's device lambdas must sit in
// named functions), each over (row, shown column).
template <class MS>
void requireSameLength(const KokkosMultiVector<MS>& a, const KokkosMultiVector<MS>& b, const char* what) {
  if (a.length() != b.length())
    throw std::invalid_argument(std::string("frach2::KokkosMultiVector ") + what + ": lengths " +
                                std::to_string(a.length()) + " and " + std::to_string(b.length()) + " differ");
}

/// mv = alpha a + beta b (columnwise; mv may be a or b).
template <class MS>
void kmvAxpby(double alpha, const KokkosMultiVector<MS>& a, double beta, const KokkosMultiVector<MS>& b,
              KokkosMultiVector<MS>& mv) {
  using exec = typename MS::execution_space;
  requireSameLength(a, mv, "MvAddMv");
  requireSameLength(b, mv, "MvAddMv");
  if (a.numVectors() != mv.numVectors() || b.numVectors() != mv.numVectors())
    throw std::invalid_argument("frach2::KokkosMultiVector MvAddMv: column counts differ");
  const auto A = a.storage(), B = b.storage(), M = mv.storage();
  const auto ca = a.deviceColumns(), cb = b.deviceColumns(), cm = mv.deviceColumns();
  const int k = mv.numVectors();
  Kokkos::parallel_for(
      "frach2::kmv::axpby", Kokkos::RangePolicy<exec>(0, mv.length()), KOKKOS_LAMBDA(const std::int64_t i) {
        for (int j = 0; j < k; ++j) M(i, cm(j)) = alpha * A(i, ca(j)) + beta * B(i, cb(j));
      });
}

/// mv(:, j) = a(:, j) (or mv(:, j) *= s(j) with scales).
template <class MS>
void kmvScale(KokkosMultiVector<MS>& mv, const std::vector<double>& s) {
  using exec = typename MS::execution_space;
  Kokkos::View<double*, MS> sd("frach2::kmv::scales", s.size());
  auto sh = Kokkos::create_mirror_view(sd);
  for (std::size_t j = 0; j < s.size(); ++j) sh(j) = s[j];
  Kokkos::deep_copy(sd, sh);
  const auto M = mv.storage();
  const auto cm = mv.deviceColumns();
  const int k = mv.numVectors();
  Kokkos::parallel_for(
      "frach2::kmv::scale", Kokkos::RangePolicy<exec>(0, mv.length()), KOKKOS_LAMBDA(const std::int64_t i) {
        for (int j = 0; j < k; ++j) M(i, cm(j)) *= sd(j);
      });
}

/// mv = beta mv + alpha a B, B (k_a x k_mv) on the host.
template <class MS>
void kmvTimesMat(double alpha, const KokkosMultiVector<MS>& a, const Teuchos::SerialDenseMatrix<int, double>& B,
                 double beta, KokkosMultiVector<MS>& mv) {
  using exec = typename MS::execution_space;
  requireSameLength(a, mv, "MvTimesMatAddMv");
  const int ka = a.numVectors(), km = mv.numVectors();
  if (B.numRows() != ka || B.numCols() != km)
    throw std::invalid_argument("frach2::KokkosMultiVector MvTimesMatAddMv: B is " + std::to_string(B.numRows()) + " x " +
                                std::to_string(B.numCols()) + ", expected " + std::to_string(ka) + " x " +
                                std::to_string(km));
  Kokkos::View<double**, Kokkos::LayoutLeft, MS> Bd("frach2::kmv::B", ka, km);
  auto Bh = Kokkos::create_mirror_view(Bd);
  for (int l = 0; l < ka; ++l)
    for (int j = 0; j < km; ++j) Bh(l, j) = B(l, j);
  Kokkos::deep_copy(Bd, Bh);
  const auto A = a.storage(), M = mv.storage();
  const auto ca = a.deviceColumns(), cm = mv.deviceColumns();
  // (mv may share a's storage only in columns Belos does not read and write at once)
  Kokkos::parallel_for(
      "frach2::kmv::times_mat", Kokkos::RangePolicy<exec>(0, mv.length()), KOKKOS_LAMBDA(const std::int64_t i) {
        for (int j = 0; j < km; ++j) {
          double s = 0;
          for (int l = 0; l < ka; ++l) s += A(i, ca(l)) * Bd(l, j);
          M(i, cm(j)) = (beta == 0.0 ? 0.0 : beta * M(i, cm(j))) + alpha * s;
        }
      });
}

/// G(l, j) = a(:, l) . b(:, j) for all l < ka, j < kb (one pass over the rows).
template <class MS>
// (a named return type: nvcc refuses device lambdas in functions with a deduced one)
Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::HostSpace> kmvGram(const KokkosMultiVector<MS>& a,
                                                                     const KokkosMultiVector<MS>& b) {
  using exec = typename MS::execution_space;
  requireSameLength(a, b, "MvTransMv");
  const int ka = a.numVectors(), kb = b.numVectors();
  Kokkos::View<double**, Kokkos::LayoutLeft, MS> Gd("frach2::kmv::gram", ka, kb);
  const auto A = a.storage(), B = b.storage();
  const auto ca = a.deviceColumns(), cb = b.deviceColumns();
  const std::int64_t n = a.length();
  // One team per (l, j) pair: k is small (Belos' block size), the rows are many.
  Kokkos::parallel_for(
      "frach2::kmv::gram", Kokkos::TeamPolicy<exec>(ka * kb, Kokkos::AUTO),
      KOKKOS_LAMBDA(const typename Kokkos::TeamPolicy<exec>::member_type& team) {
        const int l = team.league_rank() % ka, j = team.league_rank() / ka;
        double s = 0;
        Kokkos::parallel_reduce(
            Kokkos::TeamThreadRange(team, n), [&](const std::int64_t i, double& acc) { acc += A(i, ca(l)) * B(i, cb(j)); },
            s);
        Kokkos::single(Kokkos::PerTeam(team), [&]() { Gd(l, j) = s; });
      });
  return Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Gd);
}

/// d(j) = a(:, j) . b(:, j) (one team per column, the rows over its threads).
template <class MS>
std::vector<double> kmvDots(const KokkosMultiVector<MS>& a, const KokkosMultiVector<MS>& b) {
  using exec = typename MS::execution_space;
  requireSameLength(a, b, "MvDot");
  const int k = a.numVectors();
  Kokkos::View<double*, MS> dd("frach2::kmv::dots", k);
  const auto A = a.storage(), B = b.storage();
  const auto ca = a.deviceColumns(), cb = b.deviceColumns();
  const std::int64_t n = a.length();
  Kokkos::parallel_for(
      "frach2::kmv::dots", Kokkos::TeamPolicy<exec>(k, Kokkos::AUTO),
      KOKKOS_LAMBDA(const typename Kokkos::TeamPolicy<exec>::member_type& team) {
        const int j = team.league_rank();
        double s = 0;
        Kokkos::parallel_reduce(
            Kokkos::TeamThreadRange(team, n), [&](const std::int64_t i, double& acc) { acc += A(i, ca(j)) * B(i, cb(j)); },
            s);
        Kokkos::single(Kokkos::PerTeam(team), [&]() { dd(j) = s; });
      });
  auto dh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), dd);
  return std::vector<double>(dh.data(), dh.data() + k);
}

/// Column norms (one team per column): TwoNorm, OneNorm, InfNorm.
template <class MS>
std::vector<double> kmvNorms(const KokkosMultiVector<MS>& mv, Belos::NormType type) {
  using exec = typename MS::execution_space;
  const int k = mv.numVectors();
  Kokkos::View<double*, MS> nd("frach2::kmv::norms", k);
  const auto M = mv.storage();
  const auto cm = mv.deviceColumns();
  const std::int64_t n = mv.length();
  const int kind = type == Belos::OneNorm ? 1 : type == Belos::InfNorm ? 2 : 0;
  Kokkos::parallel_for(
      "frach2::kmv::norms", Kokkos::TeamPolicy<exec>(k, Kokkos::AUTO),
      KOKKOS_LAMBDA(const typename Kokkos::TeamPolicy<exec>::member_type& team) {
        const int j = team.league_rank();
        double s = 0;
        if (kind == 2) {
          Kokkos::parallel_reduce(
              Kokkos::TeamThreadRange(team, n),
              [&](const std::int64_t i, double& acc) {
                const double v = Kokkos::Experimental::fabs(M(i, cm(j)));
                if (v > acc) acc = v;
              },
              Kokkos::Max<double>(s));
        } else {
          Kokkos::parallel_reduce(
              Kokkos::TeamThreadRange(team, n),
              [&](const std::int64_t i, double& acc) {
                const double v = M(i, cm(j));
                acc += kind == 1 ? Kokkos::Experimental::fabs(v) : v * v;
              },
              s);
        }
        Kokkos::single(Kokkos::PerTeam(team), [&]() { nd(j) = kind == 0 ? Kokkos::Experimental::sqrt(s) : s; });
      });
  auto nh = Kokkos::create_mirror_view(nd);
  Kokkos::deep_copy(nh, nd);
  std::vector<double> out(k);
  for (int j = 0; j < k; ++j) out[j] = nh(j);
  return out;
}

/// mv(:, j) = alpha (every entry of the shown columns).
template <class MS>
void kmvFill(KokkosMultiVector<MS>& mv, double alpha) {
  using exec = typename MS::execution_space;
  const auto M = mv.storage();
  const auto cm = mv.deviceColumns();
  const int k = mv.numVectors();
  Kokkos::parallel_for(
      "frach2::kmv::fill", Kokkos::RangePolicy<exec>(0, mv.length()), KOKKOS_LAMBDA(const std::int64_t i) {
        for (int j = 0; j < k; ++j) M(i, cm(j)) = alpha;
      });
}

/// A contiguous copy of mv's shown columns (mv.view() itself when they are contiguous).
template <class MS>
typename KokkosMultiVector<MS>::view_type kmvContiguous(const KokkosMultiVector<MS>& mv) {
  if (mv.contiguous()) return mv.view();
  KokkosMultiVector<MS> c(mv.length(), mv.numVectors());
  kmvAxpby(1.0, mv, 0.0, mv, c);
  return c.view();
}
}  // namespace detail

}  // namespace frach2

namespace Belos {

template <class MS>
class MultiVecTraits<double, frach2::KokkosMultiVector<MS>> {
  using MV = frach2::KokkosMultiVector<MS>;

 public:
  static Teuchos::RCP<MV> Clone(const MV& mv, const int numvecs) {
    return Teuchos::rcp(new MV(mv.length(), numvecs));
  }
  static Teuchos::RCP<MV> CloneCopy(const MV& mv) {
    auto c = Teuchos::rcp(new MV(mv.length(), mv.numVectors()));
    frach2::detail::kmvAxpby(1.0, mv, 0.0, mv, *c);
    return c;
  }
  static Teuchos::RCP<MV> CloneCopy(const MV& mv, const std::vector<int>& index) {
    const MV v(mv, index);
    return CloneCopy(v);
  }
  static Teuchos::RCP<MV> CloneCopy(const MV& mv, const Teuchos::Range1D& index) {
    return CloneCopy(mv, indices(index));
  }
  static Teuchos::RCP<MV> CloneViewNonConst(MV& mv, const std::vector<int>& index) {
    return Teuchos::rcp(new MV(mv, index));
  }
  static Teuchos::RCP<MV> CloneViewNonConst(MV& mv, const Teuchos::Range1D& index) {
    return Teuchos::rcp(new MV(mv, indices(index)));
  }
  static Teuchos::RCP<const MV> CloneView(const MV& mv, const std::vector<int>& index) {
    return Teuchos::rcp(new MV(mv, index));
  }
  static Teuchos::RCP<const MV> CloneView(const MV& mv, const Teuchos::Range1D& index) {
    return Teuchos::rcp(new MV(mv, indices(index)));
  }
  static ptrdiff_t GetGlobalLength(const MV& mv) { return static_cast<ptrdiff_t>(mv.length()); }
  static int GetNumberVecs(const MV& mv) { return mv.numVectors(); }
  static bool HasConstantStride(const MV& mv) { return mv.contiguous(); }

  static void MvTimesMatAddMv(const double alpha, const MV& A, const Teuchos::SerialDenseMatrix<int, double>& B,
                              const double beta, MV& mv) {
    frach2::detail::kmvTimesMat(alpha, A, B, beta, mv);
  }
  static void MvAddMv(const double alpha, const MV& A, const double beta, const MV& B, MV& mv) {
    frach2::detail::kmvAxpby(alpha, A, beta, B, mv);
  }
  static void MvScale(MV& mv, const double alpha) { MvScale(mv, std::vector<double>(mv.numVectors(), alpha)); }
  static void MvScale(MV& mv, const std::vector<double>& alpha) {
    if (static_cast<int>(alpha.size()) != mv.numVectors())
      throw std::invalid_argument("frach2::KokkosMultiVector MvScale: " + std::to_string(alpha.size()) +
                                  " scales for " + std::to_string(mv.numVectors()) + " columns");
    frach2::detail::kmvScale(mv, alpha);
  }
  static void MvTransMv(const double alpha, const MV& A, const MV& mv, Teuchos::SerialDenseMatrix<int, double>& B) {
    const auto G = frach2::detail::kmvGram(A, mv);
    if (B.numRows() != A.numVectors() || B.numCols() != mv.numVectors())
      B.shape(A.numVectors(), mv.numVectors());
    for (int l = 0; l < A.numVectors(); ++l)
      for (int j = 0; j < mv.numVectors(); ++j) B(l, j) = alpha * G(l, j);
  }
  static void MvDot(const MV& mv, const MV& A, std::vector<double>& b) {
    if (A.numVectors() != mv.numVectors())
      throw std::invalid_argument("frach2::KokkosMultiVector MvDot: column counts differ");
    // Belos passes b sized for at least the columns and expects it not resized.
    if (static_cast<int>(b.size()) < mv.numVectors())
      throw std::invalid_argument("frach2::KokkosMultiVector MvDot: the result holds " + std::to_string(b.size()) +
                                  " values for " + std::to_string(mv.numVectors()) + " columns");
    const auto d = frach2::detail::kmvDots(mv, A);
    std::copy(d.begin(), d.end(), b.begin());
  }
  static void MvNorm(const MV& mv, std::vector<double>& normvec, NormType type = TwoNorm) {
    if (static_cast<int>(normvec.size()) < mv.numVectors())
      throw std::invalid_argument("frach2::KokkosMultiVector MvNorm: the result holds " +
                                  std::to_string(normvec.size()) + " values for " + std::to_string(mv.numVectors()) +
                                  " columns");
    const auto n = frach2::detail::kmvNorms(mv, type);
    std::copy(n.begin(), n.end(), normvec.begin());  // (not resized, as Belos expects)
  }
  static void SetBlock(const MV& A, const std::vector<int>& index, MV& mv) {
    if (static_cast<int>(index.size()) > A.numVectors())
      throw std::invalid_argument("frach2::KokkosMultiVector SetBlock: more target columns than source columns");
    std::vector<int> first(index.size());
    for (std::size_t j = 0; j < index.size(); ++j) first[j] = static_cast<int>(j);
    const MV src(A, first);
    MV dst(mv, index);
    frach2::detail::kmvAxpby(1.0, src, 0.0, src, dst);
  }
  static void SetBlock(const MV& A, const Teuchos::Range1D& index, MV& mv) { SetBlock(A, indices(index), mv); }
  static void Assign(const MV& A, MV& mv) {
    if (A.numVectors() != mv.numVectors())
      throw std::invalid_argument("frach2::KokkosMultiVector Assign: column counts differ");
    frach2::detail::kmvAxpby(1.0, A, 0.0, A, mv);
  }
  /// Uniform in [-1, 1] from a host generator (the same numbers on every space; Belos uses
  /// random vectors only to start eigen/ortho tests, never in CG or GMRES).
  static void MvRandom(MV& mv) {
    static std::mt19937_64 gen(20261221);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    MV tmp(mv.length(), mv.numVectors());
    auto h = Kokkos::create_mirror_view(tmp.storage());
    for (int j = 0; j < mv.numVectors(); ++j)
      for (std::int64_t i = 0; i < mv.length(); ++i) h(i, j) = U(gen);
    Kokkos::deep_copy(tmp.storage(), h);
    Assign(tmp, mv);
  }
  static void MvInit(MV& mv, const double alpha = 0.0) { frach2::detail::kmvFill(mv, alpha); }
  static void MvPrint(const MV& mv, std::ostream& os) {
    const auto c = frach2::detail::kmvContiguous(mv);
    auto h = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), c);
    os << "frach2::KokkosMultiVector " << mv.length() << " x " << mv.numVectors() << "\n";
    for (std::int64_t i = 0; i < mv.length(); ++i) {
      for (int j = 0; j < mv.numVectors(); ++j) os << (j ? " " : "") << h(i, j);
      os << "\n";
    }
  }

 private:
  static std::vector<int> indices(const Teuchos::Range1D& r) {
    std::vector<int> v(r.size());
    for (int j = 0; j < r.size(); ++j) v[j] = static_cast<int>(r.lbound()) + j;
    return v;
  }
};

template <class MS>
class OperatorTraits<double, frach2::KokkosMultiVector<MS>, frach2::KokkosOperator<MS>> {
  using MV = frach2::KokkosMultiVector<MS>;

 public:
  static void Apply(const frach2::KokkosOperator<MS>& Op, const MV& x, MV& y, ETrans trans = NOTRANS) {
    if (trans != NOTRANS)
      throw std::invalid_argument("frach2::KokkosOperator: only the operator itself is applied (NOTRANS)");
    if (x.numVectors() != y.numVectors())
      throw std::invalid_argument("frach2::KokkosOperator: x has " + std::to_string(x.numVectors()) +
                                  " columns, y " + std::to_string(y.numVectors()));
    const auto xv = frach2::detail::kmvContiguous(x);
    if (y.contiguous()) {
      Op.apply(xv, y.view());
    } else {
      MV t(y.length(), y.numVectors());
      Op.apply(xv, t.view());
      MultiVecTraits<double, MV>::Assign(t, y);
    }
  }
  static bool HasApplyTranspose(const frach2::KokkosOperator<MS>&) { return false; }
};

}  // namespace Belos
