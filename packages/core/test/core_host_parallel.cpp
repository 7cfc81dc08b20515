// core_host_parallel.cpp -- hostParallelFor on the persistent host thread pool: every index
// once, exceptions carried to the caller, nested and concurrent loops, and workers (with
// their thread_local scratch) kept across loops rather than started per call.
#include <gtest/gtest.h>

#include <atomic>
#include <numeric>
#include <stdexcept>
#include <thread>
#include <vector>

#include "FracH2_HostParallel.hpp"

using frach2::detail::hostParallelFor;
using frach2::detail::hostThreads;

namespace {

std::atomic<int> g_scratch_made(0);

/// Stands for the compression's per-thread scratch: counts how often a thread had to make it.
struct Scratch {
  Scratch() { ++g_scratch_made; }
  std::vector<double> buf = std::vector<double>(64);
};

void checkEveryIndexOnce(std::int64_t b, std::int64_t e) {
  std::vector<std::atomic<int>> hits(static_cast<std::size_t>(e - b));
  for (auto& h : hits) h = 0;
  hostParallelFor(b, e, [&](std::int64_t i) { ++hits[static_cast<std::size_t>(i - b)]; });
  for (std::int64_t i = b; i < e; ++i) ASSERT_EQ(hits[static_cast<std::size_t>(i - b)], 1) << i;
}

}  // namespace

TEST(HostParallel, EveryIndexOnce) {
  ASSERT_GE(hostThreads(), 2) << "run with FRACH2_HOST_THREADS >= 2 (set by the test's ctest entry)";
  checkEveryIndexOnce(0, 0);
  checkEveryIndexOnce(5, 6);
  checkEveryIndexOnce(-7, 3);
  checkEveryIndexOnce(0, 100003);
}

TEST(HostParallel, WorkersPersistAcrossLoops) {
  // 200 loops: with threads started per call every loop's helpers make their scratch anew
  // (>= 200 constructions); with the pool each thread makes it once.
  frach2::detail::hostThreadPoolWorkers();  // started (if this test runs alone)
  const int before = frach2::detail::hostThreadsStarted();
  std::atomic<long> sum(0);
  for (int rep = 0; rep < 200; ++rep) {
    hostParallelFor(0, 64, [&](std::int64_t i) {
      thread_local Scratch s;
      s.buf[0] += 1.0;
      sum += i;
      // Long enough per index that the helpers take part in every loop.
      volatile double x = 0;
      for (int k = 0; k < 2000; ++k) x = x + 1e-9 * k;
    });
  }
  EXPECT_EQ(sum.load(), 200L * 63 * 64 / 2);
  EXPECT_LE(g_scratch_made.load(), hostThreads()) << "per-thread scratch was rebuilt across loops";
  EXPECT_EQ(frach2::detail::hostThreadsStarted(), before) << "threads were started after the first loop";
  EXPECT_EQ(frach2::detail::hostThreadPoolWorkers(), hostThreads() - 1);
}

TEST(HostParallel, ExceptionReachesCallerAndPoolStaysUsable) {
  EXPECT_THROW(hostParallelFor(0, 1000,
                               [](std::int64_t i) {
                                 if (i == 517) throw std::runtime_error("index 517");
                               }),
               std::runtime_error);
  checkEveryIndexOnce(0, 5000);
}

TEST(HostParallel, NestedLoopsRunWithoutDeadlock) {
  std::vector<long> rows(50, 0);
  hostParallelFor(0, 50, [&](std::int64_t r) {
    std::atomic<long> s(0);
    hostParallelFor(0, 1000, [&](std::int64_t c) { s += c; });
    rows[static_cast<std::size_t>(r)] = s;
  });
  for (long v : rows) EXPECT_EQ(v, 999L * 1000 / 2);
}

TEST(HostParallel, ConcurrentCallersBothComplete) {
  // Two user threads share the pool: one holds it, the other runs its loop itself.
  std::atomic<long> a(0), b(0);
  std::thread t1([&] {
    for (int rep = 0; rep < 50; ++rep) hostParallelFor(0, 997, [&](std::int64_t i) { a += i; });
  });
  std::thread t2([&] {
    for (int rep = 0; rep < 50; ++rep) hostParallelFor(0, 991, [&](std::int64_t i) { b += i; });
  });
  t1.join();
  t2.join();
  EXPECT_EQ(a.load(), 50L * 996 * 997 / 2);
  EXPECT_EQ(b.load(), 50L * 990 * 991 / 2);
}
