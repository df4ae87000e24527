// YAML configuration helpers: loading, typed conversion and unknown-key detection with errors
// that name the file, key path, position and problem.
#include "ttvla/common/config.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

namespace ttvla::config {

namespace {

std::string format_message(const std::string& file, const std::string& key_path,
                           const std::string& problem, int line, int column) {
  std::ostringstream out;
  out << file;
  if (line > 0) out << ':' << line << ':' << column;
  out << ": ";
  if (!key_path.empty()) out << key_path << ": ";
  out << problem;
  return out.str();
}

void mark_of(const YAML::Node& node, int& line, int& column) {
  const YAML::Mark mark = node.Mark();
  line = mark.is_null() ? 0 : mark.line + 1;
  column = mark.is_null() ? 0 : mark.column + 1;
}

[[noreturn]] void fail(const YAML::Node& node, const std::string& file, const std::string& path,
                       const std::string& problem) {
  int line = 0;
  int column = 0;
  mark_of(node, line, column);
  throw ConfigError(file, path, problem, line, column);
}

const char* kind_name(const YAML::Node& node) {
  switch (node.Type()) {
    case YAML::NodeType::Null:
      return "nothing";
    case YAML::NodeType::Scalar:
      return "a scalar";
    case YAML::NodeType::Sequence:
      return "a sequence";
    case YAML::NodeType::Map:
      return "a mapping";
    default:
      return "an undefined value";
  }
}

// What the user wrote, for "got ..." in messages.
std::string got(const YAML::Node& node) {
  if (node.IsScalar()) return "'" + node.Scalar() + "'";
  return kind_name(node);
}

const std::string& scalar_or_fail(const YAML::Node& node, const std::string& file,
                                  const std::string& path, const char* expected) {
  if (!node.IsScalar()) fail(node, file, path, std::string("expected ") + expected + ", got " + got(node));
  return node.Scalar();
}

double parse_double(const YAML::Node& node, const std::string& file, const std::string& path) {
  const std::string& text = scalar_or_fail(node, file, path, "a number");
  // YAML spellings of the special values; everything else goes through strtod.
  std::string lower = text;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return std::tolower(c); });
  if (lower == ".inf" || lower == "+.inf") return std::numeric_limits<double>::infinity();
  if (lower == "-.inf") return -std::numeric_limits<double>::infinity();
  if (lower == ".nan") return std::numeric_limits<double>::quiet_NaN();
  if (text.empty()) fail(node, file, path, "expected a number, got ''");
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(text.c_str(), &end);
  if (end != text.c_str() + text.size() || lower == "nan" || lower == "inf" || lower == "infinity")
    fail(node, file, path, "expected a number, got " + got(node));
  if (errno == ERANGE && std::isinf(value)) fail(node, file, path, "number out of range: " + got(node));
  return value;
}

template <typename I>
I parse_integer(const YAML::Node& node, const std::string& file, const std::string& path) {
  const std::string& text = scalar_or_fail(node, file, path, "an integer");
  // Decimal, or hexadecimal with 0x; never octal (YAML 1.2 reads "010" as ten).
  size_t digits = (!text.empty() && (text[0] == '-' || text[0] == '+')) ? 1 : 0;
  const bool hex = text.size() > digits + 2 && text[digits] == '0' && (text[digits + 1] == 'x' || text[digits + 1] == 'X');
  const int base = hex ? 16 : 10;
  const bool negative = !text.empty() && text[0] == '-';
  if (text.size() <= digits || !std::isalnum(static_cast<unsigned char>(text[digits])))
    fail(node, file, path, "expected an integer, got " + got(node));
  char* end = nullptr;
  errno = 0;
  const std::string range = "[" + std::to_string(+std::numeric_limits<I>::min()) + ", " +
                            std::to_string(+std::numeric_limits<I>::max()) + "]";
  if constexpr (std::is_signed_v<I>) {
    const long long value = std::strtoll(text.c_str(), &end, base);
    if (end != text.c_str() + text.size()) fail(node, file, path, "expected an integer, got " + got(node));
    if (errno == ERANGE || value < std::numeric_limits<I>::min() || value > std::numeric_limits<I>::max())
      fail(node, file, path, "integer out of range " + range + ": " + got(node));
    return static_cast<I>(value);
  } else {
    const unsigned long long value = std::strtoull(text.c_str(), &end, base);
    if (end != text.c_str() + text.size()) fail(node, file, path, "expected an integer, got " + got(node));
    if (negative) fail(node, file, path, "expected a non-negative integer, got " + got(node));
    if (errno == ERANGE || value > std::numeric_limits<I>::max())
      fail(node, file, path, "integer out of range " + range + ": " + got(node));
    return static_cast<I>(value);
  }
}

bool parse_bool(const YAML::Node& node, const std::string& file, const std::string& path) {
  const std::string& text = scalar_or_fail(node, file, path, "true or false");
  std::string lower = text;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return std::tolower(c); });
  if (lower == "true" || lower == "yes" || lower == "on") return true;
  if (lower == "false" || lower == "no" || lower == "off") return false;
  fail(node, file, path, "expected true or false, got " + got(node));
}

// Levenshtein distance, for "did you mean" suggestions.
size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

