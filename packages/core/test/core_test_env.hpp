// core_test_env.hpp -- Kokkos initialise/finalise around all tests of one executable.
// Include in exactly one translation unit per test executable.
#ifndef FRACH2_CORE_TEST_ENV_HPP
#define FRACH2_CORE_TEST_ENV_HPP

#include <gtest/gtest.h>

#include <Kokkos_Core.hpp>

namespace frach2test {
class KokkosEnvironment : public ::testing::Environment {
 public:
  void SetUp() override {
    if (!Kokkos::is_initialized()) Kokkos::initialize();
  }
  void TearDown() override {
    if (Kokkos::is_initialized()) Kokkos::finalize();
  }
};
static ::testing::Environment* const kokkos_env =
    ::testing::AddGlobalTestEnvironment(new KokkosEnvironment);
}  // namespace frach2test

#endif
