// viewer/render/viewport.h — the part of the framebuffer drawn into (the split view draws two skins
// side by side: SceneRenderer::BeginFrame clears the whole frame, then each half is drawn with its
// own viewport).
#pragma once

namespace exo::viewer {

/// glViewport(x, y, width, height), pixels from the bottom left.
void SetViewport(int x, int y, int width, int height);

}  // namespace exo::viewer
