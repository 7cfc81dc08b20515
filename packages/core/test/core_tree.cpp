// core_tree.cpp -- ClusterTree and BlockTree properties, permutation round trip, PNG.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <limits>
#include <set>

#include "FracH2_BlockTree.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_TreePartition.hpp"
#include "core_test_env.hpp"
#include "core_test_utils.hpp"

#ifdef FRACH2_TEST_HAVE_ZLIB
#include <zlib.h>
#endif

using namespace frach2;
using namespace frach2test;

namespace {

void checkTree(const Points& P, std::int64_t leaf) {
  ClusterTreeParams tp;
  tp.leaf_size = leaf;
  ClusterTree T(P.x.data(), P.n, P.dim, tp);
  ASSERT_EQ(T.numPoints(), P.n);
  const int L = T.leafLevel();
  // Permutation is a bijection and iperm its inverse.
  std::vector<char> seen(P.n, 0);
  for (std::int64_t c = 0; c < P.n; ++c) {
    const auto i = T.perm()[c];
    ASSERT_GE(i, 0);
    ASSERT_LT(i, P.n);
    ASSERT_EQ(seen[i], 0) << "input point " << i << " appears twice";
    seen[i] = 1;
    ASSERT_EQ(T.iperm()[i], c);
    for (int k = 0; k < P.dim; ++k) ASSERT_EQ(T.clusterCoords()[c * P.dim + k], P.x[i * P.dim + k]);
  }
  // Root covers everything; children partition the parent; leaves <= leaf size.
  EXPECT_EQ(T.begin(0), 0);
  EXPECT_EQ(T.end(0), P.n);
  for (std::int64_t t = 0; t < T.numNodes(); ++t) {
    EXPECT_LE(T.begin(t), T.end(t));
    if (T.isLeaf(t)) {
      EXPECT_LE(T.size(t), leaf) << "leaf " << t;
      EXPECT_EQ(ClusterTree::levelOf(t), L);
      EXPECT_EQ(T.child(t, 0), -1);
    } else {
      const auto c0 = T.child(t, 0), c1 = T.child(t, 1);
      EXPECT_EQ(T.begin(c0), T.begin(t));
      EXPECT_EQ(T.end(c0), T.begin(c1));
      EXPECT_EQ(T.end(c1), T.end(t));
      EXPECT_EQ(ClusterTree::parent(c0), t);
      EXPECT_EQ(ClusterTree::parent(c1), t);
      // Balanced (the median) unless the split moved beside equal coordinates: then both
      // children fit the capacity that keeps every leaf <= leaf size.
      const std::int64_t cap = leaf * (std::int64_t(1) << (L - ClusterTree::levelOf(c0)));
      if (std::abs(T.size(c0) - T.size(c1)) > 1) {
        EXPECT_LE(T.size(c0), cap) << "node " << c0;
        EXPECT_LE(T.size(c1), cap) << "node " << c1;
      }
      // Nested boxes.
      for (int c = 0; c < 2; ++c)
        for (int k = 0; k < P.dim; ++k) {
          const auto ch = T.child(t, c);
          EXPECT_GE(T.boxLo(ch)[k], T.boxLo(t)[k]);
          EXPECT_LE(T.boxHi(ch)[k], T.boxHi(t)[k]);
        }
    }
    // Points inside the box, box non-degenerate.
    for (std::int64_t c = T.begin(t); c < T.end(t); ++c)
      for (int k = 0; k < P.dim; ++k) {
        EXPECT_GE(T.clusterCoords()[c * P.dim + k], T.boxLo(t)[k]);
        EXPECT_LE(T.clusterCoords()[c * P.dim + k], T.boxHi(t)[k]);
      }
    for (int k = 0; k < P.dim; ++k) EXPECT_GT(T.boxHi(t)[k], T.boxLo(t)[k]);
  }
  // Every point in exactly one leaf: leaf ranges tile [0, N) in order.
  std::int64_t pos = 0;
  for (std::int64_t t = ClusterTree::levelBegin(L); t < ClusterTree::levelEnd(L); ++t) {
    EXPECT_EQ(T.begin(t), pos);
    pos = T.end(t);
  }
  EXPECT_EQ(pos, P.n);
  // Depth: smallest L with ceil(N/2^L) <= leaf.
  EXPECT_LE((P.n + (std::int64_t(1) << L) - 1) >> L, leaf);
  if (L > 0) EXPECT_GT((P.n + (std::int64_t(1) << (L - 1)) - 1) >> (L - 1), leaf);
}

void checkBlocks(const Points& P, std::int64_t leaf, double eta,
                 Admissibility form = Admissibility::EtaTimesDistance, double min_gap = 0.0) {
  ClusterTreeParams tp;
  tp.leaf_size = leaf;
  ClusterTree T(P.x.data(), P.n, P.dim, tp);
  BlockTreeParams bp;
  bp.eta = eta;
  bp.admissibility = form;
  bp.min_gap = min_gap;
  BlockTree B(T, bp);
  const std::int64_t n = P.n;
  std::vector<unsigned char> cover(n * n, 0);
  std::set<std::pair<std::int64_t, std::int64_t>> all;
  auto mark = [&](std::int64_t t, std::int64_t s) {
    for (std::int64_t i = T.begin(t); i < T.end(t); ++i)
      for (std::int64_t j = T.begin(s); j < T.end(s); ++j) ++cover[i * n + j];
    all.insert({t, s});
  };
  for (int l = 0; l < T.numLevels(); ++l) {
    const auto& ptr = B.couplingRowPtr(l);
    const auto& col = B.couplingCol(l);
    ASSERT_EQ(static_cast<std::int64_t>(ptr.size()), ClusterTree::levelSize(l) + 1);
    for (std::int64_t i = 0; i < ClusterTree::levelSize(l); ++i)
      for (auto b = ptr[i]; b < ptr[i + 1]; ++b) {
        const auto t = ClusterTree::levelBegin(l) + i, s = col[b];
        EXPECT_EQ(ClusterTree::levelOf(s), l);
        // Admissibility, recomputed here from the definition.
        double d2 = 0;
        for (int k = 0; k < P.dim; ++k) d2 += std::pow(T.center(t)[k] - T.center(s)[k], 2);
        const double avg = 0.5 * (T.diameter(t) + T.diameter(s));
        if (form == Admissibility::EtaTimesDistance)
          EXPECT_GT(eta * std::sqrt(d2), avg);
        else
          EXPECT_GT(std::sqrt(d2), eta * avg);
        // And the boxes are at least min_gap apart (box-to-box distance).
        double g2 = 0;
        for (int k = 0; k < P.dim; ++k) {
          const double g = std::max({0.0, T.boxLo(s)[k] - T.boxHi(t)[k], T.boxLo(t)[k] - T.boxHi(s)[k]});
          g2 += g * g;
        }
        EXPECT_GE(std::sqrt(g2), min_gap);
        // The parent pair was not admissible (blocks are maximal).
        if (l > 0) EXPECT_FALSE(B.admissible(T, ClusterTree::parent(t), ClusterTree::parent(s)));
        mark(t, s);
      }
  }
  const auto& dptr = B.denseRowPtr();
  const auto& dcol = B.denseCol();
  const int L = T.leafLevel();
  for (std::int64_t i = 0; i + 1 < static_cast<std::int64_t>(dptr.size()); ++i)
    for (auto b = dptr[i]; b < dptr[i + 1]; ++b) {
      const auto t = ClusterTree::levelBegin(L) + i, s = dcol[b];
      EXPECT_TRUE(T.isLeaf(s));
      EXPECT_FALSE(B.admissible(T, t, s));
      mark(t, s);
    }
  for (std::int64_t e = 0; e < n * n; ++e)
    ASSERT_EQ(cover[e], 1) << "entry (" << e / n << "," << e % n << ") covered " << int(cover[e]) << " times";
  // Symmetric structure.
  for (const auto& p : all) EXPECT_TRUE(all.count({p.second, p.first}));
}

}  // namespace

