// viewer/render/shader.h — GLSL 330 core program compilation.
#pragma once

#include <epoxy/gl.h>

#include <string>

namespace exo::viewer {

/// Compiles and links a vertex + fragment program; 0 with the info log in *error on failure.
GLuint CompileProgram(const char* vertex_source, const char* fragment_source, std::string* error);

}  // namespace exo::viewer
