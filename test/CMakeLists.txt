# Integration tests: the frach2 application end to end, the Tpetra adapters on 1 and
# 2 MPI ranks, bad input through the command line, and find_package(FracH2) from an
# outside project against the install tree.

# --- in-process tests of the application and the adapters (GoogleTest + MPI) -------
add_executable(test_app test_app.cpp test_heat_map.cpp test_parameters.cpp test_h2_operator.cpp test_distributed_h2.cpp test_approximate_inverse.cpp test_fft_operator.cpp test_main.cpp)
target_link_libraries(test_app PRIVATE frach2_app GTest::gtest)
target_compile_definitions(test_app PRIVATE FRACH2_REFERENCE_DIR="${FRACH2_REFERENCE_DIR}" FRACH2_SOURCE_DIR="${FRACH2_SOURCE_DIR}")
add_test(NAME app_serial COMMAND test_app)
if(FRACH2_ENABLE_MPI_TESTS)
  foreach(np 1 2)
    add_test(NAME app_mpi_np${np}
             COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${np} ${FRACH2_MPIEXEC_EXTRA_FLAGS}
                     $<TARGET_FILE:test_app> --gtest_filter=*Mpi*:Case2Steady41.ReproducesDenseReferenceOrigin:*Transient*)
    set_tests_properties(app_mpi_np${np} PROPERTIES PROCESSORS ${np} ENVIRONMENT "OMPI_MCA_rmaps_base_oversubscribe=1;OPENBLAS_NUM_THREADS=1")
  endforeach()
  # The distributed operator and the distributed inverse on 3 and 4 ranks as well
  # (oversubscribed on a 2-core machine).
  foreach(np 3 4)
    add_test(NAME app_distributed_np${np}
             COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${np} ${FRACH2_MPIEXEC_EXTRA_FLAGS}
                     $<TARGET_FILE:test_app> --gtest_filter=*DistributedH2OperatorMpi*:*TreeMap*:ApproximateInverseMpi.AppliesTheSameOnAnyNumberOfRanks:ApproximateInverseMpi.BuiltDistributedMatchesTheOneRankBuild)
    set_tests_properties(app_distributed_np${np} PROPERTIES PROCESSORS ${np} ENVIRONMENT "OMPI_MCA_rmaps_base_oversubscribe=1;OPENBLAS_NUM_THREADS=1;FRACH2_HOST_THREADS=1")
  endforeach()
endif()

# --- the frach2 command line: bad input gives one clear line, exit != 0, no files ----
set(FRACH2_BAD_INPUT_DIR ${CMAKE_CURRENT_SOURCE_DIR}/bad-input)
function(frach2_expect_failure name regex)
  add_test(NAME cli_${name}
           COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:frach2> "-DARGS=${ARGN}" "-DREGEX=${regex}"
                   -DWORKDIR=${CMAKE_CURRENT_BINARY_DIR}/cli_${name} -DMPIEXEC=
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_failure.cmake)
  if(FRACH2_ENABLE_MPI_TESTS)
    add_test(NAME cli_${name}_np2
             COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:frach2> "-DARGS=${ARGN}" "-DREGEX=${regex}"
                     -DWORKDIR=${CMAKE_CURRENT_BINARY_DIR}/cli_${name}_np2
                     "-DMPIEXEC=${MPIEXEC_EXECUTABLE};${MPIEXEC_NUMPROC_FLAG};2;${FRACH2_MPIEXEC_EXTRA_FLAGS}"
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_failure.cmake)
    set_tests_properties(cli_${name}_np2 PROPERTIES PROCESSORS 2 TIMEOUT 120)  # a hang fails, not blocks
  endif()
endfunction()
# Stand-ins for a CUDA operator library of another API / without a version (bad-input cases).
add_library(frach2_fake_device_other_api MODULE fake_device_library.cpp)
add_library(frach2_fake_device_no_version MODULE fake_device_library.cpp)
target_compile_definitions(frach2_fake_device_no_version PRIVATE FAKE_NO_VERSION)
set_target_properties(frach2_fake_device_other_api frach2_fake_device_no_version PROPERTIES PREFIX "lib")
include(${CMAKE_CURRENT_SOURCE_DIR}/bad-input/cases.cmake)

