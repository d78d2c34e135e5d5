#include "render/viewport.h"

#include <epoxy/gl.h>

namespace exo::viewer {

void SetViewport(int x, int y, int width, int height) { glViewport(x, y, width, height); }

}  // namespace exo::viewer
