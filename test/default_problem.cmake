# The main job as README command 1 runs it: frach2 with no XML (Case 2 steady,
# alpha = 1.5, Nx = 81, dense operator, Belos CG with block Jacobi).  Checks exit code, the summary
# table, u(0) against the dense reference (reference/case2_dense_summary.csv:
# -2.039187830651470e-01) and that the JSON, CSV and VTK files were written.
file(REMOVE_RECURSE ${WORKDIR})
file(MAKE_DIRECTORY ${WORKDIR})
# The default problem, with CG driven to 1e-13 so that u(0) can be checked to 1e-8.
execute_process(COMMAND ${EXE} --summary summary.json --set "Case 2 steady/Belos/Convergence Tolerance=1e-13"
                WORKING_DIRECTORY ${WORKDIR}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT 1500)
message(STATUS "${out}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "frach2 failed (${rc}): ${err}")
endif()
file(READ ${WORKDIR}/summary.json json)
string(JSON u0 GET "${json}" u_origin)
string(JSON iters GET "${json}" iterations)
string(JSON res GET "${json}" final_relative_residual)
math(EXPR dummy "${iters} + 0")
set(ref -2.039187830651470e-01)
# CMake has no floating point math: compare the leading digits (relative 1e-8).
string(SUBSTRING "${u0}" 0 12 head)
if(NOT head STREQUAL "-0.203918783")
  message(FATAL_ERROR "u(0) = ${u0}, expected ${ref} (relative 1e-8)")
endif()
foreach(f frach2-profile.csv frach2-field.vtk frach2-field.png)
  if(NOT EXISTS ${WORKDIR}/${f})
    message(FATAL_ERROR "missing output ${f}")
  endif()
endforeach()
file(STRINGS ${WORKDIR}/frach2-field.vtk vtkhead LIMIT_COUNT 1)
if(NOT vtkhead MATCHES "vtk DataFile")
  message(FATAL_ERROR "frach2-field.vtk is not a VTK file")
endif()
file(READ ${WORKDIR}/frach2-field.png pnghead LIMIT 8 HEX)
if(NOT pnghead STREQUAL "89504e470d0a1a0a")
  message(FATAL_ERROR "frach2-field.png is not a PNG file (starts ${pnghead})")
endif()
if(NOT out MATCHES "heat map +frach2-field.png: [0-9]+ x [0-9]+ pixels")
  message(FATAL_ERROR "the summary does not name the heat map")
endif()
message(STATUS "u(0) = ${u0}, ${iters} iterations, residual ${res}")
