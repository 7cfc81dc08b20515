# packages/core: the H^2 engine on Kokkos (no Tpetra).  Target FracH2::core.
add_library(frach2_core INTERFACE)
target_include_directories(frach2_core INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(frach2_core INTERFACE frach2_kokkos Eigen3::Eigen)
add_library(FracH2::core ALIAS frach2_core)
set_target_properties(frach2_core PROPERTIES EXPORT_NAME core)
install(TARGETS frach2_core EXPORT FracH2Targets)
file(GLOB FRACH2_CORE_HEADERS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.hpp)
install(FILES ${FRACH2_CORE_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
