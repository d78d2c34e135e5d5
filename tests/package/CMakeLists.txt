# The installed package used by a project outside the tree (tests/package/consumer), runtime only
# and with the offline libraries; and the embedding examples (tools/examples) built against the
# installed runtime, run on characters the installed exo compiles. Each test installs into its own prefix under
# ${CMAKE_BINARY_DIR}/scratch. Not in the sanitizer builds: they test the package.
if(EXO_SANITIZE OR EXO_SANITIZE_THREAD)
  return()
endif()
set(EXO_SCRATCH_DIR ${CMAKE_BINARY_DIR}/scratch)

set(modes runtime)
if(EXO_BUILD_OFFLINE)
  list(APPEND modes offline)
endif()
if(TARGET exo)
  list(APPEND modes examples)
endif()
foreach(mode IN LISTS modes)
  if(mode STREQUAL "runtime")
    set(name Package.RuntimeConsumer)
  elseif(mode STREQUAL "offline")
    set(name Package.OfflineConsumer)
  else()
    set(name Package.Examples)
  endif()
  add_test(NAME ${name}
    COMMAND ${CMAKE_COMMAND} -DMODE=${mode}
      -DBUILD_DIR=${CMAKE_BINARY_DIR} -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DWORK_DIR=${EXO_SCRATCH_DIR}/package-${mode}
      -DGENERATOR=${CMAKE_GENERATOR} -DCXX_COMPILER=${CMAKE_CXX_COMPILER} -DBUILD_TYPE=${CMAKE_BUILD_TYPE}
      -P ${CMAKE_SOURCE_DIR}/tests/package/consumer_test.cmake)
  set_tests_properties(${name} PROPERTIES TIMEOUT 900)
endforeach()