TEST(CoreTree, PropertiesGrid2D) { checkTree(uniformGrid(2, -1, 1, 50), 64); }
TEST(CoreTree, PropertiesGrid1D3D) {
  checkTree(uniformGrid(1, 0, 1, 1000), 64);
  checkTree(uniformGrid(3, -1, 1, 13), 64);
}
TEST(CoreTree, PropertiesIrregular) {
  checkTree(randomCloud(2, 3001, -1, 1), 64);
  checkTree(clusteredCloud(3, 2500), 32);
  checkTree(lineIn2D(777), 16);
  checkTree(diskGrid(1.0, 40), 64);
}
TEST(CoreTree, SmallAndEdgeCases) {
  checkTree(randomCloud(2, 1, -1, 1), 64);      // one point
  checkTree(randomCloud(2, 63, -1, 1), 64);     // smaller than a leaf
  checkTree(randomCloud(2, 65, -1, 1), 64);     // just over one leaf
  checkTree(randomCloud(3, 5, -1, 1), 1);       // leaf size 1 (empty leaves possible)
  checkTree(randomCloud(1, 1000, -1, 1), 7);
  // Duplicated points (but not all identical).
  Points P = randomCloud(2, 300, -1, 1);
  for (std::int64_t i = 0; i < 200; ++i) { P.x[2 * i] = 0.25; P.x[2 * i + 1] = -0.5; }
  checkTree(P, 16);
}

