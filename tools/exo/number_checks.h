// tools/exo/number_checks.h — CLI11 validators for the numeric options of `exo`: finite numbers,
// numbers and integers in a range, with short messages ("--fps: expected a number in (0, 10000],
// got 0"); each one's range is also what `--help` shows after the option's type. They see the argument's text before CLI11 converts it, so nan, inf, 1e400 and integers
// too large for the option's type are refused here with the same kind of message.
#pragma once

#include <CLI/CLI.hpp>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>

namespace exo::cli {

namespace detail {

/// `text` as a finite double (the whole text, surrounding spaces allowed), or false.
inline bool ParseFinite(const std::string& text, double* value) {
  const char* begin = text.c_str();
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(begin, &end);
  if (end == begin || errno == ERANGE || !std::isfinite(v)) return false;
  while (*end == ' ' || *end == '\t') ++end;
  if (*end != '\0') return false;
  *value = v;
  return true;
}

/// The shortest text that reads back as `v` (10000, 0.5, 1e-06), for the messages.
inline std::string Short(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

/// At most 40 characters of what the user gave, for the messages.
inline std::string Given(const std::string& text) { return text.size() <= 40 ? text : text.substr(0, 37) + "..."; }

}  // namespace detail

/// A finite number (no nan, inf or overflow).
inline CLI::Validator FiniteNumber() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!detail::ParseFinite(text, &v)) return "expected a finite number, got " + detail::Given(text);
        return {};
      },
      "FINITE", "FINITE");
}

/// A finite number in [lo, hi], or in (lo, hi] when `lo_open`.
inline CLI::Validator NumberIn(double lo, double hi, bool lo_open = false) {
  const std::string range = (lo_open ? "(" : "[") + detail::Short(lo) + ", " + detail::Short(hi) + "]";
  return CLI::Validator(
      [lo, hi, lo_open, range](std::string& text) -> std::string {
        double v = 0;
        if (!detail::ParseFinite(text, &v) || v > hi || v < lo || (lo_open && v == lo))
          return "expected a number in " + range + ", got " + detail::Given(text);
        return {};
      },
      range, "NUMBER_IN");
}

/// A whole number in [lo, hi] (written as digits: no fraction or exponent).
inline CLI::Validator IntegerIn(long long lo, long long hi) {
  const std::string range = "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  return CLI::Validator(
      [lo, hi, range](std::string& text) -> std::string {
        const char* begin = text.c_str();
        char* end = nullptr;
        errno = 0;
        const long long v = std::strtoll(begin, &end, 10);
        const bool whole = end != begin && *end == '\0' && errno != ERANGE;
        if (!whole || v < lo || v > hi) return "expected an integer in " + range + ", got " + detail::Given(text);
        return {};
      },
      range, "INTEGER_IN");
}

/// The worker thread count of a command (0: all cores).
inline CLI::Validator ThreadCount() { return IntegerIn(0, 1024); }

}  // namespace exo::cli
