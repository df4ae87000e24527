// DDS Security end to end (deploy/security/make-security.sh, TTVLA_SECURITY_DIR): a TT-VLA
// episode runs with authentication, access control and encryption; a participant whose
// certificate another CA signed, or that has none, never meets the services; a participant with
// a valid certificate but without the permission cannot publish adapters or actions, and
// permissions signed by another CA are refused; a service told to reach other hosts refuses to
// start without security unless told to run open.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "ttvla/dds/endpoint.h"
#include "../support/service.h"

using namespace ttvla;
using namespace std::chrono_literals;

namespace {

const std::string kMake = std::string(TTVLA_SOURCE_DIR) + "/deploy/security/make-security.sh";

class Security : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = std::filesystem::temp_directory_path() / ("ttvla_security_" + std::to_string(getpid()));
    std::filesystem::remove_all(root_);
    for (const char* name : {"good", "rogue"})
      ASSERT_EQ(std::system((kMake + " " + (root_ / name).string() + " >/dev/null 2>&1").c_str()), 0) << name;
  }
  static void TearDownTestSuite() { std::filesystem::remove_all(root_); }
  void SetUp() override { ttvla::testing::isolate_dds("security"); }
  void TearDown() override {
    for (const char* name : {"TTVLA_SECURITY_DIR", "TTVLA_SECURITY_IDENTITY", "TTVLA_PEERS", "TTVLA_INSECURE"})
      unsetenv(name);
  }
  static void use(const std::string& which, const std::string& identity = "") {
    setenv("TTVLA_SECURITY_DIR", (root_ / which).c_str(), 1);
    if (identity.empty())
      unsetenv("TTVLA_SECURITY_IDENTITY");
    else
      setenv("TTVLA_SECURITY_IDENTITY", identity.c_str(), 1);
  }
  static std::filesystem::path root_;
};
std::filesystem::path Security::root_;

TEST_F(Security, TtvlaEpisodeRunsAuthenticatedAndEncrypted) {
  use("good");  // every service takes its own identity from its participant name
  const std::string out = (root_ / "eval").string();
  std::filesystem::remove_all(out);
  ttvla::testing::Service eval("ttvla", {"eval", "--policy", "vla", "--arms", "ttvla", "--suite", "training", "--trials",
                                         "1", "--horizon", "16", "--out", out},
                               (root_ / "eval.log").string());
  // Every service's log, for a failure's message (the folder goes away with the suite).
  auto logs = [&] {
    std::string all = eval.log();
    for (const auto& f : std::filesystem::directory_iterator(out + "/logs")) {
      std::ifstream in(f.path());
      all += "\n--- " + f.path().filename().string() + "\n" + std::string(std::istreambuf_iterator<char>(in), {});
    }
    return all;
  };
  ASSERT_EQ(eval.wait_exit(180s), 0) << logs();
  std::ifstream records(out + "/episodes.jsonl");
  std::string line;
  ASSERT_TRUE(std::getline(records, line)) << logs();
  const nlohmann::json episode = nlohmann::json::parse(line);
  EXPECT_TRUE(episode["finished"].get<bool>()) << line;
  EXPECT_EQ(episode["progress"].size(), 17u) << line << logs();
  std::ifstream inference_log(out + "/logs/ttvla-inference.log");
  const std::string inference(std::istreambuf_iterator<char>(inference_log), {});
  EXPECT_NE(inference.find("adapters applied"), std::string::npos) << logs();
  EXPECT_EQ(inference.find("adapters applied 0"), std::string::npos) << "the learner's adapters crossed: " << logs();
}

// A secure sim, and would-be controllers: another CA's certificate, none at all, and (the
// control) a valid one.
TEST_F(Security, ParticipantsWithoutAValidCertificateNeverMeetTheServices) {
  use("good");
  ttvla::testing::Service sim("ttvla-sim", {}, (root_ / "sim.log").string());
  ASSERT_TRUE(sim.wait_for_log("ready", 30s)) << sim.log();

  auto meets_sim = [](std::chrono::milliseconds wait) {
    dds::Participant p({.name = "ttvla-eval"});
    dds::Writer<msg::EpisodeCommand> commands(p);
    dds::Reader<msg::EpisodeStatus> statuses(p);
    return commands.wait_for_matched(1, wait) || statuses.wait_for_matched(1, std::chrono::milliseconds(1));
  };
  use("rogue", "eval");  // a certificate for "ttvla-eval", but from another CA
  EXPECT_FALSE(meets_sim(5s)) << "a participant certified by another CA met the sim";
  unsetenv("TTVLA_SECURITY_DIR");
  EXPECT_FALSE(meets_sim(3s)) << "a participant without security met the sim";
  use("good", "eval");  // 60 s: handshakes under a loaded test run have taken over 15 s
  EXPECT_TRUE(meets_sim(60s)) << "the evaluator's own identity must meet the sim: " << sim.log();
}

