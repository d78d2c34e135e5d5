# The `exo` command line: one binary, thin subcommands over the libraries.
file(GLOB EXO_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/exo/*.cpp)
add_executable(exo ${EXO_CLI_SOURCES})
target_link_libraries(exo PRIVATE exo_rig_offline exo_core_offline CLI11::CLI11 exo_warnings)

# Asset generator: writes the bundled procedural characters in assets/.
add_executable(exo-gen-assets ${CMAKE_CURRENT_SOURCE_DIR}/gen/gen_assets.cpp)
target_link_libraries(exo-gen-assets PRIVATE exo_rig_offline exo_core_offline exo_warnings)
