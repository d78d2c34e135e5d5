# GoogleTest through ctest; test executables mirror the source folders. The core and rig folders
# give two executables each: exo_<folder>_tests holds the files that use the runtime library alone
# (they build with -DEXO_BUILD_OFFLINE=OFF too) and exo_<folder>_offline_tests those that include an
# offline header (exo/*/offline/, directly or through a test header of this folder). Support files
# (no TEST in them) that need no offline header go into both.
include(GoogleTest)

set(EXO_SHARED_DIR ${CMAKE_SOURCE_DIR}/../shared CACHE PATH "The shared conformance data (assets, pygem)")

# exo_add_test_executable(target SOURCES file... LIBS library...)
function(exo_add_test_executable target)
  cmake_parse_arguments(PARSE_ARGV 1 arg "" "" "SOURCES;LIBS")
  add_executable(${target} ${arg_SOURCES})
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${target} PRIVATE ${arg_LIBS} GTest::gtest GTest::gtest_main exo_warnings)
  target_compile_definitions(${target} PRIVATE
    EXO_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    EXO_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
    EXO_SHARED_DIR="${EXO_SHARED_DIR}"
    EXO_TEST_TMP_DIR="${CMAKE_BINARY_DIR}/test-tmp")
  set(properties TIMEOUT 600)
  if(EXO_SANITIZE AND target IN_LIST EXO_DRACO_TEST_TARGETS)
    # Debian 12's libdraco 1.5 frees with free() what it allocated with operator new(nothrow)
    # (inside draco::EncodeRawSymbolsInternal), which AddressSanitizer reports as an
    # alloc-dealloc mismatch in the library, not in exoskin. The executables that run Draco's
    # encoder keep every other check (leaks, overflows, use after free) and drop that one only.
    list(APPEND properties ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:alloc_dealloc_mismatch=0")
  endif()
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES ${properties})
endfunction()

# True in `out` when `file` includes an offline header (exoskin's or a dependency's of the offline
# libraries), itself or through the test folder's own headers ("core/x.h", "test_util.h", ...),
# followed recursively.
function(exo_uses_offline file out)
  set(${out} FALSE PARENT_SCOPE)
  set(pending ${file})
  set(seen "")
  while(pending)
    list(POP_FRONT pending f)
    if(f IN_LIST seen)
      continue()
    endif()
    list(APPEND seen ${f})
    file(STRINGS ${f} includes REGEX "^[ \t]*#[ \t]*include[ \t]*[\"<]")
    foreach(line IN LISTS includes)
      if(line MATCHES "[\"<](exo/(core|rig)/offline/|nlohmann/|CGAL/|opensubdiv/|draco/|meshoptimizer)")
        set(${out} TRUE PARENT_SCOPE)
        return()
      endif()
      if(line MATCHES "\"([^\"]+)\"")
        get_filename_component(dir ${f} DIRECTORY)
        foreach(candidate ${dir}/${CMAKE_MATCH_1} ${CMAKE_CURRENT_SOURCE_DIR}/${CMAKE_MATCH_1})
          if(EXISTS ${candidate})
            get_filename_component(candidate ${candidate} REALPATH)
            string(FIND ${candidate} ${CMAKE_CURRENT_SOURCE_DIR}/ in_tests)
            if(in_tests EQUAL 0)
              list(APPEND pending ${candidate})
            endif()
          endif()
        endforeach()
      endif()
    endforeach()
  endwhile()
endfunction()

# exo_<folder>_tests from the runtime sources (linked with `runtime_lib`) and, when the offline
# libraries are built, exo_<folder>_offline_tests from the others (linked with `offline_lib`).
function(exo_add_split_test_folder folder runtime_lib offline_lib)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cpp)
  set(runtime_sources "")
  set(offline_sources "")
  foreach(f IN LISTS sources)
    exo_uses_offline(${f} offline)
    file(STRINGS ${f} tests REGEX "^[ \t]*(TEST|TEST_F|TEST_P|TYPED_TEST|TYPED_TEST_P)\\(")
    if(offline)
      list(APPEND offline_sources ${f})
    elseif(NOT tests)
      # A support file (helpers, a counting allocator) that needs no offline code: both get it.
      list(APPEND runtime_sources ${f})
      list(APPEND offline_sources ${f})
    else()
      list(APPEND runtime_sources ${f})
    endif()
  endforeach()
  if(runtime_sources)
    # alloc_counter.cpp: the counting operator new behind tests/alloc_counter.h (in both executables).
    exo_add_test_executable(exo_${folder}_tests SOURCES ${runtime_sources} ${CMAKE_CURRENT_SOURCE_DIR}/alloc_counter.cpp
                            LIBS ${runtime_lib})
  endif()
  if(offline_sources AND EXO_BUILD_OFFLINE)
    exo_add_test_executable(exo_${folder}_offline_tests SOURCES ${offline_sources} ${CMAKE_CURRENT_SOURCE_DIR}/alloc_counter.cpp
                            LIBS ${offline_lib})
  endif()
