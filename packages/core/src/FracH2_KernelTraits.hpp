// FracH2_KernelTraits.hpp -- what the engine asks of a kernel type (the kernel concept:
// FracH2_Kernels.hpp), and AnyKernel, a kernel of any type behind one type.
#ifndef FRACH2_KERNEL_TRAITS_HPP
#define FRACH2_KERNEL_TRAITS_HPP

#include <memory>
#include <type_traits>
#include <utility>

namespace frach2 {
namespace detail {

/// Kernel::is_symmetric == true: k(x, y) = k(y, x) (then a pair of blocks is stored once).
template <class K, class = void>
struct kernel_is_symmetric : std::false_type {};
template <class K>
struct kernel_is_symmetric<K, std::void_t<decltype(K::is_symmetric)>>
    : std::integral_constant<bool, static_cast<bool>(K::is_symmetric)> {};

/// Kernel::is_translation_invariant == true: k(x, y) depends on x - y alone (then congruent
/// dense blocks may share storage, H2Params::share_congruent_dense, and grids admit the FFT).
template <class K, class = void>
struct kernel_is_translation_invariant : std::false_type {};
template <class K>
struct kernel_is_translation_invariant<K, std::void_t<decltype(K::is_translation_invariant)>>
    : std::integral_constant<bool, static_cast<bool>(K::is_translation_invariant)> {};

/// The same asked of a kernel object: a kernel whose type decides only at run time (AnyKernel)
/// answers through translationInvariant().
template <class K, class = void>
struct kernel_has_runtime_translation_invariance : std::false_type {};
template <class K>
struct kernel_has_runtime_translation_invariance<K, std::void_t<decltype(std::declval<const K&>().translationInvariant())>>
    : std::true_type {};
template <class K>
bool kernelIsTranslationInvariant(const K& k) {
  if constexpr (kernel_has_runtime_translation_invariance<K>::value)
    return k.translationInvariant();
  else
    return kernel_is_translation_invariant<K>::value;
}

}  // namespace detail

/// A kernel of any type behind one type: the library's build and compression are compiled for
/// the DD kernel and for AnyKernel<true> / AnyKernel<false>, so that createKernelOperator of an
/// application's own kernel runs compiled code and the application includes no engine templates.
/// Symmetric is the wrapped kernel's is_symmetric (a compile-time property of the engine's
/// storage); translation invariance is kept at run time.  The wrapped kernel is called through one
/// virtual call per entry (a few ns beside any kernel's evaluation); it must be callable from
/// several threads at once, as for the engine.  Host only.
template <bool Symmetric>
class AnyKernel {
 public:
  static constexpr bool is_symmetric = Symmetric;

  template <class Kernel, class = std::enable_if_t<!std::is_same<std::decay_t<Kernel>, AnyKernel>::value>>
  explicit AnyKernel(const Kernel& k)
      : dim_(k.dim()),
        translation_invariant_(detail::kernelIsTranslationInvariant(k)),
        eval_(std::make_shared<const Model<Kernel>>(k)) {
    static_assert(detail::kernel_is_symmetric<Kernel>::value == Symmetric,
                  "AnyKernel<Symmetric>: Symmetric must be the kernel's is_symmetric");
  }

  int dim() const { return dim_; }
  bool translationInvariant() const { return translation_invariant_; }
  double operator()(const double* x, const double* y) const { return eval_->eval(x, y); }

 private:
  struct Concept {
    virtual ~Concept() = default;
    virtual double eval(const double* x, const double* y) const = 0;
  };
  template <class K>
  struct Model final : Concept {
    explicit Model(const K& kernel) : k(kernel) {}
    double eval(const double* x, const double* y) const override { return k(x, y); }
    K k;
  };
  int dim_;
  bool translation_invariant_;
  std::shared_ptr<const Concept> eval_;
};

/// The AnyKernel a kernel type goes behind.
template <class Kernel>
using AnyKernelFor = AnyKernel<detail::kernel_is_symmetric<Kernel>::value>;

}  // namespace frach2

#endif
