#include "render/capture.h"

#include <stb/stb_image_write.h>

#include <cstring>

#include "exo/core/offline/atomic_file.h"

namespace exo::viewer {

namespace {
void FlipRows(std::vector<std::uint8_t>& rgba, int width, int height) {
  const std::size_t row = static_cast<std::size_t>(width) * 4;
  std::vector<std::uint8_t> tmp(row);
  for (int y = 0; y < height / 2; ++y) {
    std::uint8_t* a = rgba.data() + static_cast<std::size_t>(y) * row;
    std::uint8_t* b = rgba.data() + static_cast<std::size_t>(height - 1 - y) * row;
    std::memcpy(tmp.data(), a, row);
    std::memcpy(a, b, row);
    std::memcpy(b, tmp.data(), row);
  }
}
}  // namespace

OffscreenTarget::~OffscreenTarget() { Release(); }

void OffscreenTarget::Release() {
  if (ms_fbo_) glDeleteFramebuffers(1, &ms_fbo_);
  if (resolve_fbo_) glDeleteFramebuffers(1, &resolve_fbo_);
  const GLuint rbs[] = {ms_color_, ms_depth_, resolve_color_};
  for (GLuint rb : rbs)
    if (rb) glDeleteRenderbuffers(1, &rb);
  ms_fbo_ = ms_color_ = ms_depth_ = resolve_fbo_ = resolve_color_ = 0;
}

bool OffscreenTarget::Create(int width, int height, int samples, std::string* error) {
  Release();
  width_ = width;
  height_ = height;
  glGenFramebuffers(1, &ms_fbo_);
  glGenRenderbuffers(1, &ms_color_);
  glGenRenderbuffers(1, &ms_depth_);
  glBindRenderbuffer(GL_RENDERBUFFER, ms_color_);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples, GL_RGBA8, width, height);
  glBindRenderbuffer(GL_RENDERBUFFER, ms_depth_);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples, GL_DEPTH_COMPONENT24, width, height);
  glBindFramebuffer(GL_FRAMEBUFFER, ms_fbo_);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, ms_color_);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, ms_depth_);
  bool ok = glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE;
  glGenFramebuffers(1, &resolve_fbo_);
  glGenRenderbuffers(1, &resolve_color_);
  glBindRenderbuffer(GL_RENDERBUFFER, resolve_color_);
  glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
  glBindFramebuffer(GL_FRAMEBUFFER, resolve_fbo_);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, resolve_color_);
  ok = ok && glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE;
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  if (!ok && error) *error = "offscreen framebuffer " + std::to_string(width) + "x" + std::to_string(height) + " is incomplete";
  return ok;
}

void OffscreenTarget::Bind() const { glBindFramebuffer(GL_FRAMEBUFFER, ms_fbo_); }

std::vector<std::uint8_t> OffscreenTarget::ReadRgba() const {
  glBindFramebuffer(GL_READ_FRAMEBUFFER, ms_fbo_);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, resolve_fbo_);
  glBlitFramebuffer(0, 0, width_, height_, 0, 0, width_, height_, GL_COLOR_BUFFER_BIT, GL_NEAREST);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, resolve_fbo_);
  std::vector<std::uint8_t> rgba(static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_) * 4);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, width_, height_, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  FlipRows(rgba, width_, height_);
  return rgba;
}

void BindWindowFramebuffer() { glBindFramebuffer(GL_FRAMEBUFFER, 0); }

void FinishGpu() { glFinish(); }

std::string RendererName() {
  const GLubyte* name = glGetString(GL_RENDERER);
  return name ? std::string(reinterpret_cast<const char*>(name)) : std::string("(unknown renderer)");
}

std::vector<std::uint8_t> ReadDefaultFramebuffer(int width, int height) {
  std::vector<std::uint8_t> rgba(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 4);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, width, height, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
  FlipRows(rgba, width, height);
  return rgba;
}

bool WritePng(const std::filesystem::path& path, int width, int height, const std::vector<std::uint8_t>& rgba,
              std::string* error) {
  // Opaque output: force alpha to 255 (the framebuffer's alpha is not meaningful).
  std::vector<std::uint8_t> opaque = rgba;
  for (std::size_t i = 3; i < opaque.size(); i += 4) opaque[i] = 255;
  std::string bytes;
  auto append = [](void* context, void* data, int size) {
    static_cast<std::string*>(context)->append(static_cast<const char*>(data), static_cast<std::size_t>(size));
  };
  stbi_write_png_compression_level = 9;
  if (!stbi_write_png_to_func(append, &bytes, width, height, 4, opaque.data(), width * 4)) {
    if (error) *error = path.string() + ": PNG encoding failed";
    return false;
  }
  try {
    core::WriteFileAtomically(path, bytes);
  } catch (const std::exception& e) {
    if (error) *error = e.what();
    return false;
  }
  return true;
}

}  // namespace exo::viewer
