cmake_minimum_required(VERSION 3.20)
project(exoskin VERSION 0.1.0 LANGUAGES CXX)

include(CMakeDependentOption)
option(EXO_BUILD_OFFLINE "Build exo_core_offline and exo_rig_offline (CGAL, OpenSubdiv, nlohmann-json, Draco, meshoptimizer); OFF builds the runtime libraries alone, with Eigen" ON)
cmake_dependent_option(EXO_BUILD_VIEWER "Build exo-viewer (GLFW, OpenGL, Dear ImGui)" ON "EXO_BUILD_OFFLINE" OFF)
cmake_dependent_option(EXO_BUILD_TOOLS "Build the exo command line and benchmarks" ON "EXO_BUILD_OFFLINE" OFF)
option(EXO_BUILD_TESTS "Build the GoogleTest suite" ON)
option(EXO_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(EXO_SANITIZE_THREAD "Build with ThreadSanitizer (not with EXO_SANITIZE)" OFF)
option(EXO_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only; the code gets -fsanitize=fuzzer-no-link)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
include(GNUInstallDirs)
# Installed executables find the installed shared libraries (BUILD_SHARED_LIBS=ON).
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

find_program(EXO_CCACHE ccache)
if(EXO_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${EXO_CCACHE})
endif()

# Warnings for our own code only (third-party headers are included as SYSTEM). Programs and tests
# link exo_warnings; the installed libraries take its options with exo_use_warnings(), which keeps
# it out of their exported link interface.
add_library(exo_warnings INTERFACE)
target_compile_options(exo_warnings INTERFACE -Wall -Wextra)
function(exo_use_warnings target)
  target_compile_options(${target} PRIVATE $<TARGET_PROPERTY:exo_warnings,INTERFACE_COMPILE_OPTIONS>)
endfunction()

if(EXO_SANITIZE AND EXO_SANITIZE_THREAD)
  message(FATAL_ERROR "EXO_SANITIZE and EXO_SANITIZE_THREAD exclude each other: use two build folders")
endif()
if(EXO_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(EXO_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "EXO_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
  endif()
  if(NOT EXO_BUILD_OFFLINE)
    message(FATAL_ERROR "EXO_FUZZ needs EXO_BUILD_OFFLINE (the readers are offline code)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(EXO_SANITIZE_THREAD)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

include(cmake/Dependencies.cmake)

# The version, from project(VERSION) above only: exo/core/version.h for both libraries, the CMake
# package, the pkg-config file and `exo --version`.
set(EXO_GENERATED_INCLUDE_DIR ${CMAKE_BINARY_DIR}/generated/include)
configure_file(cmake/version.h.in ${EXO_GENERATED_INCLUDE_DIR}/exo/core/version.h @ONLY)

add_subdirectory(core)
add_subdirectory(rig)
if(EXO_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
if(EXO_BUILD_VIEWER AND EXISTS ${CMAKE_SOURCE_DIR}/viewer/CMakeLists.txt)
  add_subdirectory(viewer)
endif()
if(EXO_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(EXO_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

include(cmake/exoskinInstall.cmake)
