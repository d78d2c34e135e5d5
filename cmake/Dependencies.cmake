# Every dependency comes from a Debian 12 package; nothing is fetched.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Threads REQUIRED)

# CGAL is header-only; keep it inside few translation units of the offline targets.
find_package(CGAL REQUIRED)

# OpenSubdiv: Debian's OpenSubdivConfig.cmake names static libraries the package does not ship,
# so find the shared library and headers directly and make an imported target.
find_library(EXO_OSD_CPU_LIBRARY osdCPU REQUIRED)
find_path(EXO_OSD_INCLUDE_DIR opensubdiv/far/topologyRefiner.h REQUIRED)
if(NOT TARGET exo::opensubdiv)
  add_library(exo::opensubdiv UNKNOWN IMPORTED)
  set_target_properties(exo::opensubdiv PROPERTIES
    IMPORTED_LOCATION ${EXO_OSD_CPU_LIBRARY}
    INTERFACE_INCLUDE_DIRECTORIES ${EXO_OSD_INCLUDE_DIR})
endif()

# glTF: parsed with nlohmann-json (exo_rig_offline); compressed geometry decoded with Draco
# (KHR_draco_mesh_compression) and meshoptimizer (EXT_meshopt_compression).
find_package(draco REQUIRED)
find_package(meshoptimizer REQUIRED)

if(EXO_BUILD_TOOLS)
  find_package(CLI11 REQUIRED)
  find_package(benchmark REQUIRED)
endif()
if(EXO_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
if(EXO_BUILD_VIEWER)
  find_package(glfw3 REQUIRED)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)
  pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
endif()
