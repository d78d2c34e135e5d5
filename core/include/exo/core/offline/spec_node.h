// exo/core/offline/spec_node.h — reading JSON specs with errors that name the JSON path.
//
// A SpecNode is a view of one JSON value and its path from the document root
// (`deformers[1].rate`). Accessors check types and ranges and throw InputError as
// `spec.json: deformers[1].rate: expected a number`. Every key read is recorded, so Finish() can
// reject the fields nobody asked for (`deformers[0].rte: unknown field`).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace exo::core {

class SpecNode {
 public:
  /// `file` names the document in errors; relative paths in the document resolve against
  /// file's folder.
  SpecNode(const nlohmann::json& value, std::filesystem::path file, std::string path = "");

  const nlohmann::json& json() const { return *value_; }
  const std::string& path() const { return path_; }
  const std::filesystem::path& file() const { return *file_; }

  bool IsNull() const { return value_->is_null(); }
  bool Has(std::string_view key) const;
  /// A required member of an object.
  SpecNode operator[](std::string_view key) const;
  /// An optional member; std::nullopt when absent (or null).
  std::optional<SpecNode> Find(std::string_view key) const;
  /// The elements of an array (error if not an array).
  std::size_t ArraySize() const;
  SpecNode At(std::size_t i) const;

  double Number() const;          ///< finite number
  long long Integer() const;      ///< integral number
  bool Bool() const;
  std::string String() const;
  /// One of `choices`; the error lists them.
  std::string Choice(std::initializer_list<std::string_view> choices) const;
  /// A fixed-size array of finite numbers.
  std::vector<double> Numbers(std::size_t n) const;
  /// An array of finite numbers of any length.
  std::vector<double> Numbers() const;
  Eigen::Vector3d Vec3() const;
  Eigen::Vector2d Vec2() const;
  /// A file path relative to the spec file's folder.
  std::filesystem::path Path() const;

  // Shorthands for optional members with defaults.
  double Number(std::string_view key, double fallback) const;
  long long Integer(std::string_view key, long long fallback) const;
  bool Bool(std::string_view key, bool fallback) const;
  std::string Choice(std::string_view key, std::initializer_list<std::string_view> choices,
                     std::string_view fallback) const;

  /// Requires an object and rejects every member not read so far (call after reading).
  void Finish() const;
  /// Requires an object (call first on a node that should be one).
  void ExpectObject() const;

  /// Throws InputError "<file>: <path>: message".
  [[noreturn]] void Fail(const std::string& message) const;
  /// Same with a custom place appended to this node's path (".field" or "[3]").
  [[noreturn]] void FailAt(const std::string& suffix, const std::string& message) const;

 private:
  SpecNode(const nlohmann::json* value, std::shared_ptr<const std::filesystem::path> file,
           std::string path, std::shared_ptr<nlohmann::json> owner);
  std::string Describe() const;

  const nlohmann::json* value_;
  std::shared_ptr<const std::filesystem::path> file_;
  std::string path_;
  std::shared_ptr<std::set<std::string>> used_;  // keys of this object read so far
  std::shared_ptr<nlohmann::json> owner_;         // keeps a parsed document alive
  friend SpecNode ParseSpecText(std::string_view, const std::filesystem::path&);
};

/// Parses JSON text; syntax errors become InputError "file:LINE:COL: message".
SpecNode ParseSpecText(std::string_view text, const std::filesystem::path& file);
/// Reads and parses a JSON file.
SpecNode ReadSpecFile(const std::filesystem::path& file);

}  // namespace exo::core