// congruentNodes: every node's representative comes first, is its own representative, and
// its subtree is a translate of the node's (points, boxes, children's classes); a uniform grid
// has few classes per level, a random cloud none shared.
void checkCongruent(const Points& P, std::int64_t leaf, double minSharedFraction, double maxSharedFraction) {
  ClusterTreeParams tp;
  tp.leaf_size = leaf;
  ClusterTree T(P.x.data(), P.n, P.dim, tp);
  const auto rep = congruentNodes(T);
  ASSERT_EQ(static_cast<std::int64_t>(rep.size()), T.numNodes());
  const auto& X = T.clusterCoords();
  const int d = P.dim;
  std::int64_t shared = 0;
  for (std::int64_t t = 0; t < T.numNodes(); ++t) {
    const std::int64_t r = rep[t];
    ASSERT_LE(r, t);
    ASSERT_EQ(rep[r], r);
    ASSERT_EQ(ClusterTree::levelOf(r), ClusterTree::levelOf(t));
    if (r == t) continue;
    ++shared;
    ASSERT_EQ(T.size(r), T.size(t));
    // One shift c for all points of the subtree and for the boxes of every node in it.
    double c[3] = {0, 0, 0};
    for (int k = 0; k < d; ++k) c[k] = X[T.begin(t) * d + k] - X[T.begin(r) * d + k];
    for (std::int64_t p = 0; p < T.size(t); ++p)
      for (int k = 0; k < d; ++k)
        ASSERT_NEAR(X[(T.begin(t) + p) * d + k] - X[(T.begin(r) + p) * d + k], c[k], 1e-12) << t << " " << r;
    std::vector<std::pair<std::int64_t, std::int64_t>> stack{{t, r}};
    while (!stack.empty()) {
      const auto [a, b] = stack.back();
      stack.pop_back();
      for (int k = 0; k < d; ++k) {
        ASSERT_NEAR(T.boxLo(a)[k] - T.boxLo(b)[k], c[k], 1e-12);
        ASSERT_NEAR(T.boxHi(a)[k] - T.boxHi(b)[k], c[k], 1e-12);
      }
      if (!T.isLeaf(a)) stack.push_back({2 * a + 1, 2 * b + 1}), stack.push_back({2 * a + 2, 2 * b + 2});
    }
  }
  const double frac = double(shared) / double(T.numNodes());
  std::printf("congruent nodes: %lld of %lld nodes share (%.1f %%)\n", static_cast<long long>(shared),
              static_cast<long long>(T.numNodes()), 100 * frac);
  EXPECT_GE(frac, minSharedFraction);
  EXPECT_LE(frac, maxSharedFraction);
}

