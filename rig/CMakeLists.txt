# exo_rig: skeletons, poses, skinning jobs (runtime: Eigen + exo_core only).
file(GLOB EXO_RIG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(exo_rig STATIC ${EXO_RIG_SOURCES})
target_include_directories(exo_rig PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(exo_rig PUBLIC exo_core PRIVATE exo_warnings)

# exo_rig_offline: glTF import/export (nlohmann-json; Draco and meshoptimizer decode compressed
# files), rig files.
file(GLOB EXO_RIG_OFFLINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/offline/*.cpp)
add_library(exo_rig_offline STATIC ${EXO_RIG_OFFLINE_SOURCES})
target_link_libraries(exo_rig_offline
  PUBLIC exo_rig exo_core_offline
  PRIVATE exo_warnings draco::draco meshoptimizer::meshoptimizer)
