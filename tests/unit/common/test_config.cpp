// YAML config helpers: typed getters, defaults, unknown keys and the error messages (file, key
// path, position, problem) a user sees.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>

#include "ttvla/common/config.h"

using namespace ttvla::config;

namespace {

// The ConfigError thrown by `f`, or a test failure.
template <typename F>
ConfigError error_of(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e;
  }
  ADD_FAILURE() << "no ConfigError thrown";
  return ConfigError("", "", "none");
}

const char* kSim = R"(sim:
  physics:
    grip_force_n: 40
    mu: 1.5
    substeps: 100
    soft: yes
    name: cell
    gains: [1, 2.5, 3]
  bad:
    force: abc
    count: 1.5
    negative: -3
    huge: 99999999999
    list: 7
)";

}  // namespace

TEST(Config, ReadsTypedValuesFromNestedSections) {
  const Node root = load_string(kSim, "sim.yaml");
  const Node physics = section(section(root, "sim"), "physics");
  EXPECT_EQ(physics.path, "sim.physics");
  EXPECT_DOUBLE_EQ(required<double>(physics, "grip_force_n"), 40.0);
  EXPECT_FLOAT_EQ(required<float>(physics, "mu"), 1.5f);
  EXPECT_EQ(required<int>(physics, "substeps"), 100);
  EXPECT_EQ(required<uint32_t>(physics, "substeps"), 100u);
  EXPECT_TRUE(required<bool>(physics, "soft"));
  EXPECT_EQ(required<std::string>(physics, "name"), "cell");
  EXPECT_EQ(required<std::vector<double>>(physics, "gains"), (std::vector<double>{1.0, 2.5, 3.0}));
}

TEST(Config, OptionalFallsBackOnlyWhenAbsent) {
  const Node physics = section(section(load_string(kSim), "sim"), "physics");
  EXPECT_DOUBLE_EQ(optional<double>(physics, "mu", 9.0), 1.5);
  EXPECT_DOUBLE_EQ(optional<double>(physics, "damping", 0.25), 0.25);
  EXPECT_EQ(optional(physics, "label", "default"), "default");
  // A present but malformed value is an error, not a silent default.
  const Node bad = section(section(load_string(kSim), "sim"), "bad");
  EXPECT_THROW(optional<double>(bad, "force", 1.0), ConfigError);
}

TEST(Config, WrongTypeNamesFileKeyPathAndValue) {
  const Node bad = section(section(load_string(kSim, "sim.yaml"), "sim"), "bad");
  const ConfigError e = error_of([&] { required<double>(bad, "force"); });
  EXPECT_EQ(e.file(), "sim.yaml");
  EXPECT_EQ(e.key_path(), "sim.bad.force");
  EXPECT_EQ(e.problem(), "expected a number, got 'abc'");
  EXPECT_EQ(e.line(), 10);
  EXPECT_NE(std::string(e.what()).find("sim.yaml:10:"), std::string::npos) << e.what();
  EXPECT_NE(std::string(e.what()).find("sim.bad.force: expected a number, got 'abc'"), std::string::npos);
}

TEST(Config, IntegersMustBeIntegralAndInRange) {
  const Node bad = section(section(load_string(kSim), "sim"), "bad");
  EXPECT_EQ(error_of([&] { required<int>(bad, "count"); }).problem(), "expected an integer, got '1.5'");
  EXPECT_EQ(error_of([&] { required<uint32_t>(bad, "negative"); }).problem(),
            "expected a non-negative integer, got '-3'");
  EXPECT_EQ(required<int>(bad, "negative"), -3);
  EXPECT_NE(error_of([&] { required<int32_t>(bad, "huge"); }).problem().find("out of range"), std::string::npos);
  EXPECT_EQ(required<int64_t>(bad, "huge"), 99999999999LL);
}

TEST(Config, RejectsScalarWhereSequenceExpected) {
  const Node bad = section(section(load_string(kSim), "sim"), "bad");
  const ConfigError e = error_of([&] { required<std::vector<int>>(bad, "list"); });
  EXPECT_EQ(e.problem(), "expected a sequence, got '7'");
  const Node physics = section(section(load_string("sim: {physics: {gains: [1, x]}}"), "sim"), "physics");
  EXPECT_EQ(error_of([&] { required<std::vector<int>>(physics, "gains"); }).key_path(), "sim.physics.gains[1]");
}

