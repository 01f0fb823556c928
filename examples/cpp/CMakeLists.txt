# A program outside the project that uses the installed C++ package:
#   cmake --install build --prefix /opt/lever
#   cmake -S examples/cpp -B build-example -DCMAKE_PREFIX_PATH=/opt/lever && cmake --build build-example
#   build-example/fit_gem8 datasets/gem8/lever.csv
cmake_minimum_required(VERSION 3.22)
project(lever_example LANGUAGES CXX)

find_package(lever CONFIG REQUIRED)
add_executable(fit_gem8 fit_gem8.cpp)
target_link_libraries(fit_gem8 PRIVATE lever::lever)
