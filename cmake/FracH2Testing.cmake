# Test helpers.  Unit tests use GoogleTest (Debian's libgtest-dev).
find_package(GTest REQUIRED)
include(GoogleTest)

# frach2_add_gtest(<name> SOURCES a.cpp ... LIBS lib ...)
# One executable, registered as one ctest test (fast to list, one process per file).
function(frach2_add_gtest name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE FRACH2_REFERENCE_DIR="${FRACH2_REFERENCE_DIR}")
  add_test(NAME ${name} COMMAND ${name})
  if(ARG_LABELS)
    set_tests_properties(${name} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()