TEST(CoreTree, CongruentNodes) {
  checkCongruent(uniformGrid(2, -1, 1, 128), 64, 0.9, 1.0);  // 2^14 points: whole 8 x 8 leaves
  checkCongruent(uniformGrid(2, -1, 1, 81), 64, 0.5, 1.0);
  checkCongruent(uniformGrid(3, -1, 1, 16), 32, 0.5, 1.0);
  checkCongruent(uniformGrid(1, 0, 1, 1000), 16, 0.5, 1.0);
  checkCongruent(randomCloud(2, 3001, -1, 1), 64, 0.0, 0.0);
  checkCongruent(clusteredCloud(3, 2500), 32, 0.0, 0.0);
}

// The classes of congruent nodes are a property of the grid's shape, not of its coordinates:
// a 129 x 129 grid (spacing extent / 128) has as many classes per level on [-1, 1]^2 (dyadic
// coordinates) as on [-8.9392, 8.9392]^2 (frach2's Case 1 domain) or [0.3, 1.7]^2.  (The
// hash buckets once were exactly 1e-6 x extent wide: 1e6 / 128 = 7812.5 buckets per spacing
// put every other grid point on a bucket boundary, and the rounding of a non-dyadic domain
// sent translates to different buckets -- 90 leaf classes instead of 5 at Nx = 641.)
TEST(CoreTree, CongruenceDoesNotDependOnTheDomain) {
  auto classesPerLevel = [](const Points& P) {
    ClusterTree T(P.x.data(), P.n, P.dim);
    const auto rep = congruentNodes(T);
    std::vector<int> count(T.leafLevel() + 1, 0);
    for (std::int64_t t = 0; t < T.numNodes(); ++t) count[ClusterTree::levelOf(t)] += rep[t] == t ? 1 : 0;
    return count;
  };
  const std::vector<int> dyadic = classesPerLevel(uniformGrid(2, -1, 1, 129));
  EXPECT_LE(dyadic.back(), 8);  // leaves: a handful of rectangle shapes
  for (const auto& [lo, hi] : {std::pair<double, double>{-8.939166702503561, 8.939166702503561}, {0.3, 1.7}})
    EXPECT_EQ(classesPerLevel(uniformGrid(2, lo, hi, 129)), dyadic) << "domain [" << lo << ", " << hi << "]^2";
}

TEST(CoreTree, PermutationRoundTrip) {
  Points P = randomCloud(2, 5000, -1, 1, 11);
  ClusterTree T(P.x.data(), P.n, 2);
  const int nv = 3;
  std::vector<double> v(P.n * nv), c(P.n * nv), back(P.n * nv);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = double(i) * 0.5 - 7.0;
  T.toClusterOrder(v.data(), c.data(), nv);
  for (int k = 0; k < nv; ++k)
    for (std::int64_t q = 0; q < P.n; ++q) ASSERT_EQ(c[k * P.n + q], v[k * P.n + T.perm()[q]]);
  T.toInputOrder(c.data(), back.data(), nv);
  EXPECT_EQ(back, v);
  // Kokkos View constructor gives the same tree.
  Kokkos::View<const double**, Kokkos::LayoutRight, Kokkos::HostSpace> pv(P.x.data(), P.n, 2);
  ClusterTree T2(pv);
  EXPECT_EQ(T2.perm(), T.perm());
}

