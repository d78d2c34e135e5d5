# A crowd of one compiled rig on an engine-style job system, against an installed exoskin
# (cmake --install): the runtime alone.
#   cmake -S tools/examples/crowd -B build-crowd -DCMAKE_PREFIX_PATH=<exoskin prefix>
cmake_minimum_required(VERSION 3.20)
project(exoskin_crowd LANGUAGES CXX)
find_package(exoskin CONFIG REQUIRED)
find_package(Threads REQUIRED)
add_executable(crowd crowd.cpp)
target_link_libraries(crowd PRIVATE exoskin::rig Threads::Threads)
