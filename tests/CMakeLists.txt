# GoogleTest through ctest; one test executable per folder, mirroring the source folders.
include(GoogleTest)

set(EXO_SHARED_DIR ${CMAKE_SOURCE_DIR}/../shared CACHE PATH "The shared conformance data (assets, pygem)")

function(exo_add_test_folder folder)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cpp)
  if(NOT sources)
    return()
  endif()
  set(target exo_${folder}_tests)
  add_executable(${target} ${sources})
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${target} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main exo_warnings)
  target_compile_definitions(${target} PRIVATE
    EXO_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    EXO_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
    EXO_SHARED_DIR="${EXO_SHARED_DIR}"
    EXO_TEST_TMP_DIR="${CMAKE_BINARY_DIR}/test-tmp")
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

exo_add_test_folder(core exo_core_offline exo_core)
# The glTF tests write Draco- and meshopt-compressed files (tests/gltf_builder.h).
exo_add_test_folder(rig exo_rig_offline exo_rig draco::draco meshoptimizer::meshoptimizer)
if(EXO_BUILD_TOOLS)
  exo_add_test_folder(tools exo_core_offline draco::draco meshoptimizer::meshoptimizer)
  if(TARGET exo_tools_tests)
    add_dependencies(exo_tools_tests exo)
  endif()
endif()
if(TARGET exo-viewer)
  exo_add_test_folder(viewer exo_core_offline)
  if(TARGET exo_viewer_tests)
    add_dependencies(exo_viewer_tests exo-viewer)
  endif()
endif()
