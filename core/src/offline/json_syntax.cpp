// The first syntax error of a JSON text, in exoskin's words (exo/core/offline/spec_node.h).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <locale>
#include <clocale>
#include <vector>

#include "exo/core/offline/json_syntax.h"

namespace exo::core {
namespace {

std::string Hex(unsigned char c) {
  char b[8];
  std::snprintf(b, sizeof b, "0x%02X", static_cast<unsigned>(c));
  return b;
}

/// Length of the well-formed UTF-8 sequence at t[i] (Unicode table 3-7), 0 when it is not one.
std::size_t Utf8Length(std::string_view t, std::size_t i) {
  const auto at = [&](std::size_t k) { return i + k < t.size() ? static_cast<unsigned char>(t[i + k]) : 0u; };
  const unsigned c = at(0);
  const auto in = [](unsigned v, unsigned lo, unsigned hi) { return v >= lo && v <= hi; };
  if (c < 0x80) return 1;
  if (in(c, 0xC2, 0xDF)) return in(at(1), 0x80, 0xBF) ? 2 : 0;
  if (c == 0xE0) return in(at(1), 0xA0, 0xBF) && in(at(2), 0x80, 0xBF) ? 3 : 0;
  if (in(c, 0xE1, 0xEC) || in(c, 0xEE, 0xEF)) return in(at(1), 0x80, 0xBF) && in(at(2), 0x80, 0xBF) ? 3 : 0;
  if (c == 0xED) return in(at(1), 0x80, 0x9F) && in(at(2), 0x80, 0xBF) ? 3 : 0;
  if (c == 0xF0) return in(at(1), 0x90, 0xBF) && in(at(2), 0x80, 0xBF) && in(at(3), 0x80, 0xBF) ? 4 : 0;
  if (in(c, 0xF1, 0xF3)) return in(at(1), 0x80, 0xBF) && in(at(2), 0x80, 0xBF) && in(at(3), 0x80, 0xBF) ? 4 : 0;
  if (c == 0xF4) return in(at(1), 0x80, 0x8F) && in(at(2), 0x80, 0xBF) && in(at(3), 0x80, 0xBF) ? 4 : 0;
  return 0;
}

/// What stands at t[i], for "got ...": printable ASCII quoted, anything else by its code.
std::string Describe(std::string_view t, std::size_t i) {
  if (i >= t.size()) return "the end of the text";
  const auto c = static_cast<unsigned char>(t[i]);
  if (c >= 0x21 && c <= 0x7E) return std::string("'") + static_cast<char>(c) + "'";
  if (c < 0x80) return "control character " + Hex(c);
  const std::size_t n = Utf8Length(t, i);
  if (n == 0) return "invalid UTF-8 byte " + Hex(c);
  unsigned cp = c & (n == 2 ? 0x1Fu : n == 3 ? 0x0Fu : 0x07u);
  for (std::size_t k = 1; k < n; ++k) cp = (cp << 6) | (static_cast<unsigned char>(t[i + k]) & 0x3Fu);
  char b[16];
  std::snprintf(b, sizeof b, "U+%04X", cp);
  return std::string("character ") + b;
}

/// Printable ASCII text of t[from, to), at most 24 characters ("..." after), other bytes as \xNN.
std::string Excerpt(std::string_view t, std::size_t from, std::size_t to) {
  std::string s;
  for (std::size_t i = from; i < to && i < t.size(); ++i) {
    if (s.size() >= 24) return s + "...";
    const auto c = static_cast<unsigned char>(t[i]);
    if (c >= 0x20 && c <= 0x7E) s.push_back(static_cast<char>(c));
    else s += "\\x" + Hex(c).substr(2);
  }
  return s;
}

/// s in single quotes, built by appends (GCC 12 warns falsely, -Wrestrict, on "'" + string).
std::string Quoted(std::string_view s) {
  std::string q = "'";
  q.append(s);
  q.push_back('\'');
  return q;
}

bool IsDigit(char c) { return c >= '0' && c <= '9'; }
bool IsWordChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || IsDigit(c) || c == '_';
}
int HexValue(char c) {
  if (IsDigit(c)) return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

class Scanner {
 public:
  explicit Scanner(std::string_view t) : t_(t) {}

  std::optional<JsonSyntaxError> Run();

 private:
  enum class Want { kValue, kValueOrClose, kValueAfterComma, kKeyOrClose, kKeyAfterComma, kColon, kCommaOrClose, kEnd };

  bool Fail(std::size_t at, std::string message) {
    error_ = JsonSyntaxError{at, 0, 0, std::move(message)};
    return false;
  }
  bool Eof() const { return i_ >= t_.size(); }
  void SkipSpace() {
    while (!Eof() && (t_[i_] == ' ' || t_[i_] == '\t' || t_[i_] == '\n' || t_[i_] == '\r')) ++i_;
  }
  bool String();
  bool Number();
  bool Word();
  bool Value(Want want);

  std::string_view t_;
  std::size_t i_ = 0;
  std::vector<char> stack_;  // the open '{' and '['
  std::optional<JsonSyntaxError> error_;
};

bool Scanner::String() {
  const std::size_t start = i_++;
  for (;;) {
    if (Eof()) return Fail(start, "unterminated string (no closing quote before the end of the text)");
    const auto c = static_cast<unsigned char>(t_[i_]);
    if (c == '"') {
      ++i_;
      return true;
    }
    if (c == '\\') {
      if (i_ + 1 >= t_.size()) return Fail(start, "unterminated string (no closing quote before the end of the text)");
      const char e = t_[i_ + 1];
      if (e == '"' || e == '\\' || e == '/' || e == 'b' || e == 'f' || e == 'n' || e == 'r' || e == 't') {
        i_ += 2;
        continue;
      }
      if (e != 'u') {
        const auto u = static_cast<unsigned char>(e);
        return Fail(i_, "invalid escape " +
                            (u >= 0x21 && u <= 0x7E ? std::string("'\\") + e + "'" : "'\\' before " + Describe(t_, i_ + 1)) +
                            " in a string (JSON has \\\" \\\\ \\/ \\b \\f \\n \\r \\t \\uXXXX)");
      }
      const auto code = [&](std::size_t at) {
        int v = 0;
        for (std::size_t k = 0; k < 4; ++k) {
          const int h = at + 2 + k < t_.size() ? HexValue(t_[at + 2 + k]) : -1;
          if (h < 0) return -1;
          v = v * 16 + h;
        }
        return v;
      };
      const int u = code(i_);
      if (u < 0) return Fail(i_, "invalid escape '" + Excerpt(t_, i_, std::min(i_ + 6, t_.size())) + "': \\u takes 4 hex digits");
      char shown[8];
      std::snprintf(shown, sizeof shown, "%04X", static_cast<unsigned>(u));
      if (u >= 0xDC00 && u <= 0xDFFF)
        return Fail(i_, std::string("unpaired UTF-16 surrogate \\u") + shown + " (a low surrogate with no high one before it)");
      if (u >= 0xD800 && u <= 0xDBFF) {
        const bool escape = i_ + 7 < t_.size() && t_[i_ + 6] == '\\' && t_[i_ + 7] == 'u';
        const int low = escape ? code(i_ + 6) : -1;
        if (low < 0xDC00 || low > 0xDFFF)
          return Fail(i_, std::string("unpaired UTF-16 surrogate \\u") + shown + " (not followed by a low surrogate \\uDC00-\\uDFFF)");
        i_ += 12;
        continue;
      }
      i_ += 6;
      continue;
    }
    if (c == '\n' || c == '\r') return Fail(start, "unterminated string (a line break before its closing quote)");
    if (c < 0x20) {
      char shown[8];
      std::snprintf(shown, sizeof shown, "%04X", static_cast<unsigned>(c));
      return Fail(i_, "control character " + Hex(c) + " in a string (write it as " +
                          (c == '\t' ? std::string("\\t") : std::string("\\u") + shown) + ")");
    }
    if (c >= 0x80) {
      const std::size_t n = Utf8Length(t_, i_);
      if (n == 0) return Fail(i_, "invalid UTF-8 byte " + Hex(c) + " in a string");
      i_ += n;
      continue;
    }
    ++i_;
  }
}

bool Scanner::Number() {
  const std::size_t start = i_;
  const auto token = [&] {
    std::size_t e = i_;
    while (e < t_.size() && (IsWordChar(t_[e]) || t_[e] == '.' || t_[e] == '+' || t_[e] == '-')) ++e;
    return Quoted(Excerpt(t_, start, e));
  };
  if (t_[i_] == '-') ++i_;
  if (Eof() || !IsDigit(t_[i_])) {
    if (!Eof() && (t_[i_] == 'I' || t_[i_] == 'i' || t_[i_] == 'N' || t_[i_] == 'n'))
      return Fail(start, "invalid number " + token() + " (JSON has no NaN or infinity)");
    return Fail(start, "invalid number " + token() + ": expected a digit after '-'");
  }
  if (t_[i_] == '0' && i_ + 1 < t_.size() && IsDigit(t_[i_ + 1]))
    return Fail(start, "invalid number " + token() + ": a number cannot start with 0 followed by digits");
  while (!Eof() && IsDigit(t_[i_])) ++i_;
  if (!Eof() && t_[i_] == '.') {
    ++i_;
    if (Eof() || !IsDigit(t_[i_])) return Fail(start, "invalid number " + token() + ": expected a digit after the '.'");
    while (!Eof() && IsDigit(t_[i_])) ++i_;
  }
  if (!Eof() && (t_[i_] == 'e' || t_[i_] == 'E')) {
    ++i_;
    if (!Eof() && (t_[i_] == '+' || t_[i_] == '-')) ++i_;
    if (Eof() || !IsDigit(t_[i_])) return Fail(start, "invalid number " + token() + ": expected a digit in the exponent");
    while (!Eof() && IsDigit(t_[i_])) ++i_;
  }
  // As the JSON library reads it: strtod with the locale's decimal point.
  std::string text(t_.substr(start, i_ - start));
  const char point = *std::localeconv()->decimal_point;
  std::replace(text.begin(), text.end(), '.', point);
  if (!std::isfinite(std::strtod(text.c_str(), nullptr)))
    return Fail(start, "number '" + Excerpt(t_, start, i_) + "' is beyond the range of a double");
  return true;
}

bool Scanner::Word() {
  const std::size_t start = i_;
  while (!Eof() && IsWordChar(t_[i_])) ++i_;
  const std::string_view w = t_.substr(start, i_ - start);
  if (w == "true" || w == "false" || w == "null") return true;
  if (w == "NaN" || w == "nan" || w == "Infinity" || w == "inf" || w == "infinity")
    return Fail(start, Quoted(w) + " is not JSON (JSON has no NaN or infinity)");
  return Fail(start, "unknown word '" + Excerpt(t_, start, i_) + "' (JSON's words are true, false and null; strings take double quotes)");
}

bool Scanner::Value(Want want) {
  const char c = t_[i_];
  if (c == '{' || c == '[') {
    stack_.push_back(c);
    ++i_;
    return true;
  }
  if (c == '"') return String();
  if (c == '-' || IsDigit(c)) return Number();
  if (IsWordChar(c)) return Word();
  if (c == '\'') return Fail(i_, "strings take double quotes, not single quotes");
  if (c == '/') return Fail(i_, "comments are not allowed in JSON");
  if (c == '+' || c == '.') return Fail(i_, std::string("a number cannot start with '") + c + "'");
  if (want == Want::kValueAfterComma && c == ']') return Fail(i_, "trailing comma before ']' (expected another array element)");
  return Fail(i_, "expected a value, got " + Describe(t_, i_));
}

std::optional<JsonSyntaxError> Scanner::Run() {
  if (t_.substr(0, 3) == "\xEF\xBB\xBF") i_ = 3;  // a UTF-8 byte order mark, skipped as the JSON library does
  Want want = Want::kValue;
  const auto after_value = [&] { return stack_.empty() ? Want::kEnd : Want::kCommaOrClose; };
  for (;;) {
    SkipSpace();
    // A NUL byte where a token may start ends the text, as the JSON library reads it (what
    // follows is ignored); inside a string it is a control character.
    const bool eof = Eof() || t_[i_] == '\0';
    const char c = eof ? '\0' : t_[i_];
    switch (want) {
      case Want::kValue:
      case Want::kValueOrClose:
      case Want::kValueAfterComma: {
        if (want == Want::kValueOrClose && c == ']' && !eof) {
          stack_.pop_back();
          ++i_;
          want = after_value();
          break;
        }
        if (eof) {
          Fail(i_, (stack_.empty() ? std::string("no JSON value (the text is empty)")
                                   : "unexpected end of the text, expected a value (" + std::to_string(stack_.size()) +
                                         " unclosed '{' or '[')") +
                       (Eof() ? "" : "; a NUL byte ends the text"));
          return error_;
        }
        const bool container = c == '{' || c == '[';
        if (!Value(want)) return error_;
        want = container ? (c == '{' ? Want::kKeyOrClose : Want::kValueOrClose) : after_value();
        break;
      }
      case Want::kKeyOrClose:
      case Want::kKeyAfterComma:
        if (!eof && c == '}') {
          if (want == Want::kKeyAfterComma) {
            Fail(i_, "trailing comma before '}' (expected another object member)");
            return error_;
          }
          stack_.pop_back();
          ++i_;
          want = after_value();
          break;
        }
        if (!eof && c == '"') {
          if (!String()) return error_;
          want = Want::kColon;
          break;
        }
        if (!eof && c == '\'') Fail(i_, "member names take double quotes, not single quotes");
        else if (!eof && IsWordChar(c)) Fail(i_, "member names take double quotes");
        else if (!eof && c == '/') Fail(i_, "comments are not allowed in JSON");
        else
          Fail(i_, std::string("expected a member name in double quotes") + (want == Want::kKeyOrClose ? " or '}'" : "") +
                       ", got " + Describe(t_, i_));
        return error_;
      case Want::kColon:
        if (!eof && c == ':') {
          ++i_;
          want = Want::kValue;
          break;
        }
        Fail(i_, "expected ':' after a member name, got " + Describe(t_, i_));
        return error_;
      case Want::kCommaOrClose: {
        const bool object = stack_.back() == '{';
        if (!eof && c == ',') {
          ++i_;
          want = object ? Want::kKeyAfterComma : Want::kValueAfterComma;
          break;
        }
        if (!eof && c == (object ? '}' : ']')) {
          stack_.pop_back();
          ++i_;
          want = after_value();
          break;
        }
        Fail(i_, std::string(object ? "expected ',' or '}' after an object member" : "expected ',' or ']' after an array element") +
                     ", got " + Describe(t_, i_));
        return error_;
      }
      case Want::kEnd:
        if (eof) return std::nullopt;
        Fail(i_, "expected the end of the text after the JSON value, got " + Describe(t_, i_));
        return error_;
    }
  }
}

}  // namespace

std::optional<JsonSyntaxError> FindJsonSyntaxError(std::string_view text) {
  std::optional<JsonSyntaxError> e = Scanner(text).Run();
  if (e) {
    const auto [line, column] = JsonLineColumn(text, e->offset);
    e->line = line;
    e->column = column;
  }
  return e;
}

std::string PrintableText(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size();) {
    const auto c = static_cast<unsigned char>(text[i]);
    const std::size_t n = c >= 0x20 && c != 0x7F ? Utf8Length(text, i) : 0;
    if (n == 0) {
      char b[8];
      std::snprintf(b, sizeof b, "\\x%02x", static_cast<unsigned>(c));
      out += b;
      ++i;
    } else {
      out.append(text.substr(i, n));
      i += n;
    }
  }
  return out;
}

std::pair<std::size_t, std::size_t> JsonLineColumn(std::string_view text, std::size_t offset) {
  std::size_t line = 1, column = 1;
  offset = std::min(offset, text.size());
  for (std::size_t i = 0; i < offset; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c == '\n') {
      ++line;
      column = 1;
    } else if (c < 0x80 || c > 0xBF) {  // a character starts here (UTF-8 continuation bytes do not count)
      ++column;
    }
  }
  return {line, column};
}

}  // namespace exo::core
