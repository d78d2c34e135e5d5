// tests/viewer/viewer_test_util.h — running exo-viewer under xvfb-run and reading its PNGs.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <unistd.h>

#include "test_util.h"

namespace exo::test {

/// True when xvfb-run is on the PATH (the viewer needs an X display with GL 3.3).
inline bool HaveXvfb() { return Run("command -v xvfb-run").exit_code == 0; }

/// First statement of a viewer test: skips without xvfb-run (fails under EXO_REQUIRE_SHARED=1).
#define EXO_NEED_XVFB()                                                                        \
  do {                                                                                         \
    if (!::exo::test::HaveXvfb()) {                                                            \
      if (::exo::test::RequireShared()) FAIL() << "xvfb-run is missing (EXO_REQUIRE_SHARED=1)"; \
      GTEST_SKIP() << "xvfb-run not found; install xvfb to run the viewer tests";             \
    }                                                                                          \
  } while (0)

/// The environment every viewer run gets: LeakSanitizer suppressions for Mesa/llvmpipe and X
/// (.ci/lsan.supp; only read by sanitizer builds), no shader cache writes into $HOME.
///
/// Sanitizer builds check the viewer process for leaks (EXO_VIEWER_LSAN=0 turns it off). The
/// suppressions name only the GL, X and LLVM libraries, which keep driver state alive until exit;
/// the sanitizer build marks them RTLD_NODELETE (viewer/platform/sanitizer_support.cpp) so their
/// allocations are attributed to them and not to "<unknown module>".
inline bool ViewerLeakChecks() {
  const char* want = std::getenv("EXO_VIEWER_LSAN");
  return !(want && std::string(want) == "0");
}

inline std::string ViewerEnv() {
  std::string lsan = "suppressions=" + (SourceDir() / ".ci" / "lsan.supp").string() + ":print_suppressions=0";
  if (const char* old = std::getenv("LSAN_OPTIONS")) lsan += std::string(":") + old;
  std::string asan = ViewerLeakChecks() ? "detect_leaks=1" : "detect_leaks=0";
  if (const char* old = std::getenv("ASAN_OPTIONS")) asan = std::string(old) + ":" + asan;
  return "env LSAN_OPTIONS='" + lsan + "' ASAN_OPTIONS='" + asan + "' MESA_SHADER_CACHE_DISABLE=true ";
}

/// LeakSanitizer's own stop-the-world tracer failed, not the program: it crashed while suspending
/// the threads at exit ("Tracer caught signal 11"), before any leak was looked for. A known,
/// rare failure of the sanitizer runtime that no suppression can address.
inline bool LeakTracerFailed(const std::string& output) {
  return output.find("Tracer caught signal") != std::string::npos &&
         output.find("LeakSanitizer has encountered a fatal error") != std::string::npos;
}

/// `exo-viewer ARGS` under `xvfb-run -a`. `prefix` runs inside the X session before the viewer
/// (e.g. "ulimit -f 1;").
///
/// xvfb-run is given its X authority file (-f, a file named after this process in the temporary
/// directory, removed after the run), so it makes no temporary directory of its own: removing that
/// directory at exit failed now and then under parallel tests ("problem while cleaning up
/// temporary directory", exit 5, whatever the viewer's exit code was). A run whose leak tracer
/// crashed (LeakTracerFailed) runs once more; a leak, or any other failure, is reported as it is.
inline RunResult Viewer(const std::string& args, const std::string& prefix = "") {
  const std::string viewer = (BinDir() / "exo-viewer").string();
  const std::string inner = prefix + " exec " + ViewerEnv() + viewer + " " + args;
  std::string quoted;  // single-quote the inner command for sh -c
  for (char c : inner) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
  // ctest runs tests in parallel: start the search for a free display at a number of this
  // process's own (xvfb-run -a then takes the next free one), and retry if Xvfb lost a race.
  const std::string server = std::to_string(100 + static_cast<int>(getpid() % 800));
  static int runs = 0;
  const std::filesystem::path auth = std::filesystem::temp_directory_path() /
                                     ("exo-viewer-xauth-" + std::to_string(getpid()) + "-" + std::to_string(++runs));
  RunResult r;
  for (int attempt = 0; attempt < 3; ++attempt) {
    r = Run("xvfb-run -a -n " + server + " -f " + ShellQuote(auth) + " -s '-screen 0 1600x1200x24' sh -c '" + quoted + "'");
    if (r.output.find("Xvfb failed to start") != std::string::npos) continue;
    if (LeakTracerFailed(r.output) && attempt == 0) {
      std::fprintf(stderr, "viewer run: LeakSanitizer's tracer crashed at exit; running it once more\n");
      continue;
    }
    break;
  }
  std::error_code ignored;
  std::filesystem::remove(auth, ignored);
  return r;
}

struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgba;  ///< width by height by 4, rows top first
  bool empty() const { return rgba.empty(); }
  const std::uint8_t* at(int x, int y) const { return rgba.data() + 4 * (static_cast<std::size_t>(y) * width + x); }
};

/// Reads a PNG (stb_image); empty on failure.
Image ReadPng(const std::filesystem::path& path);

/// The viewer's documented flat background, sRGB 8-bit: #383B40 (docs/viewer.md).
inline constexpr int kBackgroundRgb[3] = {56, 59, 64};

/// Pixels that are not the background (any channel off by more than 6).
inline bool IsForeground(const std::uint8_t* p) {
  for (int c = 0; c < 3; ++c)
    if (std::abs(static_cast<int>(p[c]) - kBackgroundRgb[c]) > 6) return true;
  return false;
}

struct Coverage {
  long total = 0;   ///< foreground pixels in the image
  long inside = 0;  ///< of those, inside the box
};
/// Foreground pixels in the whole image and inside [x0, x1) by [y0, y1) given as fractions.
inline Coverage Foreground(const Image& im, double x0, double y0, double x1, double y1) {
  Coverage c;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) {
      if (!IsForeground(im.at(x, y))) continue;
      ++c.total;
      if (x >= x0 * im.width && x < x1 * im.width && y >= y0 * im.height && y < y1 * im.height) ++c.inside;
    }
  return c;
}

/// Number of pixels whose colour differs at all.
inline long DifferentPixels(const Image& a, const Image& b) {
  if (a.width != b.width || a.height != b.height) return -1;
  long n = 0;
  for (std::size_t i = 0; i < a.rgba.size(); i += 4)
    if (a.rgba[i] != b.rgba[i] || a.rgba[i + 1] != b.rgba[i + 1] || a.rgba[i + 2] != b.rgba[i + 2]) ++n;
  return n;
}

}  // namespace exo::test
