# Example programs a Trilinos user would copy (they use only installed FracH2 headers).
add_executable(fractional_poisson fractional_poisson.cpp)
target_link_libraries(fractional_poisson PRIVATE frach2_tpetra)
if(FRACH2_ENABLE_TESTS)
  # Nx = 41, alpha = 1.5 against the dense discrete solution's u(0)
  # (reference/case2_dense_summary.csv, nodal grid): exit 0 only if within 1e-4.
  add_test(NAME example_fractional_poisson COMMAND fractional_poisson 41 1.5 H2 -2.140828356970690e-01)
  add_test(NAME example_fractional_poisson_dense COMMAND fractional_poisson 21 1.5 Dense)
  set_tests_properties(example_fractional_poisson_dense PROPERTIES PASS_REGULAR_EXPRESSION "CG converged in")
  # The library's own stages: a failure on one rank (FRACH2_TEST_FAIL) stops both ranks, naming it.
  if(FRACH2_ENABLE_MPI_TESTS)
    foreach(stage compression block-jacobi preconditioner-choice)
      add_test(NAME example_fractional_poisson_fault_${stage}_np2
               COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:fractional_poisson> "-DARGS=21;1.5;H2"
                       -DSTAGE=${stage} -DRANK=1 -DLIMIT=60
                       -DWORKDIR=${CMAKE_CURRENT_BINARY_DIR}/fault_${stage}
                       "-DMPIEXEC=${MPIEXEC_EXECUTABLE};${MPIEXEC_NUMPROC_FLAG};2;${FRACH2_MPIEXEC_EXTRA_FLAGS}"
                       -P ${FRACH2_SOURCE_DIR}/test/expect_fault.cmake)
      set_tests_properties(example_fractional_poisson_fault_${stage}_np2 PROPERTIES PROCESSORS 2 TIMEOUT 90
                           ENVIRONMENT "OMPI_MCA_rmaps_base_oversubscribe=1;FRACH2_HOST_THREADS=1")
    endforeach()
  endif()
endif()
