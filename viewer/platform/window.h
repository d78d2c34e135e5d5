// viewer/platform/window.h — the GLFW window with its OpenGL 3.3 core context and the Dear ImGui
// platform/renderer backends. Setup: GLFW → window + context → ImGui context → GLFW backend →
// OpenGL3 backend; teardown runs in reverse order.
#pragma once

#include <string>
#include <vector>

struct GLFWwindow;

namespace exo::viewer {

class Window {
 public:
  Window() = default;
  ~Window();
  Window(const Window&) = delete;
  Window& operator=(const Window&) = delete;

  /// Opens the window (hidden when !visible: for --screenshot and --script). False with a reason.
  bool Create(int width, int height, const char* title, bool visible, std::string* error);

  GLFWwindow* handle() const { return window_; }
  void SetTitle(const std::string& title);
  void FramebufferSize(int* width, int* height) const;

  /// Polls events; returns the files dropped on the window since the last call.
  std::vector<std::string> PollEvents();
  /// The user asked to close (window button, Alt+F4); the viewer decides (unsaved-changes prompt).
  bool close_requested() const { return close_requested_; }
  void clear_close_request() { close_requested_ = false; }

  /// Starts an ImGui frame. With width > 0 the frame is laid out for that size instead of the
  /// window's (offscreen screenshots of the whole UI).
  void BeginUiFrame(int width = 0, int height = 0);
  /// Renders the ImGui draw data into the bound framebuffer.
  void RenderUi();
  /// Renders the draw data of the last ImGui::Render() again (offscreen captures), without ending a frame.
  void RenderUiDrawData();
  void SwapBuffers();

 private:
  GLFWwindow* window_ = nullptr;
  bool glfw_ = false, imgui_ = false;
  bool close_requested_ = false;
  std::vector<std::string> dropped_;
};

}  // namespace exo::viewer
