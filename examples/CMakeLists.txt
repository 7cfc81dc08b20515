# Example programs a Trilinos user would copy (they use only installed FracH2 headers).
foreach(example fractional_poisson implicit_diffusion custom_kernel distributed)
  add_executable(${example} ${example}.cpp)
  target_link_libraries(${example} PRIVATE frach2_tpetra)
endforeach()
if(FRACH2_ENABLE_TESTS)
  # Nx = 41, alpha = 1.5 against the dense discrete solution's u(0)
  # (reference/case2_dense_summary.csv, nodal grid): exit 0 only if within 1e-4.
  add_test(NAME example_fractional_poisson COMMAND fractional_poisson 41 1.5 H2 -2.140828356970690e-01)
  add_test(NAME example_fractional_poisson_dense COMMAND fractional_poisson 41 1.5 Dense -2.140828356970690e-01)
  # Crank-Nicolson steps with one approximate inverse, checked against frach2's explicit RK4 run
  # of the same problem (its profile along y = 0; the dense operator): within 1e-4.
  add_test(NAME example_implicit_diffusion_reference
           COMMAND frach2 ${FRACH2_SOURCE_DIR}/xml-params/case1-transient.xml --set Discretization/Nx=41
                   --set "Output/Profile file=${CMAKE_CURRENT_BINARY_DIR}/implicit_diffusion_rk4.csv"
                   --set "Output/Summary file=" --set "Output/VTK file=" --set "Output/PNG file=")
  set_tests_properties(example_implicit_diffusion_reference PROPERTIES FIXTURES_SETUP implicit_diffusion_rk4)
  add_test(NAME example_implicit_diffusion
           COMMAND implicit_diffusion 41 1.5 0.01 ${CMAKE_CURRENT_BINARY_DIR}/implicit_diffusion_rk4.csv)
  set_tests_properties(example_implicit_diffusion PROPERTIES FIXTURES_REQUIRED implicit_diffusion_rk4)
  # A user's kernel (Matern-3/2 with a nugget) on scattered points from a CSV file, Block GMRES
  # with four right-hand sides; the product and the residual checked by direct kernel sums.
  add_test(NAME example_custom_kernel
           COMMAND custom_kernel ${CMAKE_CURRENT_SOURCE_DIR}/data/scattered_points.csv 0.1 0.1)
  set_tests_properties(example_custom_kernel PROPERTIES PASS_REGULAR_EXPRESSION "custom_kernel: passed")
  # The tree map on 1 and 2 ranks: each rank its part; the answer equal to rank 0's solve alone.
  add_test(NAME example_distributed COMMAND distributed 41 1.5)
  set_tests_properties(example_distributed PROPERTIES PASS_REGULAR_EXPRESSION "within 1e-8")
  if(FRACH2_ENABLE_MPI_TESTS)
    add_test(NAME example_distributed_np2
             COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} 2 ${FRACH2_MPIEXEC_EXTRA_FLAGS}
                     $<TARGET_FILE:distributed> 41 1.5)
    set_tests_properties(example_distributed_np2 PROPERTIES PROCESSORS 2 TIMEOUT 120
                         PASS_REGULAR_EXPRESSION "within 1e-8"
                         ENVIRONMENT "OMPI_MCA_rmaps_base_oversubscribe=1;FRACH2_HOST_THREADS=1")
  endif()
  # The library's own stages: a failure on one rank (FRACH2_TEST_FAIL) stops both ranks, naming it.
  if(FRACH2_ENABLE_MPI_TESTS)
    foreach(stage compression block-jacobi circulant preconditioner-choice)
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