# --- a failure on one rank inside a collective step stops every rank (FRACH2_TEST_FAIL) ------
if(FRACH2_ENABLE_MPI_TESTS)
  set(_fault_common "--set;Discretization/Nx=21;--set;Operator/Type=H2;--set;Output/VTK file=;--set;Output/PNG file=")
  foreach(np 2 3)
    foreach(case "compression|Block Jacobi" "block-jacobi|Block Jacobi" "near-field|Ifpack2"
                 "inverse|Approximate inverse" "hierarchical-factorization|Hierarchical factorization"
                 "skeleton-factorization|Skeleton factorization"
                 "solve|Block Jacobi" "output|Block Jacobi")
      string(REPLACE "|" ";" parts "${case}")
      list(GET parts 0 stage)
      list(GET parts 1 pc)
      math(EXPR rank "${np} - 1")
      add_test(NAME cli_fault_${stage}_np${np}
               COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:frach2>
                       "-DARGS=${_fault_common};--set;Case 2 steady/Preconditioner=${pc}"
                       -DSTAGE=${stage} -DRANK=${rank} -DLIMIT=60
                       -DWORKDIR=${CMAKE_CURRENT_BINARY_DIR}/cli_fault_${stage}_np${np}
                       "-DMPIEXEC=${MPIEXEC_EXECUTABLE};${MPIEXEC_NUMPROC_FLAG};${np};${FRACH2_MPIEXEC_EXTRA_FLAGS}"
                       -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_fault.cmake)
      set_tests_properties(cli_fault_${stage}_np${np} PROPERTIES PROCESSORS ${np} TIMEOUT 90
                           ENVIRONMENT "OMPI_MCA_rmaps_base_oversubscribe=1;FRACH2_HOST_THREADS=1")
    endforeach()
  endforeach()
endif()

# The paper driver's small configuration (scripts/paper/paper.py --quick): Case 1 at
# Nx = 41, 81, dense and H2, three alpha; the dense L1 errors against
# case1_dense_reference.csv (1e-6) and H2 within 1e-5 of them; Case 2 at Nx = 41 (25,600
# pseudo-transient steps, settled and within 1e-2 of the steady reference, and the steady
# solve, three alpha), the steady u(0) against
# case2_dense_summary.csv (1e-4); Case 1 in 3D at Nx = 9, 13 (H2 within 1e-6 of dense, the L1
# error against the analytic solution falling with Nx).  Exit code 1 if any check fails.
find_package(Python3 COMPONENTS Interpreter QUIET)
if(Python3_Interpreter_FOUND)
  add_test(NAME paper_quick
           COMMAND ${Python3_EXECUTABLE} ${FRACH2_SOURCE_DIR}/scripts/paper/paper.py all 3d --quick --fresh
                   --out ${CMAKE_CURRENT_BINARY_DIR}/paper-quick --frach2 $<TARGET_FILE:frach2>
                   --check ${FRACH2_SOURCE_DIR}/test/reference/case1_dense_reference.csv
                   --check-case2 ${FRACH2_SOURCE_DIR}/test/reference/case2_dense_summary.csv)
  set_tests_properties(paper_quick PROPERTIES TIMEOUT 900 LABELS app)
  # Figs. 8 / 9 of the paper (the approximate inverse on a 2D grid) at N = 4,096: both sigma
  # converge to an inverse with ||At X - I|| < 1 that beats the diagonal in CG, figures written.
  if(TARGET frach2_bench_inverse)
    add_test(NAME paper_fig8_9_quick
             COMMAND ${Python3_EXECUTABLE} ${FRACH2_SOURCE_DIR}/scripts/paper/fig8_9.py --quick --fresh --check
                     --bench $<TARGET_FILE:frach2_bench_inverse> --out ${CMAKE_CURRENT_BINARY_DIR}/fig8_9-quick)
    set_tests_properties(paper_fig8_9_quick PROPERTIES TIMEOUT 600 LABELS app)
  endif()
