# exo-viewer: GLFW + OpenGL 3.3 core (libepoxy) + Dear ImGui. Three layers, each its own library:
#   exo_viewer_render  scene, shaders, camera, picking, offscreen capture (OpenGL only, no GLFW)
#   exo_viewer_app     the document: model, deformer spec, selection, undo/redo, save, autosave,
#                      scripted actions (the libraries' public API only; no GL, no GLFW)
#   exo-viewer         the platform: window, input, ImGui frame and panels, command line (CLI11)
# Only exo_viewer_render and the platform's window glue (platform/window.cpp) call OpenGL.
add_library(exo_viewer_render STATIC
  render/camera.cpp render/picking.cpp render/shader.cpp render/scene_renderer.cpp
  render/capture.cpp render/viewport.cpp)
target_include_directories(exo_viewer_render PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(exo_viewer_render PUBLIC exo_core_offline PkgConfig::EPOXY PRIVATE stb exo_warnings)

file(GLOB EXO_VIEWER_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/app/*.cpp)
add_library(exo_viewer_app STATIC ${EXO_VIEWER_APP_SOURCES})
target_include_directories(exo_viewer_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(exo_viewer_app PUBLIC exo_rig_offline exo_core_offline PRIVATE stb exo_warnings)

file(GLOB EXO_VIEWER_PLATFORM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/platform/*.cpp)
add_executable(exo-viewer main.cpp ${EXO_VIEWER_PLATFORM_SOURCES})
target_link_libraries(exo-viewer PRIVATE exo_viewer_app exo_viewer_render CLI11::CLI11 glfw PkgConfig::IMGUI
  PkgConfig::EPOXY ${CMAKE_DL_LIBS} exo_warnings)
