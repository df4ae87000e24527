// `ttvla eval` end to end: the command starts ttvla-sim and ttvla-expert as child processes, runs
// a suite through DDS and writes results.json in the documented shape.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

TEST(Eval, ExpertRunsASuiteThroughDdsAndWritesResults) {
  const std::string out = ::testing::TempDir() + "ttvla-eval-" + std::to_string(getpid());
  setenv("TTVLA_PARTITION", ("eval-test-" + std::to_string(getpid())).c_str(), 1);
  std::filesystem::remove_all(out);
  const std::string cmd = std::string(TTVLA_BINARY_DIR) + "/bin/ttvla eval --policy expert --suite training --trials 3 --seed 100 --out " + out + " > " + out + ".log 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << out << ".log";
  std::ifstream in(out + "/results.json");
  ASSERT_TRUE(in.good());
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["tasks"].size(), 1u);
  const auto& t = j["tasks"][0];
  EXPECT_EQ(t["task"], "training");
  EXPECT_EQ(t["arm"], "baseline");
  EXPECT_EQ(t["policy"], "expert");
  EXPECT_EQ(t["episodes"], 3);
  EXPECT_EQ(t["seeds"], (std::vector<int>{100, 101, 102}));
  EXPECT_DOUBLE_EQ(t["success_rate"].get<double>(), t["successes"].get<double>() / 3.0);
  EXPECT_GE(t["successes"].get<int>(), 2) << "the expert solves the training setting";
  EXPECT_EQ(j["episodes_not_finished"], 0);
  // One record per finished episode, appended as they finish.
  std::ifstream records(out + "/episodes.jsonl");
  int lines = 0;
  for (std::string line; std::getline(records, line);) ++lines;
  EXPECT_EQ(lines, 3);
}

TEST(Eval, UnknownSuiteIsAClearError) {
  const std::string log = ::testing::TempDir() + "ttvla-eval-bad.log";
  const std::string cmd = std::string(TTVLA_BINARY_DIR) + "/bin/ttvla eval --policy expert --suite visoin --trials 1 --out /tmp/x > " + log + " 2>&1";
  EXPECT_NE(std::system(cmd.c_str()), 0);
  std::ifstream in(log);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("unknown suite 'visoin'"), std::string::npos) << text;
}
