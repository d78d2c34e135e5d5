// viewer/render/capture.h — offscreen rendering and PNG output for --screenshot.
//
// An OffscreenTarget is a framebuffer object (4× multisampled colour + depth, resolved into a
// single-sampled RGBA8 one), so a frame renders at any size whatever the window or display.
#pragma once

#include <epoxy/gl.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace exo::viewer {

class OffscreenTarget {
 public:
  OffscreenTarget() = default;
  ~OffscreenTarget();
  OffscreenTarget(const OffscreenTarget&) = delete;
  OffscreenTarget& operator=(const OffscreenTarget&) = delete;

  /// Creates (or re-creates) the framebuffers; needs a current GL context.
  bool Create(int width, int height, int samples, std::string* error);
  /// Binds the multisampled framebuffer for drawing.
  void Bind() const;
  /// Resolves and reads the colour: width by height by 4 bytes, RGBA, rows top first.
  std::vector<std::uint8_t> ReadRgba() const;
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  void Release();
  int width_ = 0, height_ = 0;
  GLuint ms_fbo_ = 0, ms_color_ = 0, ms_depth_ = 0, resolve_fbo_ = 0, resolve_color_ = 0;
};

/// Binds the window's own framebuffer (framebuffer 0) for drawing.
void BindWindowFramebuffer();
/// Waits until the GPU has finished every command given so far (for frame timings).
void FinishGpu();
/// The OpenGL renderer's name (GL_RENDERER), e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
std::string RendererName();

/// Reads the currently bound draw framebuffer's colour (e.g. the window's), rows top first.
std::vector<std::uint8_t> ReadDefaultFramebuffer(int width, int height);

/// Writes width by height RGBA pixels (rows top first) as PNG. False with a reason on failure.
bool WritePng(const std::filesystem::path& path, int width, int height, const std::vector<std::uint8_t>& rgba,
              std::string* error);

}  // namespace exo::viewer
