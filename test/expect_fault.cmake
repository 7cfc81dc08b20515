# Runs EXE with ARGS under MPIEXEC with FRACH2_TEST_FAIL=STAGE:RANK (the fault hook of
# FracH2_CollectiveStage.hpp) and checks that the run fails (exit code != 0) within LIMIT seconds,
# its stderr naming the stage and the failed rank: a failure on one rank inside a collective step
# stops every rank, it does not hang them.
file(REMOVE_RECURSE ${WORKDIR})
file(MAKE_DIRECTORY ${WORKDIR})
set(ENV{FRACH2_TEST_FAIL} "${STAGE}:${RANK}")
string(TIMESTAMP t0 "%s")
execute_process(COMMAND ${MPIEXEC} ${EXE} ${ARGS}
                WORKING_DIRECTORY ${WORKDIR}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT ${LIMIT})
string(TIMESTAMP t1 "%s")
math(EXPR seconds "${t1} - ${t0}")
if(rc EQUAL 0)
  message(FATAL_ERROR "a failure injected in stage ${STAGE} on rank ${RANK}: exit code 0\nstdout: ${out}\nstderr: ${err}")
endif()
if(rc MATCHES "timeout" OR seconds GREATER_EQUAL ${LIMIT})
  message(FATAL_ERROR "a failure injected in stage ${STAGE} on rank ${RANK} did not stop the run within ${LIMIT} s")
endif()
if(NOT err MATCHES "stage ${STAGE}" OR NOT err MATCHES "rank ${RANK}")
  message(FATAL_ERROR "stderr does not name stage ${STAGE} and rank ${RANK}:\n${err}")
endif()
message(STATUS "ok: stopped in ${seconds} s (exit ${rc})")
