# src: the frach2 application.  frach2_app holds everything but main() so that tests
# can drive the parameter handling directly.
add_library(frach2_app STATIC
  FracH2_AppParameters.cpp
  FracH2_Output.cpp
  FracH2_HeatMap.cpp
  FracH2_OperatorFactory.cpp
  FracH2_Problems.cpp)
target_include_directories(frach2_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(frach2_app PUBLIC frach2_tpetra)

add_executable(frach2 frach2_main.cpp)
target_link_libraries(frach2 PRIVATE frach2_app)
install(TARGETS frach2 RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
