# The crowd example (tools/examples/crowd) under ThreadSanitizer: built here against this tree's
# runtime libraries (the package tests build it against the installed package) and run on the
# compiled rigs `make test-tsan` writes into ${CMAKE_BINARY_DIR}/crowd: arm.exo and figure.exo,
# exo rig init's automatic rigs of assets/gltf/arm.glb and figure.glb compiled by the release
# tree's exo (this configuration builds no offline code). More threads than cores, so instances'
# jobs and their nested vertex jobs interleave on the job system.
find_package(Threads REQUIRED)
add_executable(exo_crowd ${CMAKE_SOURCE_DIR}/tools/examples/crowd/crowd.cpp)
target_link_libraries(exo_crowd PRIVATE exo_rig Threads::Threads exo_warnings)
foreach(character arm figure)
  add_test(NAME Crowd.${character}_four_threads
    COMMAND exo_crowd ${CMAKE_BINARY_DIR}/crowd/${character}.exo 8 12 4 ${CMAKE_BINARY_DIR}/crowd/${character}-timings.csv)
  set_tests_properties(Crowd.${character}_four_threads PROPERTIES TIMEOUT 600)
endforeach()
