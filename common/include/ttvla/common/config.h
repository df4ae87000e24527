// YAML configuration loading with errors a user can act on: every error names the file, the key
// path (e.g. `sim.physics.grip_force_n`), the line/column where known and the problem
// ("expected a number, got 'abc'", "unknown key 'gripforce' (did you mean 'grip_force'?)").
//
//   auto root = ttvla::config::load_file("sim.yaml");
//   auto physics = ttvla::config::section(root, "physics");
//   ttvla::config::check_keys(physics, {"grip_force_n", "mu"});
//   double grip = ttvla::config::required<double>(physics, "grip_force_n");
//   double mu = ttvla::config::optional<double>(physics, "mu", 1.5);
//
// Supported value types: bool, the integer types, float, double, std::string, std::vector<T> of
// those. Integers must be integral and in range; bools are true/false/yes/no/on/off.
#pragma once

#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <initializer_list>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace ttvla::config {

class ConfigError : public std::runtime_error {
 public:
  // `line` and `column` are 1-based; 0 when unknown.
  ConfigError(std::string file, std::string key_path, std::string problem, int line = 0,
              int column = 0);
  const std::string& file() const { return file_; }
  const std::string& key_path() const { return key_path_; }
  const std::string& problem() const { return problem_; }
  int line() const { return line_; }
  int column() const { return column_; }

 private:
  std::string file_;
  std::string key_path_;
  std::string problem_;
  int line_;
  int column_;
};

// A YAML node together with where it came from, so that errors can say so.
struct Node {
  YAML::Node yaml;
  std::string file;  // the file name (or "<string>") as given to load_*
  std::string path;  // dotted key path from the root; empty for the root

  // The key path of `key` below this node, e.g. "sim.physics" + "mu" -> "sim.physics.mu".
  std::string child_path(std::string_view key) const;
  bool has(std::string_view key) const;
};

// Loads a YAML file; throws ConfigError on a missing/unreadable file or a parse error (with the
// line and column of the error). An empty file gives an empty mapping.
Node load_file(const std::string& path);
// Same for YAML text; `name` stands in for the file name in errors.
Node load_string(const std::string& text, const std::string& name = "<string>");

// A required / optional mapping below `node` (optional_section gives an empty mapping when absent).
Node section(const Node& node, std::string_view key);
Node optional_section(const Node& node, std::string_view key);

// Throws on the first key of the mapping `node` that is not in `allowed` (with a suggestion when
// one allowed key is close). Also throws when `node` is not a mapping.
void check_keys(const Node& node, std::initializer_list<std::string_view> allowed);
void check_keys(const Node& node, const std::vector<std::string>& allowed);

// Converts a scalar (or sequence for std::vector<T>) to T; throws ConfigError naming `path`.
template <typename T>
T convert(const YAML::Node& value, const std::string& file, const std::string& path);

template <typename T>
T required(const Node& node, std::string_view key) {
  if (!node.has(key)) {
    const YAML::Mark mark = node.yaml.Mark();
    throw ConfigError(node.file, node.child_path(key), "missing required key",
                      mark.is_null() ? 0 : mark.line + 1, mark.is_null() ? 0 : mark.column + 1);
  }
  return convert<T>(node.yaml[std::string(key)], node.file, node.child_path(key));
}

template <typename T>
T optional(const Node& node, std::string_view key, const T& fallback) {
  if (!node.has(key)) return fallback;
  const YAML::Node value = node.yaml[std::string(key)];
  if (value.IsNull()) return fallback;  // `key:` with nothing after it means "use the default"
  return convert<T>(value, node.file, node.child_path(key));
}

// String literals as defaults: optional<std::string>(n, "k", "x") works through this overload.
inline std::string optional(const Node& node, std::string_view key, const char* fallback) {
  return optional<std::string>(node, key, std::string(fallback));
}

}  // namespace ttvla::config