template <typename Range>
void check_keys_impl(const Node& node, const Range& allowed) {
  if (node.yaml.IsNull()) return;  // an empty section has no unknown keys
  if (!node.yaml.IsMap()) fail(node.yaml, node.file, node.path, std::string("expected a mapping, got ") + got(node.yaml));
  for (const auto& entry : node.yaml) {
    const std::string key = entry.first.as<std::string>();
    bool known = false;
    for (const auto& name : allowed) known = known || std::string_view(name) == key;
    if (known) continue;
    std::string problem = "unknown key '" + key + "'";
    std::string_view best;
    size_t best_distance = std::numeric_limits<size_t>::max();
    for (const auto& name : allowed) {
      const size_t d = edit_distance(key, name);
      if (d < best_distance) {
        best_distance = d;
        best = name;
      }
    }
    // Close enough to be a typo: a few edits, or one is a prefix of the other ("gripforce").
    const bool prefix = !best.empty() && (std::string_view(key).substr(0, 4) == best.substr(0, 4));
    if (!best.empty() && (best_distance <= std::max<size_t>(2, key.size() / 3) || prefix))
      problem += " (did you mean '" + std::string(best) + "'?)";
    else if (!best.empty()) {
      problem += "; known keys:";
      for (const auto& name : allowed) problem += " " + std::string(name);
    }
    fail(entry.first, node.file, node.child_path(key), problem);
  }
}

}  // namespace

ConfigError::ConfigError(std::string file, std::string key_path, std::string problem, int line, int column)
    : std::runtime_error(format_message(file, key_path, problem, line, column)),
      file_(std::move(file)),
      key_path_(std::move(key_path)),
      problem_(std::move(problem)),
      line_(line),
      column_(column) {}

std::string Node::child_path(std::string_view key) const {
  return path.empty() ? std::string(key) : path + "." + std::string(key);
}

bool Node::has(std::string_view key) const {
  if (!yaml.IsMap()) return false;
  return static_cast<bool>(yaml[std::string(key)]);
}

Node load_string(const std::string& text, const std::string& name) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw ConfigError(name, "", "YAML parse error: " + e.msg, e.mark.line + 1, e.mark.column + 1);
  }
  if (root.IsNull()) root = YAML::Node(YAML::NodeType::Map);
  if (!root.IsMap()) fail(root, name, "", std::string("expected a mapping at the top level, got ") + got(root));
  return Node{root, name, ""};
}

Node load_file(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw ConfigError(path, "", "file not found");
  if (std::filesystem::is_directory(path, ec)) throw ConfigError(path, "", "is a directory, expected a YAML file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path, "", std::string("cannot read file: ") + std::strerror(errno));
  std::ostringstream text;
  text << in.rdbuf();
  return load_string(text.str(), path);
}

Node section(const Node& node, std::string_view key) {
  if (!node.has(key)) fail(node.yaml, node.file, node.child_path(key), "missing required section");
  Node child{node.yaml[std::string(key)], node.file, node.child_path(key)};
  if (child.yaml.IsNull()) child.yaml = YAML::Node(YAML::NodeType::Map);
  if (!child.yaml.IsMap()) fail(child.yaml, node.file, child.path, std::string("expected a mapping, got ") + got(child.yaml));
  return child;
}

Node optional_section(const Node& node, std::string_view key) {
  if (!node.has(key)) return Node{YAML::Node(YAML::NodeType::Map), node.file, node.child_path(key)};
  return section(node, key);
}

void check_keys(const Node& node, std::initializer_list<std::string_view> allowed) {
  check_keys_impl(node, allowed);
}

void check_keys(const Node& node, const std::vector<std::string>& allowed) { check_keys_impl(node, allowed); }

template <typename T>
T convert(const YAML::Node& value, const std::string& file, const std::string& path) {
  if constexpr (std::is_same_v<T, bool>) {
    return parse_bool(value, file, path);
  } else if constexpr (std::is_integral_v<T>) {
    return parse_integer<T>(value, file, path);
  } else if constexpr (std::is_floating_point_v<T>) {
    const double v = parse_double(value, file, path);
    if constexpr (std::is_same_v<T, float>) {
      if (std::isfinite(v) && std::abs(v) > std::numeric_limits<float>::max())
        fail(value, file, path, "number out of float range: " + got(value));
    }
    return static_cast<T>(v);
  } else if constexpr (std::is_same_v<T, std::string>) {
    return scalar_or_fail(value, file, path, "a string");
  } else {
    using Element = typename T::value_type;
    if (!value.IsSequence()) fail(value, file, path, std::string("expected a sequence, got ") + got(value));
    T out;
    out.reserve(value.size());
    for (size_t i = 0; i < value.size(); ++i)
      out.push_back(convert<Element>(value[i], file, path + "[" + std::to_string(i) + "]"));
    return out;
  }
}

#define TTVLA_CONFIG_INSTANTIATE(T)                                                                    \
  template T convert<T>(const YAML::Node&, const std::string&, const std::string&);                    \
  template std::vector<T> convert<std::vector<T>>(const YAML::Node&, const std::string&, const std::string&);

TTVLA_CONFIG_INSTANTIATE(bool)
TTVLA_CONFIG_INSTANTIATE(int8_t)
TTVLA_CONFIG_INSTANTIATE(uint8_t)
TTVLA_CONFIG_INSTANTIATE(int16_t)
TTVLA_CONFIG_INSTANTIATE(uint16_t)
TTVLA_CONFIG_INSTANTIATE(int32_t)
TTVLA_CONFIG_INSTANTIATE(uint32_t)
TTVLA_CONFIG_INSTANTIATE(long)
TTVLA_CONFIG_INSTANTIATE(unsigned long)
TTVLA_CONFIG_INSTANTIATE(long long)
TTVLA_CONFIG_INSTANTIATE(unsigned long long)
TTVLA_CONFIG_INSTANTIATE(float)
TTVLA_CONFIG_INSTANTIATE(double)
TTVLA_CONFIG_INSTANTIATE(std::string)
#undef TTVLA_CONFIG_INSTANTIATE

}  // namespace ttvla::config
