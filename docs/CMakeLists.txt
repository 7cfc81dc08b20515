# The API reference (Doxygen, Debian's doxygen package): `cmake --build build --target docs`
# writes build/docs/api/html/index.html from the public headers below.  Any Doxygen warning on
# them fails the target (the test docs_api_reference runs it in CI).
find_package(Doxygen QUIET)
if(NOT DOXYGEN_FOUND)
  message(STATUS "FracH2: doxygen not found, no 'docs' target (apt-get install doxygen)")
  return()
endif()
# What a user of the library calls: the factories, the operators, the preconditioners, the kernels
# and particle sets, the engine's matrix.  The engine's internals (apply kernels, host thread pool,
# device code, compression phases) are documented in their files but are not the API.
set(FRACH2_API_HEADERS
  ${FRACH2_SOURCE_DIR}/docs/api/mainpage.md
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_FractionalSystem.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_KernelOperator.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_DistributedH2Operator_decl.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_H2Operator_decl.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_ApproximateInverse_decl.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_DenseOperator_decl.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_ShiftedOperator_decl.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_BlockJacobi_decl.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_NearFieldPreconditioners.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_PreconditionerChoice.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_BelosSolve.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_TreeMap.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_CollectiveStage.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_TpetraTypes.hpp
  ${FRACH2_SOURCE_DIR}/packages/tpetra/src/FracH2_Timers.hpp
  ${FRACH2_SOURCE_DIR}/packages/fracdiff/src/FracH2_Kernels.hpp
  ${FRACH2_SOURCE_DIR}/packages/fracdiff/src/FracH2_DDKernel.hpp
  ${FRACH2_SOURCE_DIR}/packages/fracdiff/src/FracH2_ParticleSet.hpp
  ${FRACH2_SOURCE_DIR}/packages/fracdiff/src/FracH2_FundamentalSolution.hpp
  ${FRACH2_SOURCE_DIR}/packages/core/src/FracH2_ClusterTree.hpp
  ${FRACH2_SOURCE_DIR}/packages/core/src/FracH2_BlockTree.hpp
  ${FRACH2_SOURCE_DIR}/packages/core/src/FracH2_Png.hpp
  ${FRACH2_SOURCE_DIR}/packages/core/src/FracH2_H2Stats.hpp
  ${FRACH2_SOURCE_DIR}/packages/core/src/FracH2_HyperpowerStats.hpp)
set(DOXYGEN_PROJECT_NAME "FracH2")
set(DOXYGEN_PROJECT_BRIEF "H2 matrices of dense kernel operators for Trilinos: space-fractional diffusion in linear time")
set(DOXYGEN_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/api)
set(DOXYGEN_USE_MDFILE_AS_MAINPAGE ${FRACH2_SOURCE_DIR}/docs/api/mainpage.md)
set(DOXYGEN_GENERATE_LATEX NO)
set(DOXYGEN_EXTRACT_ALL YES)          # every declaration of the API headers appears, documented or not
set(DOXYGEN_WARN_IF_UNDOCUMENTED NO)  # (the engine's many small accessors)
set(DOXYGEN_WARN_IF_DOC_ERROR YES)
set(DOXYGEN_WARN_NO_PARAMDOC NO)
set(DOXYGEN_WARN_AS_ERROR FAIL_ON_WARNINGS)
set(DOXYGEN_QUIET YES)
set(DOXYGEN_FULL_PATH_NAMES NO)
set(DOXYGEN_EXCLUDE_SYMBOLS "detail" "frach2::detail" "frach2::detail::*")
set(DOXYGEN_MACRO_EXPANSION YES)
set(DOXYGEN_PREDEFINED "KOKKOS_INLINE_FUNCTION=inline" "KOKKOS_FUNCTION=")
doxygen_add_docs(docs ${FRACH2_API_HEADERS} COMMENT "FracH2 API reference (build/docs/api/html/index.html)")
if(FRACH2_ENABLE_TESTS)
  add_test(NAME docs_api_reference COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target docs)
endif()
