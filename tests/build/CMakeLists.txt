# A test of the build itself: the runtime configuration alone (-DEXO_BUILD_OFFLINE=OFF) configures
# and builds in ${CMAKE_BINARY_DIR}/scratch/runtime-only (ccache keeps rebuilds short). Not in the
# sanitizer build: it tests the build, not memory.
if(EXO_SANITIZE OR EXO_SANITIZE_THREAD)
  return()
endif()
set(EXO_SCRATCH_DIR ${CMAKE_BINARY_DIR}/scratch)

if(EXO_BUILD_OFFLINE)
  add_test(NAME Build.RuntimeOnlyWithEigenAlone
    COMMAND ${CMAKE_COMMAND}
      -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DBINARY_DIR=${EXO_SCRATCH_DIR}/runtime-only
      -DGENERATOR=${CMAKE_GENERATOR} -DCXX_COMPILER=${CMAKE_CXX_COMPILER} -DBUILD_TYPE=${CMAKE_BUILD_TYPE}
      -P ${CMAKE_CURRENT_SOURCE_DIR}/runtime_only.cmake)
  set_tests_properties(Build.RuntimeOnlyWithEigenAlone PROPERTIES TIMEOUT 1200)
endif()
