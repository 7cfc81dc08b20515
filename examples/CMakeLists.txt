# Example programs a Trilinos user would copy (they use only installed FracH2 headers).
add_executable(fractional_poisson fractional_poisson.cpp)
target_link_libraries(fractional_poisson PRIVATE frach2_tpetra)
if(FRACH2_ENABLE_TESTS)
  add_test(NAME example_fractional_poisson COMMAND fractional_poisson 21 1.5 H2)
  set_tests_properties(example_fractional_poisson PROPERTIES PASS_REGULAR_EXPRESSION "converged in")
endif()