// The tree split into parts of whole subtrees (the distribution of the distributed operator):
// every point owned once, each part a contiguous run of subtrees of the split level whose points
// are exactly the part's range, balanced within 5 % wherever a level allows it, and ownerOf
// agreeing with the ranges for every node at or below the split.
void checkPartition(const Points& P, std::int64_t leaf, int parts) {
  ClusterTreeParams tp;
  tp.leaf_size = leaf;
  ClusterTree T(P.x.data(), P.n, P.dim, tp);
  const TreePartition part = partitionTree(T, parts);
  SCOPED_TRACE("N = " + std::to_string(P.n) + ", parts = " + std::to_string(parts) + ", level " +
               std::to_string(part.level));
  ASSERT_EQ(part.parts, parts);
  ASSERT_EQ(part.point_begin.size(), static_cast<std::size_t>(parts + 1));
  EXPECT_EQ(part.point_begin.front(), 0);
  EXPECT_EQ(part.point_begin.back(), P.n);
  EXPECT_EQ(part.node_begin.front(), ClusterTree::levelBegin(part.level));
  EXPECT_EQ(part.node_begin.back(), ClusterTree::levelEnd(part.level));
  for (int r = 0; r < parts; ++r) {
    EXPECT_GT(part.numPoints(r), 0);
    EXPECT_LT(part.node_begin[r], part.node_begin[r + 1]);
    // the part's subtrees cover exactly its point range
    EXPECT_EQ(T.begin(part.node_begin[r]), part.point_begin[r]);
    EXPECT_EQ(T.end(part.node_begin[r + 1] - 1), part.point_begin[r + 1]);
  }
  for (std::int64_t node = 0; node < T.numNodes(); ++node) {
    const int owner = part.ownerOf(node);
    if (ClusterTree::levelOf(node) < part.level) {
      EXPECT_EQ(owner, -1);
      continue;
    }
    ASSERT_GE(owner, 0);
    if (T.size(node) == 0) continue;
    EXPECT_GE(T.begin(node), part.point_begin[owner]);
    EXPECT_LE(T.end(node), part.point_begin[owner + 1]);
  }
  if (part.level < T.leafLevel()) EXPECT_LE(part.imbalance(), 1.05);
  std::printf("  N = %lld, %d parts: level %d, imbalance %.4f\n", static_cast<long long>(P.n), parts, part.level,
              part.imbalance());
}

TEST(CoreTree, PartitionIntoWholeSubtrees) {
  for (int parts : {1, 2, 3, 4, 7, 16}) {
    checkPartition(uniformGrid(2, -1, 1, 100), 64, parts);
    checkPartition(clusteredCloud(2, 20000), 64, parts);
  }
  checkPartition(uniformGrid(3, -1, 1, 20), 64, 5);
  // as many parts as leaves: one leaf each
  const Points small = randomCloud(2, 1000, -1, 1);
  ClusterTreeParams tp;
  tp.leaf_size = 64;
  ClusterTree T(small.x.data(), small.n, small.dim, tp);
  const TreePartition all = partitionTree(T, static_cast<int>(T.numLeaves()));
  EXPECT_EQ(all.level, T.leafLevel());
  // bad input names both numbers
  try {
    partitionTree(T, static_cast<int>(T.numLeaves()) + 1);
    ADD_FAILURE() << "more parts than leaves accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(std::to_string(T.numLeaves()) + " leaves"), std::string::npos) << e.what();
  }
  EXPECT_THROW(partitionTree(T, 0), std::invalid_argument);
}

// PartitionRule::AtOrAboveTopCoupling (the split a distributed approximate inverse needs): the
// balanced split where it lies at or above the top coupling level, else the best-balanced split
// of a level at or above it, a valid partition (checkPartition's properties) all the same.
TEST(CoreTree, PartitionAtOrAboveTheTopCouplingLevel) {
  const Points P = uniformGrid(2, -1, 1, 100);
  ClusterTreeParams tp;
  tp.leaf_size = 64;
  ClusterTree T(P.x.data(), P.n, P.dim, tp);
  BlockTreeParams bp;
  bp.eta = 0.8;
  BlockTree B(T, bp);
  const int top = topCouplingLevel(B);
  ASSERT_GT(top, 0);
  for (int l = 0; l < top; ++l) EXPECT_EQ(B.numCoupling(l), 0);
  EXPECT_GT(B.numCoupling(top), 0);
  for (int parts : {1, 2, 3, 4}) {
    const TreePartition balanced = partitionTree(T, parts);
    ASSERT_TRUE(splitsAtOrAboveTopCoupling(T, B, parts)) << parts;
    const TreePartition tp2 = partitionTree(T, B, parts, PartitionRule::AtOrAboveTopCoupling);
    EXPECT_LE(tp2.level, top) << parts;
    EXPECT_EQ(tp2.parts, parts);
    if (balanced.level <= top) {
      EXPECT_EQ(tp2.level, balanced.level);
      EXPECT_EQ(tp2.node_begin, balanced.node_begin);
    }
    // contiguous point ranges of whole subtrees covering every point once
    EXPECT_EQ(tp2.point_begin.front(), 0);
    EXPECT_EQ(tp2.point_begin.back(), T.numPoints());
    for (int r = 0; r < parts; ++r) {
      EXPECT_GT(tp2.numPoints(r), 0);
      EXPECT_EQ(tp2.point_begin[r], T.begin(tp2.node_begin[r]));
    }
    EXPECT_EQ(partitionTree(T, B, parts, PartitionRule::Balanced).level, balanced.level);
  }
  // 3 parts: the balanced split lies deeper; at or above the top level the best is no better
  // than a 2 / 1 / 1 split of 4 nodes or 3 / 3 / 2 of 8
  const TreePartition three = partitionTree(T, B, 3, PartitionRule::AtOrAboveTopCoupling);
  EXPECT_GT(partitionTree(T, 3).level, top);
  EXPECT_LE(three.imbalance(), 1.5 + 1e-12);
  EXPECT_GT(three.imbalance(), 1.0);
  // more parts than the top level's nodes: refused by splitsAtOrAboveTopCoupling, and by name
  const int tooMany = static_cast<int>(ClusterTree::levelSize(top)) + 1;
  EXPECT_FALSE(splitsAtOrAboveTopCoupling(T, B, tooMany));
  try {
    partitionTree(T, B, tooMany, PartitionRule::AtOrAboveTopCoupling);
    ADD_FAILURE() << tooMany << " parts accepted at or above level " << top;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("at or above level " + std::to_string(top)), std::string::npos) << e.what();
  }
}

