// exo-viewer [FILE.obj|.gltf|.glb] [--spec DEFORMERS.json] [--screenshot OUT.png [--time T] [--animation A]
//            [--size WxH] [--camera front|side|top|three-quarter] [--ui] [--no-grid]] [--script FILE]
// A thin main over platform/viewer.h. Exit codes: 0 ok, 1 a scripted action did not do what was
// expected, 2 bad command line, script or (with --screenshot) input file, 3 no OpenGL 3.3 context.
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>

#include "app/script.h"
#include "platform/viewer.h"

namespace {

const char* kUsage =
    "usage: exo-viewer [FILE.obj|FILE.gltf|FILE.glb] [--spec DEFORMERS.json]\n"
    "                  [--screenshot OUT.png] [--size WxH] [--camera front|side|top|three-quarter]\n"
    "                  [--time T] [--animation A] [--ui] [--no-grid] [--no-overlays]\n"
    "                  [--script ACTIONS.json]\n"
    "  --screenshot  render one frame offscreen to a PNG and exit (with --script: after the script)\n"
    "  --script      replay UI actions from a JSON list (docs/viewer.md) and exit\n"
    "  --ui          draw the panels in the screenshot too\n";

int Usage(const std::string& message) {
  std::cerr << "exo-viewer: " << message << "\n" << kUsage;
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  // A write beyond a file size limit must fail the save (and leave the old file), not kill us.
  std::signal(SIGXFSZ, SIG_IGN);
  exo::viewer::ViewerOptions options;
  std::string screenshot, script;
  bool with_ui = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* what) -> const char* {
      if (i + 1 >= argc) return nullptr;
      (void)what;
      return argv[++i];
    };
    if (a == "-h" || a == "--help") {
      std::cout << kUsage;
      return 0;
    } else if (a == "--spec" || a == "--screenshot" || a == "--script" || a == "--size" || a == "--camera" ||
               a == "--time" || a == "--animation") {
      const char* v = value(a.c_str());
      if (!v) return Usage(a + " needs a value");
      if (a == "--spec") options.spec = v;
      else if (a == "--screenshot") screenshot = v;
      else if (a == "--script") script = v;
      else if (a == "--animation") options.animation = v;
      else if (a == "--time") {
        char* end = nullptr;
        options.time = std::strtod(v, &end);
        if (!end || *end) return Usage("--time: expected seconds, got \"" + std::string(v) + "\"");
      } else if (a == "--camera") {
        options.camera = exo::viewer::ParseViewPreset(v);
        if (!options.camera) return Usage("--camera: expected front, side, top or three-quarter");
      } else {
        int w = 0, h = 0;
        if (std::sscanf(v, "%dx%d", &w, &h) != 2 || w < 16 || h < 16 || w > 8192 || h > 8192)
          return Usage("--size: expected WxH (16..8192), got \"" + std::string(v) + "\"");
        options.width = w;
        options.height = h;
      }
    } else if (a == "--ui") {
      with_ui = true;
    } else if (a == "--no-grid") {
      options.grid = false;
    } else if (a == "--no-overlays") {
      options.overlays = false;
    } else if (!a.empty() && a[0] == '-') {
      return Usage("unknown option " + a);
    } else if (options.model.empty()) {
      options.model = a;
    } else {
      return Usage("more than one model file");
    }
  }
  const bool batch = !screenshot.empty() || !script.empty();
  options.visible = !batch;

  std::vector<exo::viewer::ScriptAction> actions;
  if (!script.empty()) {
    try {
      actions = exo::viewer::ReadScript(script);
    } catch (const std::exception& e) {
      std::cerr << "exo-viewer: " << e.what() << "\n";
      return 2;
    }
  }

  exo::viewer::Viewer viewer(options);
  std::string error;
  if (!viewer.Init(&error)) {
    std::cerr << "exo-viewer: " << error << "\n";
    return 3;
  }
  if (!batch) return viewer.Run();

  int code = 0;
  if (!script.empty()) code = viewer.RunScript(actions);
  if (!screenshot.empty()) {
    if (!viewer.Screenshot(screenshot, with_ui, &error)) {
      std::cerr << "exo-viewer: " << error << "\n";
      return 2;
    }
    if (script.empty() && viewer.had_load_error()) code = 2;
  }
  return code;
}
