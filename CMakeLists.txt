cmake_minimum_required(VERSION 3.20)
project(exoskin VERSION 0.1.0 LANGUAGES CXX)

option(EXO_BUILD_VIEWER "Build exo-viewer (GLFW, OpenGL, Dear ImGui)" ON)
option(EXO_BUILD_TOOLS "Build the exo command line and benchmarks" ON)
option(EXO_BUILD_TESTS "Build the GoogleTest suite" ON)
option(EXO_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

find_program(EXO_CCACHE ccache)
if(EXO_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${EXO_CCACHE})
endif()

# Warnings for our own code only (third-party headers are included as SYSTEM).
add_library(exo_warnings INTERFACE)
target_compile_options(exo_warnings INTERFACE -Wall -Wextra)

if(EXO_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

include(cmake/Dependencies.cmake)

add_subdirectory(core)
add_subdirectory(rig)
if(EXO_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
if(EXO_BUILD_VIEWER AND EXISTS ${CMAKE_SOURCE_DIR}/viewer/CMakeLists.txt)
  add_subdirectory(viewer)
endif()
if(EXO_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
