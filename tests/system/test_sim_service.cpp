// ttvla-sim and ttvla-expert as separate processes: determinism across processes, the join and
// lockstep timeouts, bad episode commands, and a short expert episode through DDS.
#include <gtest/gtest.h>

#include <chrono>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "ttvla/dds/endpoint.h"
#include "../support/raw_writer.h"
#include "../support/messages.h"
#include "../support/service.h"

using namespace ttvla;
using namespace std::chrono_literals;

namespace {

using ttvla::testing::Service;

// Each test runs in a domain and partition of its own so tests (and parallel ctest jobs) never cross-talk.
class SimServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    domain_ = ttvla::testing::isolate_dds("sim-test");
    partition_ = std::getenv("TTVLA_PARTITION");
  }
  int domain_ = 0;
  std::string partition_;
};

uint64_t fnv1a(const std::vector<uint8_t>& bytes, uint64_t h = 1469598103934665603ULL) {
  for (uint8_t b : bytes) h = (h ^ b) * 1099511628211ULL;
  return h;
}

using ttvla::testing::start_command;

// Waits for the FINISHED or FAILED status of `id`.
bool final_status(ttvla::dds::Reader<msg::EpisodeStatus>& statuses, uint64_t id, msg::EpisodeStatus* out,
                  std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (!statuses.take(*out, 200ms)) continue;
    if (out->episode_id() == id && (out->state() == msg::FINISHED || out->state() == msg::FAILED)) return true;
  }
  return false;
}

