# ctest script: installs exoskin from a build folder into a scratch prefix, then configures, builds
# and runs tests/package/consumer (a project outside the tree) against it.
#   MODE=runtime  install the runtime component only; the consumer finds COMPONENTS runtime with
#                 the offline packages made unfindable, links exoskin::rig, and also links through
#                 pkg-config. The installed runtime archives must hold no CGAL, OpenSubdiv, nlohmann-json,
#                 Draco or meshoptimizer code and the consumer's link line must name none of them.
#   MODE=offline  install the runtime and offline components; the consumer finds every component and
#                 runs an OBJ + spec + glTF program.
#   MODE=examples install the runtime and exo (tools); build tools/examples/minimal and
#                 tools/examples/crowd against the runtime alone, compile characters with the
#                 installed `exo rig init` + `exo rig compile` (arm.glb, figure.glb), and check that
#                 minimal's positions are `exo pose CHAR.exo`'s for the same animation and time, bit
#                 for bit, and that crowd's final positions are the same on 1 and 2 threads.
#   cmake -DMODE=... -DBUILD_DIR=... -DSOURCE_DIR=... -DWORK_DIR=... -DGENERATOR=...
#         -DCXX_COMPILER=... -DBUILD_TYPE=... -P consumer_test.cmake
foreach(v MODE BUILD_DIR SOURCE_DIR WORK_DIR GENERATOR CXX_COMPILER BUILD_TYPE)
  if(NOT DEFINED ${v})
    message(FATAL_ERROR "consumer_test.cmake: ${v} is not set")
  endif()
endforeach()

function(run)
  cmake_parse_arguments(PARSE_ARGV 0 arg "QUIET" "OUTPUT" "COMMAND")
  execute_process(COMMAND ${arg_COMMAND} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
  if(NOT arg_QUIET OR NOT rc EQUAL 0)
    message("${out}")
  endif()
  if(NOT rc EQUAL 0)
    string(REPLACE ";" " " line "${arg_COMMAND}")
    message(FATAL_ERROR "failed (${rc}): ${line}")
  endif()
  if(arg_OUTPUT)
    set(${arg_OUTPUT} "${out}" PARENT_SCOPE)
  endif()
endfunction()

set(prefix ${WORK_DIR}/prefix)
set(consumer_build ${WORK_DIR}/consumer-build)
file(REMOVE_RECURSE ${prefix})
file(REMOVE ${consumer_build}/CMakeCache.txt)

set(components runtime)
if(MODE STREQUAL "offline")
  list(APPEND components offline)
elseif(MODE STREQUAL "examples")
  list(APPEND components tools)
endif()
foreach(c IN LISTS components)
  run(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix} --component ${c})
endforeach()

file(GLOB_RECURSE config ${prefix}/*/exoskinConfig.cmake)
file(GLOB_RECURSE pc ${prefix}/*/exoskin.pc)
file(GLOB_RECURSE runtime_libs ${prefix}/*/libexo_core.* ${prefix}/*/libexo_rig.*)
file(GLOB_RECURSE offline_headers ${prefix}/include/exo/core/offline/*.h ${prefix}/include/exo/rig/offline/*.h)
if(NOT config OR NOT pc OR NOT runtime_libs OR NOT EXISTS ${prefix}/include/exo/core/version.h
   OR NOT EXISTS ${prefix}/include/exo/rig/skinning.h)
  message(FATAL_ERROR "the install is missing the package config, exoskin.pc, the runtime libraries or headers")
endif()
if(NOT MODE STREQUAL "offline" AND offline_headers)
  message(FATAL_ERROR "the runtime component installed offline headers: ${offline_headers}")
endif()
if(MODE STREQUAL "offline" AND NOT offline_headers)
  message(FATAL_ERROR "the offline component installed no offline headers")
endif()

set(forbidden "CGAL|OpenSubdiv|nlohmann|draco|meshopt")
if(MODE STREQUAL "runtime")
  # No code of an offline dependency inside the runtime libraries (CGAL is header-only: its code
  # would be in the archive itself, not on a link line).
  foreach(lib IN LISTS runtime_libs)
    if(lib MATCHES "\\.(a|so)$")
      run(COMMAND nm -C ${lib} OUTPUT symbols QUIET)
      if(symbols MATCHES "(${forbidden})::")
        message(FATAL_ERROR "${lib} holds ${CMAKE_MATCH_1} code")
      endif()
    endif()
  endforeach()
endif()

get_filename_component(pc_dir ${pc} DIRECTORY)
set(ENV{PKG_CONFIG_PATH} ${pc_dir})
# What every project configured here is given (the source and build folders apart).
set(project_args -G ${GENERATOR} -DCMAKE_CXX_COMPILER=${CXX_COMPILER} -DCMAKE_BUILD_TYPE=${BUILD_TYPE}
  -DCMAKE_PREFIX_PATH=${prefix})
find_program(ccache ccache)
if(ccache)
  list(APPEND project_args -DCMAKE_CXX_COMPILER_LAUNCHER=${ccache})
endif()
if(NOT MODE STREQUAL "offline")
  foreach(p CGAL nlohmann_json draco meshoptimizer Ceres OpenSubdiv)
    list(APPEND project_args -DCMAKE_DISABLE_FIND_PACKAGE_${p}=ON)
  endforeach()
endif()
set(configure_args -S ${SOURCE_DIR}/tests/package/consumer -B ${consumer_build} ${project_args})

# Fails unless the Ninja link line of `exe` in `build` names only the runtime and its dependencies.
function(check_link_line build exe)
  if(GENERATOR STREQUAL "Ninja")
    run(COMMAND ninja -C ${build} -t commands ${exe} OUTPUT commands QUIET)
    string(REGEX MATCH "[^\n]*-o [^\n]*${exe}[^\n]*$" link_line "${commands}")
    if(link_line MATCHES "(${forbidden}|gmp|mpfr|boost|osdCPU|exo_core_offline|exo_rig_offline)")
      message(FATAL_ERROR "${exe}'s link line names ${CMAKE_MATCH_1}: ${link_line}")
    endif()
  endif()
endfunction()

if(MODE STREQUAL "examples")
  include(${CMAKE_CURRENT_LIST_DIR}/examples_test.cmake)
  message(STATUS "examples built and ran against ${prefix}")
  return()
endif()

if(MODE STREQUAL "runtime")
  list(APPEND configure_args -DCONSUMER_OFFLINE=OFF)
else()
  list(APPEND configure_args -DCONSUMER_OFFLINE=ON)
endif()
run(COMMAND ${CMAKE_COMMAND} ${configure_args})
run(COMMAND ${CMAKE_COMMAND} --build ${consumer_build})

if(MODE STREQUAL "runtime")
  foreach(exe runtime_consumer runtime_consumer_pkgconfig)
    check_link_line(${consumer_build} ${exe})
    run(COMMAND ${consumer_build}/${exe})
  endforeach()
else()
  run(COMMAND ${consumer_build}/runtime_consumer)
  run(COMMAND ${consumer_build}/offline_consumer ${SOURCE_DIR}/assets/arm.obj
      ${SOURCE_DIR}/assets/demo/arm-compound.json ${WORK_DIR}/scratch)
endif()
message(STATUS "consumer (${MODE}) built and ran against ${prefix}")
