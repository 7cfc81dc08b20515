// Which Kokkos 3.4 launch reaches the card's bandwidth?  The STREAM triad a = b + 3 c over three
// 1.5 GiB Views with RangePolicy over 64-bit and 32-bit indices, with LaunchBounds, and as a
// TeamPolicy grid-stride loop; GB/s, median of 10 (stream_probe.cu: the plain CUDA reference).
#include <Kokkos_Core.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

template <class F>
double rate(F f, double bytes) {
  std::vector<double> t;
  for (int r = 0; r < 11; ++r) {
    Kokkos::fence();
    const auto t0 = std::chrono::steady_clock::now();
    f();
    Kokkos::fence();
    if (r) t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(t.begin(), t.end());
  return bytes / t[t.size() / 2] / 1e9;
}

int main(int argc, char** argv) {
  Kokkos::initialize(argc, argv);
  {
    using Exec = Kokkos::DefaultExecutionSpace;
    const long n = 3L * (1L << 30) / 16;
    Kokkos::View<double*> a("a", n), b("b", n), c("c", n);
    Kokkos::deep_copy(b, 1.0);
    Kokkos::deep_copy(c, 2.0);
    const double bytes = 24.0 * n;
    std::printf("range<int64>:        %7.1f GB/s\n", rate([&] {
      Kokkos::parallel_for("t64", Kokkos::RangePolicy<Exec, Kokkos::IndexType<std::int64_t>>(0, n),
                           KOKKOS_LAMBDA(const std::int64_t i) { a(i) = b(i) + 3.0 * c(i); });
    }, bytes));
    std::printf("range<int>:          %7.1f GB/s\n", rate([&] {
      Kokkos::parallel_for("t32", Kokkos::RangePolicy<Exec, Kokkos::IndexType<int>>(0, int(n)),
                           KOKKOS_LAMBDA(const int i) { a(i) = b(i) + 3.0 * c(i); });
    }, bytes));
    std::printf("range<int64> LB1024: %7.1f GB/s\n", rate([&] {
      Kokkos::parallel_for("t64lb",
                           Kokkos::RangePolicy<Exec, Kokkos::IndexType<std::int64_t>, Kokkos::LaunchBounds<1024, 1>>(0, n),
                           KOKKOS_LAMBDA(const std::int64_t i) { a(i) = b(i) + 3.0 * c(i); });
    }, bytes));
    const double* bp = b.data();
    const double* cp = c.data();
    double* ap = a.data();
    std::printf("range<int64> raw:    %7.1f GB/s\n", rate([&] {
      Kokkos::parallel_for("t64raw", Kokkos::RangePolicy<Exec, Kokkos::IndexType<std::int64_t>>(0, n),
                           KOKKOS_LAMBDA(const std::int64_t i) { ap[i] = bp[i] + 3.0 * cp[i]; });
    }, bytes));
    using Team = Kokkos::TeamPolicy<Exec>;
    const int league = 132 * 4;
    std::printf("team grid-stride:    %7.1f GB/s\n", rate([&] {
      Kokkos::parallel_for("tteam", Team(league, 1024), KOKKOS_LAMBDA(const Team::member_type& m) {
        const long stride = long(m.league_size()) * m.team_size();
        for (long i = long(m.league_rank()) * m.team_size() + m.team_rank(); i < n; i += stride) ap[i] = bp[i] + 3.0 * cp[i];
      });
    }, bytes));
  }
  Kokkos::finalize();
  std::printf("kokkos_triad_probe: OK\n");
  return 0;
}