TEST_F(Security, ValidCertificateWithoutPermissionCannotPublishAdaptersOrActions) {
  use("good", "reward");  // may publish progress only
  dds::Participant reward({.name = "ttvla-reward"});
  EXPECT_NO_THROW(dds::Writer<msg::Progress>{reward});
  EXPECT_THROW(dds::Writer<msg::LoraDelta>{reward}, dds::DdsError) << "the reward identity published adapters";
  EXPECT_THROW(dds::Writer<msg::Action>{reward}, dds::DdsError) << "the reward identity published actions";
  EXPECT_THROW(dds::Writer<msg::Observation>{reward}, dds::DdsError) << "the reward identity published observations";
}

TEST_F(Security, PermissionsSignedByAnotherCaAreRefused) {
  // The rogue CA signs a permissions file that grants the reward identity the adapters topic.
  const auto good = root_ / "good", forged = root_ / "forged";
  std::filesystem::remove_all(forged);
  std::filesystem::copy(good, forged);
  std::string xml;
  {
    std::ifstream in(good / "learner.permissions.xml");
    xml.assign(std::istreambuf_iterator<char>(in), {});
  }
  for (const auto& [from, to] : {std::pair<std::string, std::string>{"ttvla-learner", "ttvla-reward"}}) {
    for (size_t at = xml.find(from); at != std::string::npos; at = xml.find(from, at + to.size())) xml.replace(at, from.size(), to);
  }
  std::ofstream(forged / "reward.permissions.xml") << xml;
  const std::string rogue = (root_ / "rogue").string();
  ASSERT_EQ(std::system(("openssl smime -sign -in " + (forged / "reward.permissions.xml").string() + " -text -out " +
                         (forged / "reward.permissions.p7s").string() + " -signer " + rogue + "/ca.pem -inkey " + rogue +
                         "/ca.key.pem").c_str()),
            0);
  use("forged", "reward");
  EXPECT_THROW(dds::Participant({.name = "ttvla-reward"}), dds::DdsError);
}

// Across hosts (here TTVLA_PEERS with another host's address) a service will not run open by
// default: it exits at once naming what reached out and the two ways on. The networked and
// secured cases themselves are tests/system/test_multi_host.cpp's.
TEST_F(Security, AServiceToldToReachOtherHostsRefusesToStartWithoutIt) {
  setenv("TTVLA_PEERS", "192.0.2.77", 1);
  ttvla::testing::Service refused("ttvla-sim", {}, (root_ / "refused.log").string());
  EXPECT_EQ(refused.wait_exit(30s), 2) << refused.log();
  EXPECT_NE(refused.log().find("reaches other hosts (TTVLA_PEERS=192.0.2.77) but DDS Security is off"), std::string::npos)
      << refused.log();
  setenv("TTVLA_INSECURE", "1", 1);
  ttvla::testing::Service open("ttvla-sim", {}, (root_ / "open.log").string());
  EXPECT_TRUE(open.wait_for_log("ready", 30s)) << open.log();
  EXPECT_NE(open.log().find("WITHOUT DDS Security (TTVLA_INSECURE=1)"), std::string::npos) << open.log();
}

// The reproduction of the handshake race (docs/RELIABILITY.md, "DDS Security pairings that never
// complete"): four secure participants, then, round after round, a fifth that meets all four at
// once. A round fails when its writer has not matched all four readers 20 s on (the others take
// about a second). Disabled: 100 rounds take minutes.
//   build/bin/ttvla_tests_system --gtest_also_run_disabled_tests \
//     --gtest_filter='Security.DISABLED_AParticipantMeetingFourAtOnceMatchesEveryOne'
// TTVLA_HANDSHAKE_ROUNDS sets the rounds (100).
TEST_F(Security, DISABLED_AParticipantMeetingFourAtOnceMatchesEveryOne) {
  const char* rounds_text = std::getenv("TTVLA_HANDSHAKE_ROUNDS");
  const int rounds = rounds_text ? std::atoi(rounds_text) : 100;
  use("good", "record");  // may read every topic
  std::vector<std::unique_ptr<dds::Participant>> four;
  std::vector<std::unique_ptr<dds::Reader<msg::EpisodeCommand>>> readers;
  for (int i = 0; i < 4; ++i) {
    four.push_back(std::make_unique<dds::Participant>(dds::ParticipantOptions{.name = "ttvla-record-" + std::to_string(i)}));
    readers.push_back(std::make_unique<dds::Reader<msg::EpisodeCommand>>(*four.back()));
  }
  use("good", "eval");  // may publish episode commands
  int hung = 0;
  for (int round = 0; round < rounds; ++round) {
    dds::Participant fifth({.name = "ttvla-eval"});
    dds::Writer<msg::EpisodeCommand> commands(fifth);
    const auto start = std::chrono::steady_clock::now();
    const bool all = commands.wait_for_matched(4, 20s);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!all) ++hung;
    std::printf("round %d: %zu of 4 matched after %.2f s%s\n", round + 1, commands.matched(), s, all ? "" : "  HUNG");
    std::fflush(stdout);
  }
  std::printf("%d of %d rounds left a pairing incomplete after 20 s\n", hung, rounds);
  EXPECT_EQ(hung, 0);
}

}  // namespace
