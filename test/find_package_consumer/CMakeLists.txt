# A Trilinos application using an installed FracH2.
cmake_minimum_required(VERSION 3.18)
project(frach2_consumer CXX)
find_package(FracH2 REQUIRED)
add_executable(frach2_consumer main.cpp)
target_link_libraries(frach2_consumer PRIVATE FracH2::tpetra)