TEST(CoreBlockTree, TilingAndAdmissibility) {
  checkBlocks(uniformGrid(2, -1, 1, 40), 64, 0.8);
  checkBlocks(uniformGrid(2, -1, 1, 33), 16, 0.8);
  checkBlocks(randomCloud(2, 1500, -1, 1), 32, 0.8);
  checkBlocks(clusteredCloud(3, 1200), 16, 1.5);
  checkBlocks(lineIn2D(1000), 8, 0.5);
  checkBlocks(uniformGrid(1, 0, 1, 1500), 10, 0.8);
  checkBlocks(randomCloud(3, 7, -1, 1), 1, 0.8);
  checkBlocks(randomCloud(2, 50, -1, 1), 64, 0.8);
  // The paper's printed form, too.
  checkBlocks(uniformGrid(2, -1, 1, 40), 16, 0.8, Admissibility::DistanceGreaterEtaDiam);
  checkBlocks(clusteredCloud(2, 1000), 8, 2.0, Admissibility::DistanceGreaterEtaDiam);
}

TEST(CoreBlockTree, AdmissibilityForms) {
  // Two unit boxes side by side with a gap g: centre distance 1 + g, diameters sqrt(2).
  // Form 1 (default): admissible iff eta (1 + g) > sqrt(2); form 2: iff 1 + g > eta sqrt(2).
  Points P;
  P.dim = 2;
  P.n = 4;
  P.x = {0, 0, 0, 1, 2, 0, 2, 1};  // leaves {x=0}, {x=2}: boxes of width ~0 ... use leaf 2
  ClusterTreeParams tp;
  tp.leaf_size = 2;
  ClusterTree T(P.x.data(), 4, 2, tp);
  ASSERT_EQ(T.numLevels(), 2);
  // Leaves are the segments x=0 and x=2 (height 1): dist 2, diameters ~1.
  EXPECT_TRUE(BlockTree::admissible(T, 1, 2, 0.8, Admissibility::EtaTimesDistance));    // 1.6 > 1
  EXPECT_FALSE(BlockTree::admissible(T, 1, 2, 0.4, Admissibility::EtaTimesDistance));   // 0.8 < 1
  EXPECT_TRUE(BlockTree::admissible(T, 1, 2, 0.8, Admissibility::DistanceGreaterEtaDiam));  // 2 > 0.8
  EXPECT_FALSE(BlockTree::admissible(T, 1, 2, 2.5, Admissibility::DistanceGreaterEtaDiam)); // 2 < 2.5
  EXPECT_FALSE(BlockTree::admissible(T, 1, 1, 100.0, Admissibility::EtaTimesDistance));
  // Ties: at eta_tie = avg_diam / dist the condition holds with equality in real
  // arithmetic; an eta a few ulps off the tie (what rounding, or FMA contraction of the
  // distance, can produce) stays inadmissible, a relative 1e-9 beyond it is admissible.
  // Same for the printed form at its tie dist / avg_diam.
  const double dist = std::hypot(T.center(2)[0] - T.center(1)[0], T.center(2)[1] - T.center(1)[1]);
  const double avg_diam = 0.5 * (T.diameter(1) + T.diameter(2));
  const double ulps = 1.0 + 8 * std::numeric_limits<double>::epsilon();
  const double tie1 = avg_diam / dist, tie2 = dist / avg_diam;
  for (const double e : {tie1, tie1 * ulps, tie1 / ulps})
    EXPECT_FALSE(BlockTree::admissible(T, 1, 2, e, Admissibility::EtaTimesDistance)) << e;
  EXPECT_TRUE(BlockTree::admissible(T, 1, 2, tie1 * (1 + 1e-9), Admissibility::EtaTimesDistance));
  for (const double e : {tie2, tie2 * ulps, tie2 / ulps})
    EXPECT_FALSE(BlockTree::admissible(T, 1, 2, e, Admissibility::DistanceGreaterEtaDiam)) << e;
  EXPECT_TRUE(BlockTree::admissible(T, 1, 2, tie2 * (1 - 1e-9), Admissibility::DistanceGreaterEtaDiam));
  // Minimum gap: the boxes are 2 apart (x = 0 and x = 2), so a gap below 2 changes
  // nothing and a gap above 2 makes the pair inadmissible whatever eta says.
  EXPECT_TRUE(BlockTree::admissible(T, 1, 2, 0.8, Admissibility::EtaTimesDistance, 1.99));
  EXPECT_FALSE(BlockTree::admissible(T, 1, 2, 0.8, Admissibility::EtaTimesDistance, 2.01));
  EXPECT_FALSE(BlockTree::admissible(T, 1, 2, 0.1, Admissibility::DistanceGreaterEtaDiam, 2.01));
  EXPECT_TRUE(BlockTree::admissible(T, 1, 2, 0.1, Admissibility::DistanceGreaterEtaDiam, 1.99));
  // A gap tie is inadmissible too, a few ulps either side; a relative 1e-9 below it is not.
  const double gap = T.boxLo(2)[0] - T.boxHi(1)[0];
  for (const double g : {gap, gap * ulps, gap / ulps})
    EXPECT_FALSE(BlockTree::admissible(T, 1, 2, 0.8, Admissibility::EtaTimesDistance, g)) << g;
  EXPECT_TRUE(BlockTree::admissible(T, 1, 2, 0.8, Admissibility::EtaTimesDistance, gap * (1 - 1e-9)));
}