TEST(Config, MissingRequiredKeyIsNamed) {
  const Node physics = section(section(load_string(kSim, "sim.yaml"), "sim"), "physics");
  const ConfigError e = error_of([&] { required<double>(physics, "damping"); });
  EXPECT_EQ(e.key_path(), "sim.physics.damping");
  EXPECT_EQ(e.problem(), "missing required key");
  EXPECT_EQ(error_of([&] { section(physics, "joints"); }).problem(), "missing required section");
  EXPECT_TRUE(optional_section(physics, "joints").yaml.IsMap());
}

TEST(Config, UnknownKeyIsReportedWithSuggestion) {
  const Node physics = section(load_string("physics:\n  gripforce: 40\n  mu: 1\n", "cell.yaml"), "physics");
  const ConfigError e = error_of([&] { check_keys(physics, {"grip_force_n", "mu"}); });
  EXPECT_EQ(e.key_path(), "physics.gripforce");
  EXPECT_EQ(e.problem(), "unknown key 'gripforce' (did you mean 'grip_force_n'?)");
  EXPECT_EQ(e.line(), 2);
  EXPECT_NO_THROW(check_keys(section(load_string("physics: {mu: 1}"), "physics"), {"grip_force_n", "mu"}));
  // Nothing close: the message lists what is known.
  const ConfigError far = error_of([&] { check_keys(physics, std::vector<std::string>{"zeta", "mu"}); });
  EXPECT_NE(far.problem().find("known keys: zeta mu"), std::string::npos) << far.problem();
}

TEST(Config, FileNotFoundIsAnError) {
  const ConfigError e = error_of([] { load_file("/nonexistent/ttvla/config.yaml"); });
  EXPECT_EQ(e.file(), "/nonexistent/ttvla/config.yaml");
  EXPECT_EQ(e.problem(), "file not found");
}

TEST(Config, ParseErrorHasLineAndColumn) {
  const auto path = std::filesystem::temp_directory_path() / ("ttvla_test_config_" + std::to_string(::getpid()) + ".yaml");
  std::ofstream(path) << "sim:\n  physics:\n    mu: [1, 2\n  other: 3\n";
  const ConfigError e = error_of([&] { load_file(path.string()); });
  std::filesystem::remove(path);
  EXPECT_EQ(e.file(), path.string());
  EXPECT_GT(e.line(), 0);
  EXPECT_GT(e.column(), 0);
  EXPECT_NE(e.problem().find("YAML parse error"), std::string::npos) << e.what();
}

TEST(Config, EmptyFileIsAnEmptyMapping) {
  const auto path = std::filesystem::temp_directory_path() / ("ttvla_test_empty_" + std::to_string(::getpid()) + ".yaml");
  std::ofstream(path) << "";
  const Node root = load_file(path.string());
  std::filesystem::remove(path);
  EXPECT_TRUE(root.yaml.IsMap());
  EXPECT_EQ(optional<int>(root, "x", 7), 7);
}

TEST(Config, TopLevelMustBeAMapping) {
  EXPECT_EQ(error_of([] { load_string("- 1\n- 2\n", "list.yaml"); }).problem(),
            "expected a mapping at the top level, got a sequence");
}

TEST(Config, BoolsAndSpecialNumbers) {
  const Node n = load_string("a: off\nb: TRUE\nc: maybe\nd: .inf\ne: 0x1F\nf: 010\n");
  EXPECT_FALSE(required<bool>(n, "a"));
  EXPECT_TRUE(required<bool>(n, "b"));
  EXPECT_EQ(error_of([&] { required<bool>(n, "c"); }).problem(), "expected true or false, got 'maybe'");
  EXPECT_EQ(required<double>(n, "d"), std::numeric_limits<double>::infinity());
  EXPECT_EQ(required<int>(n, "e"), 31);
  EXPECT_EQ(required<int>(n, "f"), 10);  // YAML 1.2: decimal, not octal
}
