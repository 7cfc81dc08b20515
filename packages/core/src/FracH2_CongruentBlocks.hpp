// FracH2_CongruentBlocks.hpp -- classes of congruent coupling blocks: for a kernel of x - y the
// blocks of translated cluster pairs are the same matrix, so the compression's chunks evaluate
// (and, in the weights, transform) one block per class instead of one per block.
#ifndef FRACH2_CONGRUENT_BLOCKS_HPP
#define FRACH2_CONGRUENT_BLOCKS_HPP

#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include "FracH2_ClusterTree.hpp"
#include "FracH2_CompressWorkspace.hpp"  // i64

namespace frach2 {
namespace detail {
/// Classes of congruent coupling blocks (CompressCore::block_congruence).  For a kernel of
/// x - y (Kernel::is_translation_invariant) and congruent subtrees (congruentNodes: the grids of
/// t and rep(t) are translates), the raw blocks S_ts and S_t's' are the same matrix when
/// rep(t) = rep(t'), rep(s) = rep(s') and the box offsets lo_s - lo_t and lo_s' - lo_t' agree
/// (to CongruenceScale::tol, the tolerance the node classes were formed with): then
/// S_ts = k(g_rep(t) + a_t, g_rep(s) + a_s) depends on a_s - a_t alone.  A chunk of blocks
/// evaluates (and, in the weights, transforms R S R^T) one block per class.  On a uniform grid
/// a level's thousands of coupling blocks fall into a few hundred classes.
class CongruentBlocks {
 public:
  /// rep: congruentNodes(T) (or null: every block is its own class).
  CongruentBlocks(const ClusterTree& T, const std::vector<i64>* rep) : T_(T), rep_(rep), scale_(T) {}
  bool enabled() const { return rep_ != nullptr; }
  /// The class of block (r, s) among those added since clear(), or -1.
  i64 find(i64 r, i64 s) const {
    if (!enabled()) return -1;
    const Key q = key(r, s);
    const auto it = map_.find(hash(q));
    if (it == map_.end()) return -1;
    for (const i64 c : it->second)
      if (same(keys_[c], q)) return c;
    return -1;
  }
  /// Adds (r, s) as a new class (after find gave -1); returns its index.
  i64 add(i64 r, i64 s) {
    if (!enabled()) return classes_++;  // (no keys: nothing is ever looked up)
    keys_.push_back(key(r, s));
    map_[hash(keys_.back())].push_back(classes_);
    return classes_++;
  }
  void clear() {
    map_.clear();
    keys_.clear();
    classes_ = 0;
  }

 private:
  struct Key {
    i64 rep_r = 0, rep_s = 0;
    double delta[3] = {0, 0, 0};
  };
  Key key(i64 r, i64 s) const {
    Key q;
    q.rep_r = rep_ ? (*rep_)[r] : r;
    q.rep_s = rep_ ? (*rep_)[s] : s;
    for (int k = 0; k < T_.dim(); ++k) q.delta[k] = T_.boxLo(s)[k] - T_.boxLo(r)[k];
    return q;
  }
  std::uint64_t hash(const Key& q) const {
    std::uint64_t h = CongruenceScale::mix(CongruenceScale::mix(0, static_cast<std::uint64_t>(q.rep_r)),
                                           static_cast<std::uint64_t>(q.rep_s));
    for (int k = 0; k < T_.dim(); ++k) h = scale_.mix(h, q.delta[k]);
    return h;
  }
  bool same(const Key& a, const Key& b) const {
    if (a.rep_r != b.rep_r || a.rep_s != b.rep_s) return false;
    for (int k = 0; k < T_.dim(); ++k)
      if (!(std::fabs(a.delta[k] - b.delta[k]) <= scale_.tol)) return false;
    return true;
  }
  const ClusterTree& T_;
  const std::vector<i64>* rep_;
  CongruenceScale scale_;
  std::unordered_map<std::uint64_t, std::vector<i64>> map_;
  std::vector<Key> keys_;
  i64 classes_ = 0;
};

}  // namespace detail
}  // namespace frach2

#endif
