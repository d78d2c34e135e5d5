# The smallest program against an installed exoskin (cmake --install): the runtime alone.
#   cmake -S tools/examples/minimal -B build-minimal -DCMAKE_PREFIX_PATH=<exoskin prefix>
cmake_minimum_required(VERSION 3.20)
project(exoskin_minimal LANGUAGES CXX)
find_package(exoskin CONFIG REQUIRED)
add_executable(minimal minimal.cpp)
target_link_libraries(minimal PRIVATE exoskin::rig)
