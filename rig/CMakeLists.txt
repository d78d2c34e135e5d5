# exo_rig: skeletons, poses, skinning jobs (runtime: Eigen + exo_core only).
file(GLOB EXO_RIG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(exo_rig ${EXO_RIG_SOURCES})
target_include_directories(exo_rig PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(exo_rig PUBLIC exo_core)
exo_use_warnings(exo_rig)
set_target_properties(exo_rig PROPERTIES EXPORT_NAME rig)
# The 8- and 16-lane DQS kernels compute what the portable one does, operation for operation, only
# without FMA contraction, which GCC does by default in C++ once FMA is enabled; the AVX-512 LBS
# build computes what the AVX2 one does (its fused multiply-adds written out).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/skinning_dqs_avx2.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/skinning_dqs_avx512.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/skinning_lbs_avx512.cpp
  PROPERTIES COMPILE_OPTIONS -ffp-contract=off)

if(NOT EXO_BUILD_OFFLINE)
  return()
endif()

# exo_rig_offline: glTF import/export (nlohmann-json; Draco and meshoptimizer decode compressed
# files), rig files.
file(GLOB EXO_RIG_OFFLINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/offline/*.cpp)
list(REMOVE_ITEM EXO_RIG_OFFLINE_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/offline/fit.cpp)
add_library(exo_rig_offline ${EXO_RIG_OFFLINE_SOURCES})
target_link_libraries(exo_rig_offline PUBLIC exo_rig exo_core_offline)
target_link_libraries(exo_rig_offline PRIVATE draco::draco meshoptimizer::meshoptimizer)
exo_use_warnings(exo_rig_offline)
set_target_properties(exo_rig_offline PROPERTIES EXPORT_NAME rig_offline)

# The one CGAL translation unit of exo_rig_offline (self-intersections for exo/rig/offline/quality.h),
# compiled apart so that CGAL's options (-frounding-math) stay out of the other sources.
add_library(exo_rig_offline_cgal OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/src/offline/cgal/self_intersections.cpp)
target_link_libraries(exo_rig_offline_cgal PRIVATE exo_rig CGAL::CGAL)
target_include_directories(exo_rig_offline_cgal PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
exo_use_warnings(exo_rig_offline_cgal)
target_sources(exo_rig_offline PRIVATE $<TARGET_OBJECTS:exo_rig_offline_cgal>)
target_link_libraries(exo_rig_offline PRIVATE $<LINK_ONLY:CGAL::CGAL>)

# The one Ceres translation unit (fitting, exo/rig/offline/fit.h), apart like CGAL's so that Ceres'
# and glog's usage requirements stay out of the other sources. Debian 12 ships the static libceres.a
# with glog; its CMake config brings both (found in cmake/exoskinOfflineDependencies.cmake).
add_library(exo_rig_offline_ceres OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/src/offline/fit.cpp)
target_link_libraries(exo_rig_offline_ceres PRIVATE exo_rig exo_core_offline Ceres::ceres)
target_include_directories(exo_rig_offline_ceres PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
exo_use_warnings(exo_rig_offline_ceres)
target_sources(exo_rig_offline PRIVATE $<TARGET_OBJECTS:exo_rig_offline_ceres>)
target_link_libraries(exo_rig_offline PRIVATE $<LINK_ONLY:Ceres::ceres>)