TEST(CoreBlockTree, MinimumGap) {
  // Every admissible pair keeps its bounding boxes at least min_gap apart (checked in
  // checkBlocks from the boxes), the tiling stays exact, and a larger gap only moves
  // blocks from low rank to dense.
  const Points P = uniformGrid(2, -1, 1, 65);
  ClusterTree T(P.x.data(), P.n, 2);
  std::int64_t prevDense = -1;
  for (double gap : {0.0, 2 * P.h, 4 * P.h, 8 * P.h}) {
    checkBlocks(P, 64, 0.8, Admissibility::EtaTimesDistance, gap);
    BlockTreeParams bp;
    bp.min_gap = gap;
    BlockTree B(T, bp);
    EXPECT_EQ(B.minGap(), gap);
    EXPECT_GE(B.numDense(), prevDense) << "gap " << gap;
    if (gap == 8 * P.h) EXPECT_GT(B.numDense(), prevDense) << "a gap of 8h must remove some low-rank pairs";
    std::printf("grid 65x65, gap %.3f: coupling %lld, dense %lld\n", gap, (long long)B.numCouplingTotal(),
                (long long)B.numDense());
    prevDense = B.numDense();
  }
}

TEST(CoreBlockTree, StructureGrid16384) {
  Points P = uniformGrid(2, -1, 1, 128);
  ClusterTree T(P.x.data(), P.n, 2);
  BlockTree B(T);
  EXPECT_EQ(T.numLevels(), 9);  // 16384 / 2^8 = 64
  std::int64_t tot = 0;
  for (int l = 0; l < T.numLevels(); ++l) tot += B.numCoupling(l);
  EXPECT_EQ(tot, B.numCouplingTotal());
  EXPECT_GT(tot, 0);
  EXPECT_EQ(B.numCoupling(0), 0);
  EXPECT_GE(B.numDense(), T.numLeaves());  // at least the diagonal
  EXPECT_GE(B.sparsityConstant(), B.maxCouplingPerRow());
  EXPECT_LE(B.sparsityConstant(), 40);  // bounded sparsity constant on a uniform grid
  std::printf("grid 128x128: coupling %lld, dense %lld, max coupling/row %lld, max dense/row %lld, sparsity %lld\n",
              (long long)tot, (long long)B.numDense(), (long long)B.maxCouplingPerRow(),
              (long long)B.maxDensePerRow(), (long long)B.sparsityConstant());
}

