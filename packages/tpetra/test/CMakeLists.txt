# packages/tpetra tests: the library's Tpetra API used directly, as a Trilinos application
# would (no frach2 application code): the one-call system factory and the preconditioners
# against dense references (Eigen), on 1 and 2 MPI ranks.
add_executable(tpetra_tests test_fractional_system.cpp test_near_field.cpp test_kernel_operator.cpp ${FRACH2_SOURCE_DIR}/test/test_main.cpp)
target_link_libraries(tpetra_tests PRIVATE frach2_tpetra GTest::gtest)
add_test(NAME tpetra_serial COMMAND tpetra_tests)
if(FRACH2_ENABLE_MPI_TESTS)
  add_test(NAME tpetra_mpi_np2
           COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} 2 ${FRACH2_MPIEXEC_EXTRA_FLAGS}
                   $<TARGET_FILE:tpetra_tests>)
  set_tests_properties(tpetra_mpi_np2 PROPERTIES PROCESSORS 2 TIMEOUT 900
                       ENVIRONMENT "OMPI_MCA_rmaps_base_oversubscribe=1;OPENBLAS_NUM_THREADS=1")
  # The near field and the Ifpack2 / MueLu paths on 3 and 4 ranks too (1-4 ranks in all).
  foreach(np 3 4)
    add_test(NAME tpetra_near_field_np${np}
             COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${np} ${FRACH2_MPIEXEC_EXTRA_FLAGS}
                     $<TARGET_FILE:tpetra_tests> --gtest_filter=NearField.*)
    set_tests_properties(tpetra_near_field_np${np} PROPERTIES PROCESSORS ${np} TIMEOUT 600
                         ENVIRONMENT "OMPI_MCA_rmaps_base_oversubscribe=1;OPENBLAS_NUM_THREADS=1;FRACH2_HOST_THREADS=1")
  endforeach()
endif()

# Belos on the engine's Kokkos Views (FracH2_BelosKokkos.hpp, no Tpetra): Belos' traits tester,
# CG / GMRES against a dense solve.
add_executable(belos_kokkos_tests test_belos_kokkos.cpp ${FRACH2_SOURCE_DIR}/test/test_main.cpp)
target_link_libraries(belos_kokkos_tests PRIVATE frach2_tpetra GTest::gtest)
add_test(NAME belos_kokkos COMMAND belos_kokkos_tests)
