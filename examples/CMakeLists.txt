# Example programs a Trilinos user would copy (they use only installed FracH2 headers).
add_executable(fractional_poisson fractional_poisson.cpp)
target_link_libraries(fractional_poisson PRIVATE frach2_tpetra)
if(FRACH2_ENABLE_TESTS)
  # Nx = 41, alpha = 1.5 against the dense discrete solution's u(0)
  # (reference/case2_dense_summary.csv, nodal grid): exit 0 only if within 1e-4.
  add_test(NAME example_fractional_poisson COMMAND fractional_poisson 41 1.5 H2 -2.140828356970690e-01)
  add_test(NAME example_fractional_poisson_dense COMMAND fractional_poisson 21 1.5 Dense)
  set_tests_properties(example_fractional_poisson_dense PROPERTIES PASS_REGULAR_EXPRESSION "CG converged in")
endif()
