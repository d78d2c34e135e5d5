# ctest script: configures the project with -DEXO_BUILD_OFFLINE=OFF in a scratch build folder and
# builds the runtime libraries and their tests. The offline packages are made unfindable
# (CMAKE_DISABLE_FIND_PACKAGE_*), so a find_package of one of them outside the offline options
# fails the configure step; the cache is then checked for any trace of them.
#   cmake -DSOURCE_DIR=... -DBINARY_DIR=... -DGENERATOR=... -DCXX_COMPILER=... -DBUILD_TYPE=...
#         -P runtime_only.cmake
foreach(v SOURCE_DIR BINARY_DIR GENERATOR CXX_COMPILER BUILD_TYPE)
  if(NOT DEFINED ${v})
    message(FATAL_ERROR "runtime_only.cmake: ${v} is not set")
  endif()
endforeach()

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    string(REPLACE ";" " " line "${ARGN}")
    message(FATAL_ERROR "failed (${rc}): ${line}")
  endif()
endfunction()

set(offline_packages CGAL nlohmann_json draco meshoptimizer Ceres OpenSubdiv CLI11 benchmark glfw3)
set(disable "")
foreach(p IN LISTS offline_packages)
  list(APPEND disable -DCMAKE_DISABLE_FIND_PACKAGE_${p}=ON)
endforeach()

# A fresh cache each time, so what the configure step finds is what this configuration asks for.
file(REMOVE ${BINARY_DIR}/CMakeCache.txt)
run(${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${BINARY_DIR} -G ${GENERATOR}
  -DCMAKE_CXX_COMPILER=${CXX_COMPILER} -DCMAKE_BUILD_TYPE=${BUILD_TYPE}
  -DEXO_BUILD_OFFLINE=OFF -DEXO_BUILD_TESTS=ON ${disable})

file(STRINGS ${BINARY_DIR}/CMakeCache.txt cache)
foreach(line IN LISTS cache)
  if(line MATCHES "^(CGAL|nlohmann_json|draco|meshoptimizer|Ceres|OpenSubdiv|EXO_OSD|CLI11|benchmark|glfw3|GMP|MPFR|Boost)[A-Za-z_]*:")
    message(FATAL_ERROR "the runtime-only configuration looked for an offline dependency: ${line}")
  endif()
endforeach()

run(${CMAKE_COMMAND} --build ${BINARY_DIR} --target exo_core exo_rig exo_core_tests exo_rig_tests)

# What was built links Eigen and the standard library only.
execute_process(COMMAND ${CMAKE_COMMAND} --build ${BINARY_DIR} --target help OUTPUT_VARIABLE targets)
foreach(t exo_core_offline exo_rig_offline exo exo-viewer)
  if(targets MATCHES "(^|\n)${t}:")
    message(FATAL_ERROR "the runtime-only configuration defines ${t}")
  endif()
endforeach()
message(STATUS "runtime-only build: exo_core, exo_rig and their tests built with Eigen alone")
