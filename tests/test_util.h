// tests/test_util.h — paths and helpers shared by the test folders.
#pragma once

#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <sys/wait.h>

namespace exo::test {

inline std::filesystem::path SourceDir() { return EXO_SOURCE_DIR; }
inline std::filesystem::path BinDir() { return EXO_BIN_DIR; }
inline std::filesystem::path AssetsDir() { return SourceDir() / "assets"; }

/// A fresh scratch folder for one test (removed and recreated). The running test's name is part of
/// the folder, so tests that ctest runs in parallel processes never share one.
inline std::filesystem::path TempDir(const std::string& name) {
  std::string unique = name;
  if (const auto* info = ::testing::UnitTest::GetInstance()->current_test_info())
    unique += std::string("-") + info->test_suite_name() + "." + info->name();
  const std::filesystem::path p = std::filesystem::path(EXO_TEST_TMP_DIR) / unique;
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p;
}

/// ../shared beside the project, or empty when it is missing. With EXO_REQUIRE_SHARED=1 (CI) a
/// missing folder is a test failure; otherwise tests that need it skip.
inline std::filesystem::path SharedDir() {
  const std::filesystem::path p = EXO_SHARED_DIR;
  return std::filesystem::exists(p / "assets" / "manifest.json") ? p : std::filesystem::path();
}
inline bool RequireShared() {
  const char* v = std::getenv("EXO_REQUIRE_SHARED");
  return v && std::string(v) == "1";
}
/// Use as the first statement of a test body: skips (or fails under CI) without ../shared.
#define EXO_NEED_SHARED()                                                                   \
  do {                                                                                      \
    if (::exo::test::SharedDir().empty()) {                                                 \
      if (::exo::test::RequireShared()) FAIL() << "../shared is missing (EXO_REQUIRE_SHARED=1)"; \
      GTEST_SKIP() << "../shared not found beside the project; skipping";                   \
    }                                                                                       \
  } while (0)

inline std::string ReadText(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
inline void WriteText(const std::filesystem::path& p, const std::string& s) {
  std::ofstream(p, std::ios::binary) << s;
}

/// `p` in single quotes for the shell (paths with spaces). Built by appends: GCC 12 warns falsely
/// (-Wrestrict) on "'" + string.
inline std::string ShellQuote(const std::filesystem::path& p) {
  std::string q = "'";
  for (const char c : p.string()) {
    if (c == '\'') q.append("'\\''");
    else q.push_back(c);
  }
  q.push_back('\'');
  return q;
}

/// True when a and b hold the same bytes (bit-identical floats: NaN equals NaN, 0 differs from -0).
template <class T>
bool SameBits(const T& a, const T& b) {
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}

/// Result of running a command line.
struct RunResult {
  int exit_code = -1;
  std::string output;  ///< stdout and stderr, interleaved
};

/// Runs `command` through the shell, capturing stdout+stderr.
inline RunResult Run(const std::string& command) {
  RunResult r;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return r;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

/// `exo` with arguments (the binary of this build).
inline RunResult Exo(const std::string& args) { return Run((BinDir() / "exo").string() + " " + args); }

}  // namespace exo::test
