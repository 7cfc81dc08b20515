# Runs EXE with ARGS (optionally under MPIEXEC) in an empty WORKDIR and checks that it
# fails (exit code != 0), that stderr has exactly one line matching REGEX, and that
# no output file was left behind.
file(REMOVE_RECURSE ${WORKDIR})
file(MAKE_DIRECTORY ${WORKDIR})
execute_process(COMMAND ${MPIEXEC} ${EXE} ${ARGS}
                WORKING_DIRECTORY ${WORKDIR}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT 300)
if(rc EQUAL 0)
  message(FATAL_ERROR "expected failure, got exit code 0\nstdout: ${out}\nstderr: ${err}")
endif()
if(NOT err MATCHES "${REGEX}")
  message(FATAL_ERROR "stderr does not match '${REGEX}':\n${err}")
endif()
string(REGEX MATCHALL "frach2: error:" errors "${err}")
list(LENGTH errors nerr)
if(NOT nerr EQUAL 1)
  message(FATAL_ERROR "expected exactly one error line (rank 0 only), got ${nerr}:\n${err}")
endif()
file(GLOB left ${WORKDIR}/*)
# Input files the case itself created are named input.*.
list(FILTER left EXCLUDE REGEX "/input\\.[^/]*$")
if(left)
  message(FATAL_ERROR "a failed run left files behind: ${left}")
endif()
message(STATUS "ok (exit ${rc}): ${err}")
