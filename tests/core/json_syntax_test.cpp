// FindJsonSyntaxError and ParseSpecText's syntax errors (exo/core/offline/spec_node.h): every
// syntax error in exoskin's words at its line and column, printable ASCII, and the scanner's
// verdict equal to the JSON library's on thousands of damaged texts.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <random>
#include <string>

#include "exo/core/offline/error.h"
#include "exo/core/offline/json_syntax.h"
#include "exo/core/offline/spec_node.h"

namespace exo::core {
namespace {

bool LibraryAccepts(const std::string& text) {
  try {
    return !nlohmann::json::parse(text).is_discarded();  // parse throws on a syntax error
  } catch (const nlohmann::json::exception&) {
    return false;
  }
}

std::string ParseError(const std::string& text) {
  try {
    (void)ParseSpecText(text, "spec.json");
  } catch (const InputError& e) {
    return e.what();
  }
  return "(parsed)";
}

bool Printable(const std::string& s) {
  for (const char c : s)
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) > 0x7E) return false;
  return true;
}

TEST(JsonSyntax, EachKindOfErrorIsToldInTheProjectsWordsAtItsLineAndColumn) {
  struct Case {
    std::string text, message;
  };
  const Case cases[] = {
      {"{\"a\": 1\n \"b\": 2}", "spec.json:2:2: invalid JSON: expected ',' or '}' after an object member, got '\"'"},
      {"[1, 2 3]", "spec.json:1:7: invalid JSON: expected ',' or ']' after an array element, got '3'"},
      {"{\"a\": [1, 2}", "spec.json:1:12: invalid JSON: expected ',' or ']' after an array element, got '}'"},
      {"{\"name\": \"arm", "spec.json:1:10: invalid JSON: unterminated string (no closing quote before the end of the text)"},
      {"{\"name\": \"arm\n}", "spec.json:1:10: invalid JSON: unterminated string (a line break before its closing quote)"},
      {"{\"n\": \"caf\xC3\"}", "spec.json:1:11: invalid JSON: invalid UTF-8 byte 0xC3 in a string"},
      {"{\"n\": \"\xC3\xA9t\xE9\"}", "spec.json:1:10: invalid JSON: invalid UTF-8 byte 0xE9 in a string"},
      {"{\"n\": \"\xED\xA0\x80\"}", "spec.json:1:8: invalid JSON: invalid UTF-8 byte 0xED in a string"},  // a surrogate in UTF-8
      {"{\"n\": \"a\tb\"}", "spec.json:1:9: invalid JSON: control character 0x09 in a string (write it as \\t)"},
      {"{\"n\": \"a\x01\"}", "spec.json:1:9: invalid JSON: control character 0x01 in a string (write it as \\u0001)"},
      {"{\"n\": \"\\q\"}", "spec.json:1:8: invalid JSON: invalid escape '\\q' in a string (JSON has \\\" \\\\ \\/ \\b \\f \\n \\r \\t \\uXXXX)"},
      {"{\"n\": \"\\u12G4\"}", "spec.json:1:8: invalid JSON: invalid escape '\\u12G4': \\u takes 4 hex digits"},
      {"[\"\\uD83D\"]", "spec.json:1:3: invalid JSON: unpaired UTF-16 surrogate \\uD83D (not followed by a low surrogate \\uDC00-\\uDFFF)"},
      {"[\"\\uDE00\"]", "spec.json:1:3: invalid JSON: unpaired UTF-16 surrogate \\uDE00 (a low surrogate with no high one before it)"},
      {"{\"a\": 1,}", "spec.json:1:9: invalid JSON: trailing comma before '}' (expected another object member)"},
      {"[1,\n  ]", "spec.json:2:3: invalid JSON: trailing comma before ']' (expected another array element)"},
      {"{a: 1}", "spec.json:1:2: invalid JSON: member names take double quotes"},
      {"{'a': 1}", "spec.json:1:2: invalid JSON: member names take double quotes, not single quotes"},
      {"{\"a\" 1}", "spec.json:1:6: invalid JSON: expected ':' after a member name, got '1'"},
      {"{\"a\": }", "spec.json:1:7: invalid JSON: expected a value, got '}'"},
      {"{\"rate\": NaN}", "spec.json:1:10: invalid JSON: 'NaN' is not JSON (JSON has no NaN or infinity)"},
      {"[-Infinity]", "spec.json:1:2: invalid JSON: invalid number '-Infinity' (JSON has no NaN or infinity)"},
      {"[tru]", "spec.json:1:2: invalid JSON: unknown word 'tru' (JSON's words are true, false and null; strings take double quotes)"},
      {"[01]", "spec.json:1:2: invalid JSON: invalid number '01': a number cannot start with 0 followed by digits"},
      {"[1.]", "spec.json:1:2: invalid JSON: invalid number '1.': expected a digit after the '.'"},
      {"[1e+]", "spec.json:1:2: invalid JSON: invalid number '1e+': expected a digit in the exponent"},
      {"[.5]", "spec.json:1:2: invalid JSON: a number cannot start with '.'"},
      {"{\"rate\": 1e400}", "spec.json:1:10: invalid JSON: number '1e400' is beyond the range of a double"},
      {"{} x", "spec.json:1:4: invalid JSON: expected the end of the text after the JSON value, got 'x'"},
      {"{\"a\": 1} // note", "spec.json:1:10: invalid JSON: expected the end of the text after the JSON value, got '/'"},
      {"[// note\n1]", "spec.json:1:2: invalid JSON: comments are not allowed in JSON"},
      {"", "spec.json:1:1: invalid JSON: no JSON value (the text is empty)"},
      {"{\"a\": [1, {\"b\": 2", "spec.json:1:18: invalid JSON: expected ',' or '}' after an object member, got the end of the text"},
      {"[\xC3\xA9]", "spec.json:1:2: invalid JSON: expected a value, got character U+00E9"},
      {"[\xFF]", "spec.json:1:2: invalid JSON: expected a value, got invalid UTF-8 byte 0xFF"},
      {"\xC3\xA9\xC3\xA9 [", "spec.json:1:1: invalid JSON: expected a value, got character U+00E9"},
      {"[\"\xC3\xA9\xC3\xA9\", -]", "spec.json:1:8: invalid JSON: invalid number '-': expected a digit after '-'"},  // columns count characters
      {"\x1b[31m", "spec.json:1:1: invalid JSON: expected a value, got control character 0x1B"},
      {std::string("[1,\0]", 5), "spec.json:1:4: invalid JSON: unexpected end of the text, expected a value (1 unclosed '{' or '['); a NUL byte ends the text"},
      {std::string("{\"a\0\"}", 6), "spec.json:1:4: invalid JSON: control character 0x00 in a string (write it as \\u0000)"},
  };
  for (const Case& c : cases) {
    EXPECT_FALSE(LibraryAccepts(c.text)) << c.text;
    const std::string e = ParseError(c.text);
    EXPECT_EQ(e, c.message) << c.text;
    EXPECT_TRUE(Printable(e)) << e;
    EXPECT_LT(e.size(), 200u) << e;
  }
  // What the library accepts the scanner accepts: a byte order mark, every escape, surrogate pairs,
  // 4-byte UTF-8, the number forms, deep nesting.
  const std::string good[] = {"\xEF\xBB\xBF{\"a\": [1, -0, 0.5, 1E+5, -2e-3, 1e-400, 123456789012345678901234567890]}",
                              "[\"\\\" \\\\ \\/ \\b \\f \\n \\r \\t \\u00e9 \\uD83D\\uDE00 \xF0\x9F\x98\x80 \xE2\x82\xAC\"]",
                              " \t\r\n true ", "null", "\"x\"", std::string("{} \0 trailing bytes after a NUL", 31), std::string(100000, '[') + std::string(100000, ']')};
  for (const std::string& g : good) {
    EXPECT_TRUE(LibraryAccepts(g)) << g.substr(0, 40);
    EXPECT_FALSE(FindJsonSyntaxError(g).has_value()) << g.substr(0, 40) << ": " << FindJsonSyntaxError(g)->message;
  }
}