endif()
function(frach2_xml_run stem)
  cmake_parse_arguments(ARG "" "SETS;EXPECT;SECOND_SETS;SECOND_KEY;SECOND_DIGITS;SECOND_EXPECT;NAME" "" ${ARGN})
  if(NOT ARG_NAME)
    set(ARG_NAME ${stem})
  endif()
  add_test(NAME xml_run_${ARG_NAME}
           COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:frach2> -DXML=${FRACH2_SOURCE_DIR}/xml-params/${stem}.xml
                   -DWORKDIR=${CMAKE_CURRENT_BINARY_DIR}/xml_run_${ARG_NAME} "-DSETS=${ARG_SETS}" "-DEXPECT=${ARG_EXPECT}"
                   "-DSECOND_SETS=${ARG_SECOND_SETS}" "-DSECOND_KEY=${ARG_SECOND_KEY}"
                   "-DSECOND_DIGITS=${ARG_SECOND_DIGITS}" "-DSECOND_EXPECT=${ARG_SECOND_EXPECT}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/run_xml.cmake)
endfunction()
# Case 1, alpha 1.5, Nx 41, RK4 dt 0.01: the L1 error (21) and u(0, t_f) of
# case1_dense_reference.csv (0.139902938008, 0.10588957329)
frach2_xml_run(case1-transient SETS "Discretization/Nx=41" EXPECT "l1_error=0.1399029380|u_origin=0.105889573")
# Case 2 steady, alpha 1.5, Nx 41, dense: u(0) of case2_dense_summary.csv (-0.214082835697)
frach2_xml_run(case2-steady SETS "Discretization/Nx=41" EXPECT "u_origin=-0.21408283")
# Case 2 transient to t = 1 (400 steps): u(0, 1) of the exact solution (-0.1053260, from A's
# eigendecomposition in test Case2Transient.ExplicitEulerConvergesToTheExactSolution) to Explicit
# Euler's first-order error at dt = 2.5e-3 (6e-4 relative); the dense and the H2 operator agree to 6 digits
frach2_xml_run(case2-transient SETS "Discretization/Nx=21|Case 2 transient/Final time=1" EXPECT "steps=400|u_origin=-0.1053"
               SECOND_SETS "Operator/Type=H2" SECOND_KEY u_origin SECOND_DIGITS 9)
# Disk, steady: u(0) of a dense LU solve (-0.0836572177, test DiskSteady.MatchesADenseDirectSolve
# computes it from the kernel alone); the H2 operator (steady accuracy rule) agrees to 1e-4
frach2_xml_run(disk-steady SETS "Discretization/Nx=31" EXPECT "converged=ON|u_origin=-0.08365721"
               SECOND_SETS "Operator/Type=H2" SECOND_KEY u_origin SECOND_DIGITS 7)
# Execution space = Cuda through the device-library path (dlopen, the arrays, the rebuilt matrix,
# the copies), with the library's source built against this host Kokkos (no GPU here; the CUDA
# build of the same source runs on the GPU machine: scripts/gpu/run-frach2.sh): u(0) equal to the
# host apply's to 14 digits, and the summary says where it ran.
frach2_xml_run(case2-steady NAME case2-steady-device-library
               SETS "Discretization/Nx=41|Operator/Type=H2" EXPECT "u_origin=-0.214082"
               SECOND_SETS "Operator/H2/Execution space=Cuda|Operator/H2/Device library=$<TARGET_FILE:frach2_host_device_library>"
               SECOND_KEY u_origin SECOND_DIGITS 16 SECOND_EXPECT "operator_details.execution_space=Cuda")
# ... and the approximate inverse (it follows Operator/H2/Execution space) applied there too.
frach2_xml_run(case2-steady NAME case2-steady-inverse-device-library
               SETS "Discretization/Nx=41|Operator/Type=H2|Case 2 steady/Preconditioner=Approximate inverse"
               EXPECT "u_origin=-0.214082"
               SECOND_SETS "Operator/H2/Execution space=Cuda|Operator/H2/Device library=$<TARGET_FILE:frach2_host_device_library>"
               SECOND_KEY u_origin SECOND_DIGITS 16
               SECOND_EXPECT "operator_details.execution_space=Cuda|approximate_inverse.execution_space=Cuda")
# ... and the hierarchical factorization: u(0) of the dense solve, nothing at the rank cap.
frach2_xml_run(case2-steady NAME case2-steady-hierarchical-factorization
               SETS "Discretization/Nx=41|Operator/Type=H2|Case 2 steady/Preconditioner=Hierarchical factorization"
               EXPECT "u_origin=-0.214082|hierarchical_factorization.capped_blocks=0|converged=ON")
# ... and the skeleton factorization: u(0) of the dense solve, no pivot block repaired.
frach2_xml_run(case2-steady NAME case2-steady-skeleton-factorization
               SETS "Discretization/Nx=41|Operator/Type=H2|Case 2 steady/Preconditioner=Skeleton factorization"
               EXPECT "u_origin=-0.214082|skeleton_factorization.repaired_pivots=0|converged=ON")
# Operator/H2/Compression weights: the QR and the Gram weights (Auto's choice at this eps, 1e-6)
# give the same run to 9 digits of u(0), and the summary says which ran.
frach2_xml_run(case1-transient NAME case1-transient-weights
               SETS "Discretization/Nx=41|Operator/Type=H2|Operator/H2/Compression weights=QR" EXPECT "l1_error=0.13990"
               SECOND_SETS "Operator/H2/Compression weights=Auto" SECOND_KEY u_origin SECOND_DIGITS 11
               SECOND_EXPECT "operator_details.compression.weights=Gram")
# Operator check: the dense operator against the direct sum (rounding only)
frach2_xml_run(operator-check SETS "Discretization/Nx=32" EXPECT "relative_error~e-1[3-9]$")
# Every shipped XML file has its run with checked numbers above (a new file without one is a
# configure error: parsing alone checks no number).
file(GLOB FRACH2_XML_FILES ${FRACH2_SOURCE_DIR}/xml-params/*.xml)
foreach(xml ${FRACH2_XML_FILES})
  get_filename_component(stem ${xml} NAME_WE)
  if(NOT TEST xml_run_${stem})
    message(FATAL_ERROR "xml-params/${stem}.xml has no frach2_xml_run test in test/CMakeLists.txt: add one that "
                        "runs it at a small size and checks its numbers against an independent reference")
  endif()
endforeach()

# --- frach2 --help prints frach2's usage first (not Kokkos' help) ------------------------
add_test(NAME cli_help COMMAND frach2 --help)
set_tests_properties(cli_help PROPERTIES PASS_REGULAR_EXPRESSION "^usage: frach2"
                     FAIL_REGULAR_EXPRESSION "Kokkos command line arguments")

# --- the default problem runs and reproduces the dense reference ---------------------
add_test(NAME cli_default_problem
         COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:frach2> -DWORKDIR=${CMAKE_CURRENT_BINARY_DIR}/cli_default
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/default_problem.cmake)

# --- find_package(FracH2) from an outside project against the install tree ----------
add_test(NAME install_and_find_package
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR}
                 -DPREFIX=${CMAKE_CURRENT_BINARY_DIR}/install-test/prefix
                 -DCONSUMER_SRC=${CMAKE_CURRENT_SOURCE_DIR}/find_package_consumer
                 -DCONSUMER_BUILD=${CMAKE_CURRENT_BINARY_DIR}/install-test/consumer
                 -DGENERATOR=${CMAKE_GENERATOR}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)
set_tests_properties(install_and_find_package PROPERTIES TIMEOUT 900)
