# libFuzzer targets for every reader of user files (docs/testing.md, "Fuzzing"): exo_fuzz_<name>
# from fuzz_<name>.cpp, linked with -fsanitize=fuzzer (the libraries are built with
# -fsanitize=fuzzer-no-link, so coverage guides the fuzzer through them). Clang only; the
# sanitizer tree build-sanitize/ is configured with EXO_FUZZ=ON and `make fuzz` runs each target.
file(GLOB EXO_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
set(EXO_FUZZ_TARGETS "")
foreach(source IN LISTS EXO_FUZZ_SOURCES)
  get_filename_component(name ${source} NAME_WE)
  string(REGEX REPLACE "^fuzz_" "" name ${name})
  add_executable(exo_fuzz_${name} ${source})
  target_link_libraries(exo_fuzz_${name} PRIVATE exo_rig_offline exo_core_offline exo_warnings)
  target_link_options(exo_fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(exo_fuzz_${name} PRIVATE EXO_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  list(APPEND EXO_FUZZ_TARGETS exo_fuzz_${name})
endforeach()

# The seeds that need exoskin to make them (a compiled rig and rig files of the tube figure):
# exo_fuzz_seeds FOLDER writes them into FOLDER/exo and FOLDER/rig.
add_executable(exo_fuzz_seeds ${CMAKE_CURRENT_SOURCE_DIR}/make_seeds.cpp)
target_link_libraries(exo_fuzz_seeds PRIVATE exo_rig_offline exo_core_offline exo_warnings)
add_custom_target(exo_fuzz DEPENDS ${EXO_FUZZ_TARGETS} exo_fuzz_seeds)