// Keys and values of a file quoted in messages are printable: control characters (from \u
// escapes), DEL and bytes that are not UTF-8 become \xNN; well-formed UTF-8 stays.
TEST(JsonSyntax, MessagesQuoteTheFilesTextPrintably) {
  EXPECT_EQ(PrintableText("caf\xC3\xA9 \x1b[31m\x7f \xC3( \xED\xA0\x80 \xF0\x9F\x98\x80"),
            "caf\xC3\xA9 \\x1b[31m\\x7f \\xc3( \\xed\\xa0\\x80 \xF0\x9F\x98\x80");
  const std::string once = PrintableText("a\x01\xff");
  EXPECT_EQ(PrintableText(once), once);
  try {
    const SpecNode root = ParseSpecText(R"({"k\u001b": {"x": "\u0007"}})", "spec.json");
    root.Find("k\x1b")->Finish();
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), "spec.json: k\\x1b.x: unknown field");
  }
}

// The scanner and the library agree on every text: valid documents damaged at random (a byte
// inserted, deleted or replaced, from JSON's punctuation, letters, digits, controls and non-ASCII
// bytes) are accepted by both or rejected by both.
TEST(JsonSyntax, TheScannerAcceptsExactlyWhatTheJsonLibraryAccepts) {
  const std::string seeds[] = {
      R"({"deformers": [{"type": "twist", "axis": "z", "rate": 1.5, "range": [0, 1e2], "on": true, "x": null}]})",
      R"({"asset": {"version": "2.0"}, "nodes": [{"name": "caf\u00e9 \ud83d\ude00", "children": [1, 2]}, {}, {"matrix": [-0.5, 2E-3]}]})",
      "[\"\xC3\xA9\xE2\x82\xAC\xF0\x9F\x98\x80\", \"a\\\"b\\\\\", -12.5e+3, [], {}, [[[{}]]]]",
  };
  const std::string alphabet = std::string("{}[],:\"\\/ \n\t-+.0123456789eEtrufalsnNI'u") + '\0' + "\x01\x7f\x80\xbf\xc3\xe2\xed\xf0\xf4\xff";
  std::mt19937 rng(15);
  int rejected = 0, total = 0;
  for (const std::string& seed : seeds) {
    for (int trial = 0; trial < 4000; ++trial) {
      std::string t = seed;
      const int edits = 1 + static_cast<int>(rng() % 3);
      for (int k = 0; k < edits; ++k) {
        const std::size_t at = rng() % (t.size() + 1);
        const char c = alphabet[rng() % alphabet.size()];
        switch (rng() % 3) {
          case 0: t.insert(t.begin() + static_cast<std::ptrdiff_t>(at), c); break;
          case 1: if (at < t.size()) t.erase(at, 1); break;
          default: if (at < t.size()) t[at] = c; break;
        }
      }
      const bool library = LibraryAccepts(t);
      const auto scanner = FindJsonSyntaxError(t);
      ASSERT_EQ(library, !scanner.has_value()) << "text: " << t << "\nscanner: " << (scanner ? scanner->message : "accepts");
      if (scanner) {
        ++rejected;
        EXPECT_TRUE(Printable(scanner->message)) << scanner->message;
        EXPECT_LE(scanner->offset, t.size());
      }
      ++total;
    }
  }
  EXPECT_GT(rejected, total / 3);  // the damage is real
  EXPECT_LT(rejected, total);      // and some damaged texts stay JSON
}

}  // namespace
}  // namespace exo::core
