# Installs the build tree into PREFIX, checks the installed headers' layout, then configures and
# builds an outside project that does find_package(FracH2) and links FracH2::tpetra, and runs it
# (the factory's H2 operator and approximate inverse in Belos CG).
file(REMOVE_RECURSE ${PREFIX} ${CONSUMER_BUILD})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${PREFIX} RESULT_VARIABLE rc OUTPUT_QUIET)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install failed")
endif()
# The installed layout: headers under include/frach2/, the implementation ones left out (the
# Tpetra adapters' definitions, compiled into the library; the engine's sampling and iteration).
foreach(h FracH2_FractionalSystem.hpp FracH2_KernelOperator.hpp FracH2_DistributedH2Operator_decl.hpp FracH2_DDKernel.hpp)
  if(NOT EXISTS ${PREFIX}/include/frach2/${h})
    message(FATAL_ERROR "public header ${h} is not installed under include/frach2/")
  endif()
endforeach()
file(GLOB_RECURSE stray_defs ${PREFIX}/include/*_def.hpp)
file(GLOB stray ${PREFIX}/include/FracH2_*.hpp ${PREFIX}/include/frach2/FracH2_Hyperpower.hpp
     ${PREFIX}/include/frach2/FracH2_H2Sampling.hpp ${PREFIX}/include/frach2/FracH2_BelosKokkos.hpp)
# ... and the engine's internals: the apply's kernels and the thread pool (compiled into the
# libraries), the builders and the compression (compiled for the DD kernel and AnyKernel).
foreach(h FracH2_H2Matrix_def.hpp FracH2_H2Apply.hpp FracH2_H2ApplyHost.hpp FracH2_H2BlockKernels.hpp
          FracH2_CompressDevice.hpp FracH2_H2Build.hpp FracH2_H2Compress.hpp FracH2_CompressCore.hpp)
  if(EXISTS ${PREFIX}/include/frach2/${h})
    list(APPEND stray ${PREFIX}/include/frach2/${h})
  endif()
endforeach()
list(APPEND stray ${stray_defs})
if(stray)
  message(FATAL_ERROR "internal headers installed: ${stray}")
endif()
# Every installed header finds what it includes: each #include "FracH2_..." names an installed header.
file(GLOB installed ${PREFIX}/include/frach2/*.hpp)
foreach(h ${installed})
  file(STRINGS ${h} includes REGEX "^[ \t]*#[ \t]*include[ \t]+\"FracH2_[A-Za-z0-9_]+\\.hpp\"")
  foreach(line ${includes})
    string(REGEX REPLACE ".*\"(FracH2_[A-Za-z0-9_]+\\.hpp)\".*" "\\1" inc "${line}")
    if(NOT EXISTS ${PREFIX}/include/frach2/${inc})
      get_filename_component(name ${h} NAME)
      message(FATAL_ERROR "installed header ${name} includes ${inc}, which is not installed")
    endif()
  endforeach()
endforeach()
execute_process(COMMAND ${CMAKE_COMMAND} -S ${CONSUMER_SRC} -B ${CONSUMER_BUILD} -G ${GENERATOR}
                        -DCMAKE_PREFIX_PATH=${PREFIX} -DCMAKE_BUILD_TYPE=Release
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "configuring the consumer failed:\n${out}\n${err}")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build ${CONSUMER_BUILD} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "building the consumer failed:\n${out}\n${err}")
endif()
execute_process(COMMAND ${CONSUMER_BUILD}/frach2_consumer RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the consumer failed:\n${out}\n${err}")
endif()
message(STATUS "${out}")