endfunction()

function(exo_add_test_folder folder)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cpp)
  if(sources)
    exo_add_test_executable(exo_${folder}_tests SOURCES ${sources} LIBS ${ARGN})
  endif()
endfunction()

exo_add_split_test_folder(core exo_core exo_core_offline)
# The glTF tests write Draco- and meshopt-compressed files (tests/gltf_builder.h).
set(EXO_DRACO_TEST_TARGETS exo_rig_offline_tests exo_tools_tests exo_viewer_tests)
exo_add_split_test_folder(rig exo_rig "exo_rig_offline;draco::draco;meshoptimizer::meshoptimizer")
# The kernels that have an AVX2 build, once more on their portable build (exo/core/cpu.h).
function(exo_add_portable_run name target filter)
  if(TARGET ${target})
    add_test(NAME portable.${name} COMMAND ${target} --gtest_filter=${filter})
    set_tests_properties(portable.${name} PROPERTIES ENVIRONMENT EXO_PORTABLE_KERNELS=1 TIMEOUT 600)
  endif()
endfunction()
# The kernels that have an AVX-512 build, once more capped at their AVX2 build (on a CPU without
# AVX-512 the run repeats the AVX2 one).
function(exo_add_avx2_run name target filter)
  if(TARGET ${target})
    add_test(NAME avx2.${name} COMMAND ${target} --gtest_filter=${filter})
    set_tests_properties(avx2.${name} PROPERTIES ENVIRONMENT EXO_KERNELS=avx2 TIMEOUT 600)
  endif()
endfunction()
exo_add_portable_run(core exo_core_tests "Cpu.*:Ffd*")
exo_add_avx2_run(core exo_core_tests "Cpu.*")
exo_add_portable_run(rig exo_rig_tests "Skinning.*:Morph.*")
exo_add_avx2_run(rig exo_rig_tests "Skinning.*")
exo_add_portable_run(core_offline exo_core_offline_tests "MeanValue.*:CageBind.FastApplyEqualsReferenceForAnyThreadsAndSplits:CageBind.ExactTableEqualsTheTextbookBind:CageCompressed.*")
# The mean value coordinates' lanes and the compressed cage table's int16 kernels have an AVX-512
# build (mean_value_avx512.cpp, cage_kernel_avx512.cpp): once more capped at AVX2.
exo_add_avx2_run(core_offline exo_core_offline_tests "MeanValue.*:CageBind.ExactTableEqualsTheTextbookBind:CageCompressed.*")
if(EXO_BUILD_TOOLS)
  exo_add_test_folder(tools exo_rig_offline exo_core_offline draco::draco meshoptimizer::meshoptimizer)
  if(TARGET exo_tools_tests)
    # gen_assets_test.cpp re-runs exo-gen-assets against the committed assets/.
    add_dependencies(exo_tools_tests exo exo-gen-assets)
  endif()
endif()
if(TARGET exo_viewer_app)
  # The viewer's document, commands, scripts and control points without a window: exo_viewer_app
  # alone (no GLFW, no OpenGL), so these run without a display or xvfb.
  exo_add_test_folder(viewer_app exo_viewer_app)
  # tests/alloc_counter.h: rig playback in the document allocates nothing.
  target_sources(exo_viewer_app_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/alloc_counter.cpp)
endif()
if(TARGET exo-viewer)
  exo_add_test_folder(viewer exo_core_offline draco::draco meshoptimizer::meshoptimizer)
  if(TARGET exo_viewer_tests)
    add_dependencies(exo_viewer_tests exo-viewer)
  endif()
endif()

add_subdirectory(build)
add_subdirectory(package)
if(EXO_SANITIZE_THREAD)
  add_subdirectory(tsan)
endif()
