# `cmake --install`: headers, libraries, the exo and exo-viewer programs, docs, the CMake package
# (find_package(exoskin CONFIG)) and a pkg-config file for the runtime. Components:
#   runtime  exo_core, exo_rig, their headers, the CMake package files, exoskin.pc
#   offline  exo_core_offline, exo_rig_offline and their headers (exo/*/offline/)
#   tools    exo;  viewer  exo-viewer;  docs  README, LICENSE, docs/
include(CMakePackageConfigHelpers)
set(EXO_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/exoskin)

install(TARGETS exo_core exo_rig EXPORT exoskinTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT runtime
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT runtime
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT runtime)
install(DIRECTORY ${CMAKE_SOURCE_DIR}/core/include/ ${CMAKE_SOURCE_DIR}/rig/include/ ${EXO_GENERATED_INCLUDE_DIR}/
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT runtime
  FILES_MATCHING PATTERN "*.h" PATTERN "offline" EXCLUDE)
install(EXPORT exoskinTargets NAMESPACE exoskin:: DESTINATION ${EXO_INSTALL_CMAKEDIR} COMPONENT runtime)

if(EXO_BUILD_OFFLINE)
  install(TARGETS exo_core_offline exo_rig_offline EXPORT exoskinOfflineTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT offline
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT offline
    RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT offline)
  install(DIRECTORY ${CMAKE_SOURCE_DIR}/core/include/exo/core/offline
    DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/exo/core COMPONENT offline FILES_MATCHING PATTERN "*.h")
  install(DIRECTORY ${CMAKE_SOURCE_DIR}/rig/include/exo/rig/offline
    DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/exo/rig COMPONENT offline FILES_MATCHING PATTERN "*.h")
  install(EXPORT exoskinOfflineTargets NAMESPACE exoskin:: DESTINATION ${EXO_INSTALL_CMAKEDIR} COMPONENT offline)
  install(FILES ${CMAKE_SOURCE_DIR}/cmake/exoskinOfflineDependencies.cmake
    DESTINATION ${EXO_INSTALL_CMAKEDIR} COMPONENT offline)
endif()

configure_package_config_file(${CMAKE_SOURCE_DIR}/cmake/exoskinConfig.cmake.in
  ${CMAKE_BINARY_DIR}/exoskinConfig.cmake INSTALL_DESTINATION ${EXO_INSTALL_CMAKEDIR})
# 0.x: only the same minor version is compatible; from 1.0 on, the same major version.
if(PROJECT_VERSION_MAJOR EQUAL 0)
  set(EXO_VERSION_COMPATIBILITY SameMinorVersion)
else()
  set(EXO_VERSION_COMPATIBILITY SameMajorVersion)
endif()
write_basic_package_version_file(${CMAKE_BINARY_DIR}/exoskinConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY ${EXO_VERSION_COMPATIBILITY})
install(FILES ${CMAKE_BINARY_DIR}/exoskinConfig.cmake ${CMAKE_BINARY_DIR}/exoskinConfigVersion.cmake
  DESTINATION ${EXO_INSTALL_CMAKEDIR} COMPONENT runtime)

# The .pc file finds the prefix from its own folder, so an installed tree can be moved.
if(IS_ABSOLUTE ${CMAKE_INSTALL_LIBDIR})
  set(EXO_PC_PREFIX ${CMAKE_INSTALL_PREFIX})
else()
  file(RELATIVE_PATH EXO_PC_PREFIX /prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig /prefix)
  set(EXO_PC_PREFIX "\${pcfiledir}/${EXO_PC_PREFIX}")
endif()
configure_file(${CMAKE_SOURCE_DIR}/cmake/exoskin.pc.in ${CMAKE_BINARY_DIR}/exoskin.pc @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/exoskin.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT runtime)

if(TARGET exo)
  install(TARGETS exo RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT tools)
endif()
if(TARGET exo-viewer)
  install(TARGETS exo-viewer RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT viewer)
endif()
install(FILES ${CMAKE_SOURCE_DIR}/README.md ${CMAKE_SOURCE_DIR}/LICENSE
  DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT docs)
install(DIRECTORY ${CMAKE_SOURCE_DIR}/docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs COMPONENT docs)
