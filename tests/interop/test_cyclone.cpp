// The topic contract holds for another DDS vendor: Cyclone DDS's idlc compiles idl/ttvla.idl, and
// a Cyclone participant (tests/interop/cyclone_progress.c) replaces ttvla-reward in an eval: the
// learner updates on its progress, and it reads every episode's status.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "../support/service.h"

namespace {

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

TEST(Interop, CycloneIdlcCompilesTheContract) {
  const std::string out = ::testing::TempDir() + "ttvla-idlc-" + std::to_string(getpid());
  std::filesystem::create_directories(out);
  const std::string command = std::string(TTVLA_CYCLONE_IDLC) + " -x final -l c -o " + out + " " + TTVLA_SOURCE_DIR +
                              "/idl/ttvla.idl > " + out + "/idlc.log 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << read_text(out + "/idlc.log");
  const std::string header = read_text(out + "/ttvla.h");
  for (const char* type : {"ttvla_msg_Observation", "ttvla_msg_Action", "ttvla_msg_Progress", "ttvla_msg_LoraDelta",
                           "ttvla_msg_EpisodeCommand", "ttvla_msg_EpisodeStatus", "ttvla_msg_SimState"})
    EXPECT_NE(header.find(std::string("extern const dds_topic_descriptor_t ") + type + "_desc"), std::string::npos)
        << type;
  std::filesystem::remove_all(out);
}

TEST(Interop, ACycloneEstimatorReplacesTheRewardServiceAndReadsTheStatuses) {
  ttvla::testing::isolate_dds("interop-cyclone");
  const std::string out = ::testing::TempDir() + "ttvla-interop-" + std::to_string(getpid());
  std::filesystem::remove_all(out);
  auto estimator = ttvla::testing::Service::program(std::string(TTVLA_BINARY_DIR) + "/bin/ttvla-cyclone-progress", {},
                                                    out + "-cyclone.log");
  ASSERT_TRUE(estimator->wait_for_log("ready", std::chrono::seconds(10))) << estimator->log();
  constexpr int kHorizon = 17;  // two updates at K = 8
  const int rc = std::system((std::string(TTVLA_BINARY_DIR) +
                              "/bin/ttvla eval --policy vla --arms ttvla --estimator external --suite training "
                              "--trials 1 --horizon " + std::to_string(kHorizon) + " --out " + out + " > " + out +
                              ".log 2>&1")
                                 .c_str());
  const std::string log = read_text(out + ".log");
  ASSERT_EQ(rc, 0) << log;

  std::ifstream records(out + "/episodes.jsonl");
  std::string line;
  ASSERT_TRUE(std::getline(records, line)) << log;
  const nlohmann::json r = nlohmann::json::parse(line);
  ASSERT_TRUE(r["finished"].get<bool>()) << line;
  // Every observation's progress is the Cyclone estimator's: step / (step + 20).
  ASSERT_EQ(r["progress"].size(), static_cast<size_t>(kHorizon + 1)) << line;
  for (size_t t = 0; t < r["progress"].size(); ++t)
    EXPECT_FLOAT_EQ(r["progress"][t].get<float>(), static_cast<float>(t) / (static_cast<float>(t) + 20.0f)) << t;
  ASSERT_TRUE(r.contains("updates")) << line;
  EXPECT_EQ(r["updates"].size(), 2u) << "the learner updated on the Cyclone participant's progress: " << line;

  // The Cyclone participant heard the recorded episode end.
  const std::string status = "status " + std::to_string(r["episode_id"].get<uint64_t>()) + " FINISHED ";
  EXPECT_TRUE(estimator->wait_for_log(status, std::chrono::seconds(5))) << estimator->log();
  if (!::testing::Test::HasFailure()) {
    std::filesystem::remove_all(out);
    std::filesystem::remove(out + ".log");
  }
}
