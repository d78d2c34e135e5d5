#include "render/shader.h"

#include <vector>

namespace exo::viewer {

namespace {
GLuint CompileStage(GLenum stage, const char* source, std::string* error) {
  const GLuint s = glCreateShader(stage);
  glShaderSource(s, 1, &source, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    GLint n = 0;
    glGetShaderiv(s, GL_INFO_LOG_LENGTH, &n);
    std::vector<char> log(static_cast<std::size_t>(n) + 1, '\0');
    glGetShaderInfoLog(s, n, nullptr, log.data());
    if (error) *error = std::string(stage == GL_VERTEX_SHADER ? "vertex" : "fragment") + " shader: " + log.data();
    glDeleteShader(s);
    return 0;
  }
  return s;
}
}  // namespace

GLuint CompileProgram(const char* vertex_source, const char* fragment_source, std::string* error) {
  const GLuint vs = CompileStage(GL_VERTEX_SHADER, vertex_source, error);
  if (!vs) return 0;
  const GLuint fs = CompileStage(GL_FRAGMENT_SHADER, fragment_source, error);
  if (!fs) {
    glDeleteShader(vs);
    return 0;
  }
  const GLuint p = glCreateProgram();
  glAttachShader(p, vs);
  glAttachShader(p, fs);
  glLinkProgram(p);
  glDeleteShader(vs);
  glDeleteShader(fs);
  GLint ok = 0;
  glGetProgramiv(p, GL_LINK_STATUS, &ok);
  if (!ok) {
    GLint n = 0;
    glGetProgramiv(p, GL_INFO_LOG_LENGTH, &n);
    std::vector<char> log(static_cast<std::size_t>(n) + 1, '\0');
    glGetProgramInfoLog(p, n, nullptr, log.data());
    if (error) *error = std::string("link: ") + log.data();
    glDeleteProgram(p);
    return 0;
  }
  return p;
}

}  // namespace exo::viewer
