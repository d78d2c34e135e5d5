// exo-viewer [FILE.obj|.gltf|.glb] [--spec DEFORMERS.json] [--screenshot OUT.png [--time T] [--animation A]
//            [--size WxH] [--camera front|side|top|three-quarter] [--ui] [--no-grid]] [--script FILE]
// A thin main over platform/viewer.h; the command line is parsed with CLI11 (`exo-viewer --help`).
// Exit codes: 0 ok (and --help), 1 a scripted action did not do what was expected, 2 bad command
// line (an --animation the model does not have too), script or (with --screenshot) input file,
// 3 no OpenGL 3.3 context.
#include <CLI/CLI.hpp>

#include <cmath>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <string>

#include "app/script.h"
#include "platform/viewer.h"

namespace {

int Usage(const std::string& message) {
  std::cerr << "exo-viewer: " << message << "\nrun exo-viewer --help for the options\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  // A write beyond a file size limit must fail the save (and leave the old file), not kill us.
  std::signal(SIGXFSZ, SIG_IGN);
  exo::viewer::ViewerOptions options;
  std::string model, spec, rig, screenshot, script, size, camera, animation;
  double time = 0.0;
  bool with_ui = false, no_grid = false, no_overlays = false;

  CLI::App app{"exo-viewer: view and edit a character's deformers (docs/viewer.md).", "exo-viewer"};
  app.add_option("model", model, "The model: FILE.obj, FILE.gltf or FILE.glb");
  app.add_option("--spec", spec, "A deformer spec (docs/deform-spec.md) to apply to the model");
  app.add_option("--rig", rig, "A rig file (NAME.rig.json, docs/rig.md) for the glTF character: its skin is shown");
  app.add_option("--screenshot", screenshot,
                 "Render one frame offscreen to a PNG and exit (with --script: after the script)");
  app.add_option("--script", script, "Replay UI actions from a JSON list (docs/viewer.md) and exit");
  app.add_option("--size", size, "Window, screenshot and script frame size, WxH (16..8192)");
  app.add_option("--camera", camera, "The view: front, side, top or three-quarter");
  app.add_option("--time", time, "Animation time of the screenshot, seconds");
  app.add_option("--animation", animation, "Animation of the screenshot, by name or index");
  app.add_flag("--ui", with_ui, "Draw the panels in the screenshot too");
  app.add_flag("--no-grid", no_grid, "No ground grid");
  app.add_flag("--no-overlays", no_overlays, "No skeleton, lattice or cage overlays");
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::cout << app.help();
    return 0;
  } catch (const CLI::ParseError& e) {
    return Usage(e.what());
  }

  if (!std::isfinite(time)) return Usage("--time: expected a finite number, got " + std::to_string(time));
  options.model = model;
  options.spec = spec;
  options.rig = rig;
  options.animation = animation;
  options.time = time;
  options.grid = !no_grid;
  options.overlays = !no_overlays;
  if (!camera.empty()) {
    options.camera = exo::viewer::ParseViewPreset(camera.c_str());
    if (!options.camera) return Usage("--camera: expected front, side, top or three-quarter, got \"" + camera + "\"");
  }
  if (!size.empty()) {
    int w = 0, h = 0;
    char tail = 0;
    if (std::sscanf(size.c_str(), "%dx%d%c", &w, &h, &tail) != 2 || w < 16 || h < 16 || w > 8192 || h > 8192)
      return Usage("--size: expected WxH (16..8192), got \"" + size + "\"");
    options.width = w;
    options.height = h;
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
  if (viewer.had_argument_error()) return 2;  // the message is printed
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
