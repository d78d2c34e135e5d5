// exo/core/offline/json_syntax.h — where a text stops being JSON, told in exoskin's words.
//
// ParseSpecText (spec_node.h) reads JSON with nlohmann-json; when that fails, the error is found
// again here and reported as "FILE:LINE:COLUMN: invalid JSON: <message>", the message in printable
// ASCII ("expected ',' or '}' after an object member, got '\"'", "unterminated string (...)",
// "invalid UTF-8 byte 0xC3 in a string").
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

namespace exo::core {

/// The first place where a text is not JSON (RFC 8259).
struct JsonSyntaxError {
  std::size_t offset = 0;  ///< byte offset in the text
  std::size_t line = 0;    ///< from 1
  std::size_t column = 0;  ///< from 1, in characters (a UTF-8 sequence counts once)
  std::string message;     ///< what is wrong, printable ASCII
};

/// The first syntax error of `text`, or nullopt when it is JSON as nlohmann-json reads it: the
/// same grammar (a leading UTF-8 byte order mark skipped, well-formed UTF-8 in strings, paired
/// \u surrogates, numbers within a double's range, no comments).
std::optional<JsonSyntaxError> FindJsonSyntaxError(std::string_view text);

/// `text` as messages show it: control characters, DEL and bytes that are not well-formed UTF-8
/// written `\xNN` (lowercase hex), well-formed UTF-8 kept. Idempotent.
std::string PrintableText(std::string_view text);

/// Line and column (from 1; columns in characters) of a byte offset of `text`.
std::pair<std::size_t, std::size_t> JsonLineColumn(std::string_view text, std::size_t offset);

}  // namespace exo::core
