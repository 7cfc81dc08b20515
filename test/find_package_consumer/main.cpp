// Builds the dense DD operator for a small grid through an installed FracH2 and
// checks one entry against the kernel evaluated directly.
#include <FracH2_DenseOperator_decl.hpp>
#include <FracH2_Kernels.hpp>
#include <FracH2_ParticleSet.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>

#include <cmath>
#include <iostream>

int main(int argc, char** argv) {
  Tpetra::ScopeGuard guard(&argc, &argv);
  int rc = 0;
  {
    auto comm = Tpetra::getDefaultComm();
    const auto ps = frach2::makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {11, 11, 1});
    const frach2::DDKernel<> k(2, 1.5, 2 * ps.spacing);
    auto map = Teuchos::rcp(new frach2::map_type(ps.size(), 0, comm));
    frach2::DenseOperator<double, int, long long, frach2::Node> A(map, [&](long long i, double* row) {
      for (long long j = 0; j < ps.size(); ++j)
        row[j] = k(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
    });
    const long long g = map->getGlobalElement(0);
    const double expect = k(&ps.coords[2 * g], &ps.coords[2 * 5]) * ps.volumes[5];
    const double got = A.localEntry(0, 5);
    std::cout << "A(" << g << ",5) = " << got << " (expected " << expect << ")\n";
    rc = std::abs(got - expect) <= 1e-14 * std::abs(expect) ? 0 : 1;
  }
  return rc;
}