// Runs one expert episode through a fresh sim + expert pair of processes and hashes every
// observation frame it publishes.
uint64_t episode_hash(uint64_t seed, uint32_t horizon, int* frames) {
  Service sim("ttvla-sim", {"--observers", "1"});  // this test's reader: the expert reads sim state
  Service expert("ttvla-expert");
  ttvla::dds::Participant participant({.name = "test"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(participant);
  ttvla::dds::Reader<msg::Observation> observations(participant);
  EXPECT_TRUE(commands.wait_for_matched(1, 30s));
  EXPECT_TRUE(observations.wait_for_matched(1, 30s));
  EXPECT_TRUE(commands.write(start_command(7, "training", seed, horizon)));
  uint64_t h = 1469598103934665603ULL;
  *frames = 0;
  msg::Observation o;
  msg::EpisodeStatus s;
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  while (*frames < static_cast<int>(horizon) + 1 && std::chrono::steady_clock::now() < deadline) {
    if (!observations.take(o, 200ms)) continue;
    EXPECT_EQ(o.step(), static_cast<uint32_t>(*frames)) << "frames arrive in order, none lost";
    h = fnv1a(o.pixels(), h);
    ++*frames;
  }
  EXPECT_TRUE(final_status(statuses, 7, &s, 30s));
  EXPECT_EQ(s.state(), msg::FINISHED) << s.reason().to_string();
  return h;
}

}  // namespace

TEST_F(SimServiceTest, SameSeedGivesIdenticalObservationBytesInSeparateProcesses) {
  int frames_a = 0, frames_b = 0;
  const uint64_t a = episode_hash(5, 12, &frames_a);
  const uint64_t b = episode_hash(5, 12, &frames_b);
  EXPECT_EQ(frames_a, 13);
  EXPECT_EQ(frames_b, 13);
  EXPECT_EQ(a, b);
}

// Nobody to act, or fewer readers than --observers asks for: the episode fails after the
// join timeout with a reason, and the sim serves the next command.
TEST_F(SimServiceTest, MissingPolicyOrObserversEndTheEpisodeAfterTheJoinTimeout) {
  Service sim("ttvla-sim", {"--join-timeout", "1", "--observers", "1"});
  ttvla::dds::Participant participant({.name = "test"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(participant);
  ASSERT_TRUE(commands.wait_for_matched(1, 30s));
  ASSERT_TRUE(commands.write(start_command(15, "training", 1, 5)));
  msg::EpisodeStatus s;
  ASSERT_TRUE(final_status(statuses, 15, &s, 30s));
  EXPECT_EQ(s.state(), msg::FAILED);
  EXPECT_EQ(s.reason().to_string(), "a policy or 1 readers of observations did not join within 1 s");
  auto realtime = start_command(16, "training", 1, 5);
  realtime.mode(msg::REALTIME);
  ASSERT_TRUE(commands.write(realtime));
  ASSERT_TRUE(final_status(statuses, 16, &s, 30s));
  EXPECT_EQ(s.reason().to_string(), "1 readers of observations did not join within 1 s");
}

TEST_F(SimServiceTest, MissingActionEndsTheEpisodeWithAReason) {
  Service sim("ttvla-sim", {"--action-timeout", "1"});
  ttvla::dds::Participant participant({.name = "silent-policy"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(participant);
  ttvla::dds::Reader<msg::SimState> states(participant);  // looks like a policy ...
  ttvla::dds::Writer<msg::Action> actions(participant);   // ... that never answers
  ASSERT_TRUE(commands.wait_for_matched(1, 30s));
  ASSERT_TRUE(actions.wait_for_matched(1, 30s));
  ASSERT_TRUE(commands.write(start_command(11, "training", 1, 20)));
  msg::EpisodeStatus s;
  ASSERT_TRUE(final_status(statuses, 11, &s, 30s));
  EXPECT_EQ(s.state(), msg::FAILED);
  EXPECT_NE(s.reason().to_string().find("no action for step 0"), std::string::npos) << s.reason().to_string();
}

TEST_F(SimServiceTest, BadCommandsFailWithAReasonAndTheServiceGoesOn) {
  Service sim("ttvla-sim");
  Service expert("ttvla-expert");
  ttvla::dds::Participant participant({.name = "test"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(participant);
  ASSERT_TRUE(commands.wait_for_matched(1, 30s));
  msg::EpisodeStatus s;
  ASSERT_TRUE(commands.write(start_command(21, "no_such_task", 1, 10)));
  ASSERT_TRUE(final_status(statuses, 21, &s, 30s));
  EXPECT_EQ(s.state(), msg::FAILED);
  EXPECT_NE(s.reason().to_string().find("no_such_task"), std::string::npos) << s.reason().to_string();
  ASSERT_TRUE(commands.write(start_command(22, "training", 1, 5000)));
  ASSERT_TRUE(final_status(statuses, 22, &s, 30s));
  EXPECT_EQ(s.state(), msg::FAILED);
  EXPECT_NE(s.reason().to_string().find("horizon"), std::string::npos) << s.reason().to_string();
  // Still serving.
  ASSERT_TRUE(commands.write(start_command(23, "training", 1, 5)));
  ASSERT_TRUE(final_status(statuses, 23, &s, 60s));
  EXPECT_EQ(s.state(), msg::FINISHED) << s.reason().to_string();
}

TEST_F(SimServiceTest, InvalidActionsAreRejectedAndTheEpisodeGoesOn) {
  Service sim("ttvla-sim", {"--action-timeout", "5"});
  ttvla::dds::Participant participant({.name = "test-policy"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(participant);
  ttvla::dds::Reader<msg::SimState> states(participant);
  ttvla::dds::Writer<msg::Action> actions(participant);
  ttvla::testing::RawWriter<msg::Action, msg::ActionPubSubType> foreign(domain_, partition_, ttvla::dds::topic::kAction,
                                                                         ttvla::dds::profile::kAction);
  ASSERT_TRUE(commands.wait_for_matched(1, 30s));
  ASSERT_TRUE(actions.wait_for_matched(1, 30s));
  ASSERT_TRUE(foreign.wait_for_matched(30s));
  const uint32_t horizon = 4;
  ASSERT_TRUE(commands.write(start_command(31, "training", 2, horizon)));
  msg::SimState s;
  for (uint32_t t = 0; t < horizon; ++t) {
    do {
      ASSERT_TRUE(states.take(s, 20s)) << "no sim state for step " << t;
    } while (s.step() != t);
    // First what a broken policy would send: NaN, an old schema, another episode's answer.
    auto nan_action = ttvla::dds::make_sample<msg::Action>();
    nan_action.episode_id(31);
    nan_action.step(t);
    nan_action.control()[0] = std::numeric_limits<float>::quiet_NaN();
    ASSERT_TRUE(foreign.write(nan_action));
    auto old_schema = nan_action;
    old_schema.control()[0] = 0.0f;
    old_schema.schema_version(0);
    ASSERT_TRUE(foreign.write(old_schema));
    auto other_episode = ttvla::dds::make_sample<msg::Action>();
    other_episode.episode_id(999);
    other_episode.step(t);
    ASSERT_TRUE(actions.write(other_episode));
    // Then the real answer.
    auto good = ttvla::dds::make_sample<msg::Action>();
    good.episode_id(31);
    good.step(t);
    good.control()[6] = 1.0f;
    ASSERT_TRUE(actions.write(good));
  }
  msg::EpisodeStatus status;
  ASSERT_TRUE(final_status(statuses, 31, &status, 30s));
  EXPECT_EQ(status.state(), msg::FINISHED) << status.reason().to_string();
  EXPECT_EQ(status.step(), horizon);
}

// A policy that cannot act (its model server died) says why in an Action's `failure`: the sim
// ends the episode at once with that reason instead of waiting out its action timeout.
TEST_F(SimServiceTest, APolicyFailureEndsTheEpisodeWithItsReason) {
  Service sim("ttvla-sim", {"--action-timeout", "60"});
  ttvla::dds::Participant participant({.name = "test-policy"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(participant);
  ttvla::dds::Reader<msg::SimState> states(participant);
  ttvla::dds::Writer<msg::Action> actions(participant);
  ASSERT_TRUE(commands.wait_for_matched(1, 30s));
  ASSERT_TRUE(actions.wait_for_matched(1, 30s));
  ASSERT_TRUE(commands.write(start_command(32, "training", 2, 4)));
  msg::SimState s;
  for (uint32_t t = 0; t < 2; ++t) {
    do {
      ASSERT_TRUE(states.take(s, 20s)) << "no sim state for step " << t;
    } while (s.step() != t);
    auto a = ttvla::dds::make_sample<msg::Action>();
    a.episode_id(32);
    a.step(t);
    if (t == 1) a.failure("model server ws://127.0.0.1:1: connection refused");
    ASSERT_TRUE(actions.write(a));
  }
  const auto start = std::chrono::steady_clock::now();
  msg::EpisodeStatus status;
  ASSERT_TRUE(final_status(statuses, 32, &status, 30s));
  EXPECT_LT(std::chrono::steady_clock::now() - start, 20s) << "ended at once, not after the 60 s action timeout";
  EXPECT_EQ(status.state(), msg::FAILED);
  EXPECT_EQ(status.step(), 1u);
  EXPECT_EQ(status.reason().to_string(), "policy: model server ws://127.0.0.1:1: connection refused");
}

TEST_F(SimServiceTest, RealtimeModeStepsAtTheControlRateAndFinishes) {
  Service sim("ttvla-sim", {"--observers", "1"});
  Service expert("ttvla-expert");
  ttvla::dds::Participant participant({.name = "test"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(participant);
  ttvla::dds::Reader<msg::Observation> observations(participant);
  ASSERT_TRUE(commands.wait_for_matched(1, 30s));
  ASSERT_TRUE(observations.wait_for_matched(1, 30s));
  const uint32_t horizon = 10;
  auto c = start_command(41, "training", 3, horizon);
  c.mode(msg::REALTIME);
  const auto start = std::chrono::steady_clock::now();
  ASSERT_TRUE(commands.write(c));
  // Count frames while the episode runs (the reader keeps only the last few).
  int frames = 0;
  msg::Observation o;
  msg::EpisodeStatus s;
  bool done = false;
  while (!done && std::chrono::steady_clock::now() - start < 60s) {
    while (observations.try_take(o)) ++frames;
    if (statuses.take(s, 20ms) && s.episode_id() == 41 && (s.state() == msg::FINISHED || s.state() == msg::FAILED))
      done = true;
  }
  ASSERT_TRUE(done);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(s.state(), msg::FINISHED) << s.reason().to_string();
  EXPECT_EQ(s.step(), horizon);
  // The sim does not run ahead of the 5 Hz control clock (a lower bound only: the machine may be slow).
  EXPECT_GE(wall_s, horizon * 0.2 - 0.05);
  // The final observation may arrive after the status (a large sample); wait for it, bounded.
  const auto drain_until = std::chrono::steady_clock::now() + 10s;
  while (frames < static_cast<int>(horizon) + 1 && std::chrono::steady_clock::now() < drain_until)
    if (observations.take(o, 50ms)) ++frames;
  while (observations.try_take(o)) ++frames;  // and nothing beyond it
  EXPECT_EQ(frames, static_cast<int>(horizon) + 1);
}
