# The dependencies of the offline libraries (exo_core_offline, exo_rig_offline), in one place: the
# build (cmake/Dependencies.cmake) and the installed package (exoskinConfig.cmake) both include this
# file, so a dependency added here is found by both; a static offline library's private
# dependencies are part of its link interface, and Package.OfflineConsumer fails when one is missing.
# The includer may define
#   exoskin_find_dependency(<find_package arguments>)   (default: find_package(... REQUIRED))
#   exoskin_dependency_missing(<message>)               (default: a fatal error)
# as the package does (find_dependency; exoskin not found).
if(NOT COMMAND exoskin_find_dependency)
  macro(exoskin_find_dependency)
    find_package(${ARGN} REQUIRED)
  endmacro()
endif()
if(NOT COMMAND exoskin_dependency_missing)
  macro(exoskin_dependency_missing)
    message(FATAL_ERROR ${ARGN})
  endmacro()
endif()

exoskin_find_dependency(nlohmann_json 3.10)

# CGAL is header-only; keep it inside few translation units of the offline targets.
exoskin_find_dependency(CGAL)

# glTF: parsed with nlohmann-json (exo_rig_offline); compressed geometry decoded with Draco
# (KHR_draco_mesh_compression) and meshoptimizer (EXT_meshopt_compression).
# Ceres (one translation unit in each offline library: exo_rig_offline's fitting, exo_core_offline's
# volume-preserving FFD): Debian 12 ships the static libceres.a with glog, so it is part of both
# offline libraries' link interfaces.
exoskin_find_dependency(Ceres)

exoskin_find_dependency(draco)
exoskin_find_dependency(meshoptimizer)

# OpenSubdiv: Debian's OpenSubdivConfig.cmake names static libraries the package does not ship,
# so find the shared library and headers directly and make an imported target.
if(NOT TARGET exo::opensubdiv)
  find_library(EXO_OSD_CPU_LIBRARY osdCPU)
  find_path(EXO_OSD_INCLUDE_DIR opensubdiv/far/topologyRefiner.h)
  if(NOT EXO_OSD_CPU_LIBRARY OR NOT EXO_OSD_INCLUDE_DIR)
    exoskin_dependency_missing("OpenSubdiv not found: libosdCPU and opensubdiv/far/topologyRefiner.h (Debian: libosd-dev)")
  endif()
  add_library(exo::opensubdiv UNKNOWN IMPORTED)
  set_target_properties(exo::opensubdiv PROPERTIES
    IMPORTED_LOCATION ${EXO_OSD_CPU_LIBRARY}
    INTERFACE_INCLUDE_DIRECTORIES ${EXO_OSD_INCLUDE_DIR})
endif()

# CHOLMOD (SuiteSparse): the heat method's sparse Cholesky factorisations (geodesic_distances.cpp,
# through Eigen's CholmodSupport). Debian 12's SuiteSparse 5.12 ships no CMake package, so find the
# library and header directly and make an imported target (libcholmod pulls AMD, COLAMD, CAMD,
# CCOLAMD and SuiteSparse_config in through its own dependencies).
if(NOT TARGET exo::cholmod)
  find_library(EXO_CHOLMOD_LIBRARY cholmod)
  find_path(EXO_CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse)
  if(NOT EXO_CHOLMOD_LIBRARY OR NOT EXO_CHOLMOD_INCLUDE_DIR)
    exoskin_dependency_missing("CHOLMOD not found: libcholmod and suitesparse/cholmod.h (Debian: libsuitesparse-dev)")
  endif()
  add_library(exo::cholmod UNKNOWN IMPORTED)
  set_target_properties(exo::cholmod PROPERTIES
    IMPORTED_LOCATION ${EXO_CHOLMOD_LIBRARY}
    INTERFACE_INCLUDE_DIRECTORIES ${EXO_CHOLMOD_INCLUDE_DIR})
endif()
