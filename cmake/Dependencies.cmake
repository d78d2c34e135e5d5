# Every dependency comes from a Debian 12 package; nothing is fetched. Each group is looked for only
# when the targets that need it are built: the runtime (exo_core, exo_rig) needs Eigen alone.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)

if(EXO_BUILD_OFFLINE)
  include(${CMAKE_CURRENT_LIST_DIR}/exoskinOfflineDependencies.cmake)
endif()

if(EXO_BUILD_TOOLS)
  find_package(CLI11 REQUIRED)
  find_package(benchmark REQUIRED)
endif()
if(EXO_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
if(EXO_BUILD_VIEWER)
  find_package(CLI11 REQUIRED)  # exo-viewer's command line
  find_package(glfw3 REQUIRED)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)
  pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
endif()
