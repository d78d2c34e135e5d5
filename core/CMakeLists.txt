# exo_core: the runtime (Eigen and the standard library only).
file(GLOB EXO_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(exo_core STATIC ${EXO_CORE_SOURCES})
target_include_directories(exo_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(exo_core PUBLIC Eigen3::Eigen Threads::Threads PRIVATE exo_warnings)

# exo_core_offline: readers, spec parsing and binders; may use CGAL and OpenSubdiv in its .cpp files.
file(GLOB EXO_CORE_OFFLINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/offline/*.cpp)
add_library(exo_core_offline STATIC ${EXO_CORE_OFFLINE_SOURCES})
target_link_libraries(exo_core_offline
  PUBLIC exo_core nlohmann_json::nlohmann_json
  PRIVATE exo_warnings CGAL::CGAL exo::opensubdiv)

# The FFD apply kernel's AVX2/FMA build: this one file only, chosen at run time (ffd.cpp).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|i.86")
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/ffd_kernel_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
endif()