namespace {
std::vector<unsigned char> readFile(const std::string& f) {
  std::ifstream in(f, std::ios::binary);
  return std::vector<unsigned char>(std::istreambuf_iterator<char>(in), {});
}
std::uint32_t be32(const unsigned char* p) {
  return (std::uint32_t(p[0]) << 24) | (std::uint32_t(p[1]) << 16) | (std::uint32_t(p[2]) << 8) | p[3];
}
}  // namespace

TEST(CoreBlockTree, PNG) {
  Points P = uniformGrid(2, -1, 1, 64);
  ClusterTree T(P.x.data(), P.n, 2);
  BlockTree B(T);
  const std::string f = "core_tree_structure.png";
  writeBlockStructurePNG(T, B, f, 512);
  const auto bytes = readFile(f);
  ASSERT_GT(bytes.size(), 33u);
  const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  for (int i = 0; i < 8; ++i) ASSERT_EQ(bytes[i], sig[i]);
  EXPECT_EQ(be32(&bytes[16]), 512u);
  EXPECT_EQ(be32(&bytes[20]), 512u);
#ifdef FRACH2_TEST_HAVE_ZLIB
  // Walk the chunks, check CRCs, inflate IDAT with zlib, check some pixels.
  std::size_t pos = 8;
  std::vector<unsigned char> idat;
  bool iend = false;
  while (pos + 12 <= bytes.size()) {
    const std::uint32_t len = be32(&bytes[pos]);
    const std::string type(bytes.begin() + pos + 4, bytes.begin() + pos + 8);
    const std::uint32_t crc = ::crc32(::crc32(0L, Z_NULL, 0), &bytes[pos + 4], len + 4);
    EXPECT_EQ(crc, be32(&bytes[pos + 8 + len])) << type;
    if (type == "IDAT") idat.insert(idat.end(), bytes.begin() + pos + 8, bytes.begin() + pos + 8 + len);
    if (type == "IEND") iend = true;
    pos += 12 + len;
  }
  EXPECT_TRUE(iend);
  uLongf rawlen = 512 * (512 * 3 + 1);
  std::vector<unsigned char> raw(rawlen);
  ASSERT_EQ(::uncompress(raw.data(), &rawlen, idat.data(), idat.size()), Z_OK);
  ASSERT_EQ(rawlen, 512u * (512 * 3 + 1));
  // Pixel (1,1) lies in a diagonal dense block: red.
  const unsigned char* px = &raw[1 * (512 * 3 + 1) + 1 + 3 * 1];
  EXPECT_EQ(px[0], 210);
  EXPECT_EQ(px[1], 40);
  // No white pixel: the blocks tile the matrix.
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 512; ++x) {
      const unsigned char* q = &raw[y * (512 * 3 + 1) + 1 + 3 * x];
      ASSERT_FALSE(q[0] == 255 && q[1] == 255 && q[2] == 255) << "untiled pixel " << x << "," << y;
    }
#endif
  EXPECT_THROW(writeBlockStructurePNG(T, B, "/nonexistent-dir/x.png"), std::runtime_error);
}
