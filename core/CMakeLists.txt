# exo_core: the runtime (Eigen and the standard library only).
file(GLOB EXO_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(exo_core ${EXO_CORE_SOURCES})
target_include_directories(exo_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${EXO_GENERATED_INCLUDE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(exo_core PUBLIC cxx_std_20)
target_link_libraries(exo_core PUBLIC Eigen3::Eigen Threads::Threads)
exo_use_warnings(exo_core)
set_target_properties(exo_core PROPERTIES EXPORT_NAME core)

# The cage kernels' dense rows give the portable kernel's bits only without FMA contraction (GCC
# contracts a multiply and an add in C++ once FMA is enabled, intrinsics included); their other
# sums use explicit fused multiply-adds.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/cage_kernel_avx2.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/cage_kernel_avx512.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)

if(NOT EXO_BUILD_OFFLINE)
  return()
endif()

# exo_core_offline: readers, spec parsing and binders; may use CGAL and OpenSubdiv in its .cpp files.
file(GLOB EXO_CORE_OFFLINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/offline/*.cpp)
add_library(exo_core_offline ${EXO_CORE_OFFLINE_SOURCES})
target_link_libraries(exo_core_offline
  PUBLIC exo_core nlohmann_json::nlohmann_json
  PRIVATE CGAL::CGAL exo::opensubdiv exo::cholmod)
exo_use_warnings(exo_core_offline)
set_target_properties(exo_core_offline PROPERTIES EXPORT_NAME core_offline)

# CGAL 5.5's Eigen_sparse_matrix default constructor leaves its `m_is_symmetric` bool
# uninitialised and Heat_method_3 swaps such a matrix (update_kronecker_delta), which UBSan's
# `bool` check reports from inside CGAL's headers. Only that check, only in the CGAL unit.
if(EXO_SANITIZE)
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/offline/geodesic_distances.cpp
    PROPERTIES COMPILE_OPTIONS -fno-sanitize=bool)
endif()
# The mean value coordinates' per-edge loop vectorises only without errno, FP traps and CGAL's
# -frounding-math (these files use no CGAL). Its builds (mean_value_kernel.h) give the same bits
# only without FMA contraction, which GCC does by default in C++ once FMA is enabled. Its lanes
# kernels pass 32- and 64-byte vectors between inline functions of a file (-Wno-psabi: no ABI is crossed).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/offline/mean_value.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/offline/mean_value_avx2.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/offline/mean_value_avx512.cpp
  PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math;-fno-rounding-math;-ffp-contract=off;-Wno-psabi")

# exo_core_offline's one Ceres translation unit (volume-preserving FFD, exo/core/offline/ffd_volume.h),
# apart so that Ceres' and glog's usage requirements stay out of the other sources (as in rig/).
add_library(exo_core_offline_ceres OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/src/offline/ceres/ffd_volume.cpp)
target_link_libraries(exo_core_offline_ceres PRIVATE exo_core Ceres::ceres)
target_include_directories(exo_core_offline_ceres PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
exo_use_warnings(exo_core_offline_ceres)
target_sources(exo_core_offline PRIVATE $<TARGET_OBJECTS:exo_core_offline_ceres>)
target_link_libraries(exo_core_offline PRIVATE $<LINK_ONLY:Ceres::ceres>)
