#include "exo/core/offline/spec_node.h"

#include <cmath>
#include <tuple>

#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/json_syntax.h"

namespace exo::core {

using Json = nlohmann::json;

SpecNode::SpecNode(const Json& value, std::filesystem::path file, std::string path)
    : value_(&value),
      file_(std::make_shared<const std::filesystem::path>(std::move(file))),
      path_(std::move(path)),
      used_(std::make_shared<std::set<std::string>>()) {}

SpecNode::SpecNode(const Json* value, std::shared_ptr<const std::filesystem::path> file,
                   std::string path, std::shared_ptr<Json> owner)
    : value_(value),
      file_(std::move(file)),
      path_(std::move(path)),
      used_(std::make_shared<std::set<std::string>>()),
      owner_(std::move(owner)) {}

// The place and the message in printable text (keys and quoted values are the file's own bytes).
void SpecNode::Fail(const std::string& message) const {
  throw InputError(file_->string() + ": " + PrintableText((path_.empty() ? std::string("(root)") : path_) + ": " + message));
}

void SpecNode::FailAt(const std::string& suffix, const std::string& message) const {
  std::string p = path_;
  if (!suffix.empty() && suffix[0] == '.' && p.empty()) p = suffix.substr(1);
  else p += suffix;
  throw InputError(file_->string() + ": " + PrintableText(p + ": " + message));
}

std::string SpecNode::Describe() const {
  switch (value_->type()) {
    case Json::value_t::null: return "null";
    case Json::value_t::boolean: return "a boolean";
    case Json::value_t::string: return "a string";
    case Json::value_t::array: return "an array";
    case Json::value_t::object: return "an object";
    default: return "a number";
  }
}

void SpecNode::ExpectObject() const {
  if (!value_->is_object()) Fail("expected an object, got " + Describe());
}

bool SpecNode::Has(std::string_view key) const {
  return value_->is_object() && value_->contains(key) && !(*value_)[std::string(key)].is_null();
}

std::optional<SpecNode> SpecNode::Find(std::string_view key) const {
  ExpectObject();
  used_->insert(std::string(key));
  auto it = value_->find(key);
  if (it == value_->end() || it->is_null()) return std::nullopt;
  return SpecNode(&*it, file_, path_.empty() ? std::string(key) : path_ + "." + std::string(key), owner_);
}

SpecNode SpecNode::operator[](std::string_view key) const {
  auto n = Find(key);
  if (!n) FailAt("." + std::string(key), "missing (required)");
  return *n;
}

std::size_t SpecNode::ArraySize() const {
  if (!value_->is_array()) Fail("expected an array, got " + Describe());
  return value_->size();
}

SpecNode SpecNode::At(std::size_t i) const {
  if (i >= ArraySize()) FailAt("[" + std::to_string(i) + "]", "missing array element");
  return SpecNode(&(*value_)[i], file_, path_ + "[" + std::to_string(i) + "]", owner_);
}

double SpecNode::Number() const {
  if (!value_->is_number()) Fail("expected a number, got " + Describe());
  const double v = value_->get<double>();
  if (!std::isfinite(v)) Fail("expected a finite number");
  return v;
}

long long SpecNode::Integer() const {
  if (value_->is_number_integer()) return value_->get<long long>();
  const double v = Number();
  if (v != std::floor(v) || std::fabs(v) > 9.0e15) Fail("expected an integer, got " + value_->dump());
  return static_cast<long long>(v);
}

bool SpecNode::Bool() const {
  if (!value_->is_boolean()) Fail("expected true or false, got " + Describe());
  return value_->get<bool>();
}

std::string SpecNode::String() const {
  if (!value_->is_string()) Fail("expected a string, got " + Describe());
  return value_->get<std::string>();
}

std::string SpecNode::Choice(std::initializer_list<std::string_view> choices) const {
  const std::string s = String();
  std::string list;
  for (auto c : choices) {
    if (c == s) return s;
    list += (list.empty() ? "" : ", ") + std::string("\"") + std::string(c) + "\"";
  }
  Fail("\"" + s + "\" is not one of " + list);
}

std::vector<double> SpecNode::Numbers() const {
  const std::size_t n = ArraySize();
  std::vector<double> out(n);
  for (std::size_t i = 0; i < n; ++i) out[i] = At(i).Number();
  return out;
}

std::vector<double> SpecNode::Numbers(std::size_t n) const {
  if (ArraySize() != n)
    Fail("expected an array of " + std::to_string(n) + " numbers, got " + std::to_string(value_->size()) + " elements");
  return Numbers();
}

Eigen::Vector3d SpecNode::Vec3() const {
  const auto v = Numbers(3);
  return {v[0], v[1], v[2]};
}

Eigen::Vector2d SpecNode::Vec2() const {
  const auto v = Numbers(2);
  return {v[0], v[1]};
}

std::filesystem::path SpecNode::Path() const {
  const std::filesystem::path p = String();
  if (p.empty()) Fail("empty path");
  return p.is_absolute() ? p : file_->parent_path() / p;
}

double SpecNode::Number(std::string_view key, double fallback) const {
  auto n = Find(key);
  return n ? n->Number() : fallback;
}

long long SpecNode::Integer(std::string_view key, long long fallback) const {
  auto n = Find(key);
  return n ? n->Integer() : fallback;
}

bool SpecNode::Bool(std::string_view key, bool fallback) const {
  auto n = Find(key);
  return n ? n->Bool() : fallback;
}

std::string SpecNode::Choice(std::string_view key, std::initializer_list<std::string_view> choices,
                             std::string_view fallback) const {
  auto n = Find(key);
  return n ? n->Choice(choices) : std::string(fallback);
}

void SpecNode::Finish() const {
  ExpectObject();
  for (auto it = value_->begin(); it != value_->end(); ++it)
    if (!used_->count(it.key())) FailAt((path_.empty() ? "" : ".") + it.key(), "unknown field");
}

SpecNode ParseSpecText(std::string_view text, const std::filesystem::path& file) {
  auto doc = std::make_shared<Json>();
  try {
    *doc = Json::parse(text.begin(), text.end());
  } catch (const Json::exception& e) {
    // The library's message quotes raw bytes in its own words; the error is found again and told
    // in ours. Should the two grammars ever disagree, the library's place is kept, not its words.
    std::size_t line = 0, column = 0;
    std::string what = "invalid JSON";
    if (const auto found = FindJsonSyntaxError(text)) {
      line = found->line;
      column = found->column;
      what += ": " + found->message;
    } else if (const auto* p = dynamic_cast<const Json::parse_error*>(&e)) {
      std::tie(line, column) = JsonLineColumn(text, p->byte == 0 ? 0 : p->byte - 1);
    }
    throw InputError(file.string() + (line > 0 ? ":" + std::to_string(line) + ":" + std::to_string(column) : std::string()) +
                     ": " + what);
  }
  return SpecNode(doc.get(), std::make_shared<const std::filesystem::path>(file), "", doc);
}

SpecNode ReadSpecFile(const std::filesystem::path& file) { return ParseSpecText(ReadFile(file), file); }

}  // namespace exo::core
