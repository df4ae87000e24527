// ttvla-inference as a separate process: it answers observations with sampled actions, rejects
// bad observations and bad adapters with a reason (and keeps serving), applies valid adapters,
// waits in lockstep for the adapter that is due, and returns to the base adapter per episode.
// A small random model keeps the test fast; the service does not care what the weights learned.
#include <gtest/gtest.h>

#include <filesystem>
#include <limits>

#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/policy/model.h"
#include "../support/raw_writer.h"
#include "../support/messages.h"
#include "../support/service.h"
#include "../support/small_vla.h"

using namespace ttvla;
using namespace std::chrono_literals;

namespace {

constexpr int kW = 64, kH = 48;

class InferenceServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    domain_ = ttvla::testing::isolate_dds("inference-test");
    partition_ = std::getenv("TTVLA_PARTITION");
    dir_ = std::filesystem::temp_directory_path() / ("ttvla_inference_test_" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
    model_ = ttvla::testing::small_vla(3);
    weights_ = (dir_ / "model.safetensors").string();
    model_.save(weights_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  // A trained-looking adapter of version `version` for episode `episode` (B non-zero).
  msg::LoraDelta adapter(uint32_t version, uint64_t episode, float b_value = 0.3f) {
    policy::CompactVla m = model_;
    Rng rng(version);
    policy::LoraTargets targets;
    targets.config.rank = 4;
    m.attach_lora(targets, rng);
    for (const auto& name : m.lora_layers()) m.layer(name)->B.setConstant(b_value);
    msg::LoraDelta d = ttvla::dds::make_sample<msg::LoraDelta>();
    bridge::fill_lora_delta(m.export_adapter(), version, episode, version * 8 - 1, d);
    return d;
  }

  int domain_ = 0;
  std::string partition_;
  std::filesystem::path dir_;
  policy::CompactVla model_;
  std::string weights_;
};

msg::Observation observation(uint64_t episode, uint32_t step, int w = kW, int h = kH) {
  return ttvla::testing::observation(episode, step, w, h);
}

msg::EpisodeCommand start(uint64_t episode, uint64_t seed) {
  return ttvla::testing::start_command(episode, "training", seed, 160);
}

// Takes actions until the one answering (episode, step) arrives (answers to repeats included).
bool take_answer(ttvla::dds::Reader<msg::Action>& actions, uint64_t episode, uint32_t step, msg::Action& out,
                 std::chrono::milliseconds timeout = 10s) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline)
    if (actions.take(out, 100ms) && out.episode_id() == episode && out.step() == step) return true;
  return false;
}

// Sends `obs` until its answer comes: right after discovery the service's action writer may not
// have matched this reader yet (matching is per side), and an action written then is lost.
bool ask(ttvla::dds::Writer<msg::Observation>& observations, ttvla::dds::Reader<msg::Action>& actions,
         const msg::Observation& obs, msg::Action& out) {
  for (int attempt = 0; attempt < 40; ++attempt) {
    if (!observations.write(obs)) return false;
    if (take_answer(actions, obs.episode_id(), obs.step(), out, 500ms)) return true;
  }
  return false;
}

}  // namespace

TEST_F(InferenceServiceTest, ServesRejectsAndAppliesAdaptersThroughDds) {
  const std::string log = (dir_ / "inference.log").string();
  ttvla::testing::Service service("ttvla-inference",
                           {"--weights", weights_, "--lora-rank", "4", "--frame-size", "64x48", "--adapter-wait-ms", "1500"},
                           log);
  ttvla::dds::Participant participant({.name = "test-driver"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Writer<msg::Observation> observations(participant);
  ttvla::dds::Reader<msg::Action> actions(participant);
  ttvla::dds::Writer<msg::LoraDelta> deltas(participant);
  ttvla::testing::RawWriter<msg::Observation, msg::ObservationPubSubType> raw_obs(domain_, partition_, ttvla::dds::topic::kObservation,
                                                                          ttvla::dds::profile::kObservationLockstep);
  ttvla::testing::RawWriter<msg::LoraDelta, msg::LoraDeltaPubSubType> raw_delta(domain_, partition_, ttvla::dds::topic::kLoraDelta,
                                                                        ttvla::dds::profile::kLoraDelta);
  ASSERT_TRUE(observations.wait_for_matched(1, 30s));
  ASSERT_TRUE(commands.wait_for_matched(1, 30s));
  ASSERT_TRUE(deltas.wait_for_matched(1, 30s));
  ASSERT_TRUE(actions.wait_for_matched(1, 30s));
  ASSERT_TRUE(raw_obs.wait_for_matched(30s));
  ASSERT_TRUE(raw_delta.wait_for_matched(30s));

  // The service counts learners (writers of adapters) when an episode starts, and one that
  // joins mid-episode stops its adapter waits for that episode. Under load its reader may match
  // our second writer late, so probe episodes run until it has counted both.
  msg::Action a;
  for (uint64_t probe = 1000; service.log().find("(a writer of ttvla/lora_delta; 2 now)") == std::string::npos; ++probe) {
    ASSERT_LT(probe, 1100u) << service.log();
    ASSERT_TRUE(commands.write(start(probe, 5)));
    ASSERT_TRUE(ask(observations, actions, observation(probe, 0), a));
  }
  ASSERT_TRUE(commands.write(start(1, 5)));
  ASSERT_TRUE(ask(observations, actions, observation(1, 0), a));
  EXPECT_EQ(a.adapter_version(), 0u);
  EXPECT_LT(a.logp(), 0.0f);
  for (int d = 0; d < 7; ++d) EXPECT_TRUE(std::isfinite(a.control()[d]));
  const msg::Action base_step0 = a;

  // Bad observations: a frame of another size, NaN proprioception (a foreign writer), then a good one.
  ASSERT_TRUE(observations.write(observation(1, 1, 32, 24)));
  EXPECT_TRUE(service.wait_for_log("frame is 32x24, expected 64x48", 10s)) << service.log();
  msg::Observation nan_obs = observation(1, 1);
  nan_obs.proprio()[2] = std::numeric_limits<float>::quiet_NaN();
  ASSERT_TRUE(raw_obs.write(nan_obs));
  EXPECT_TRUE(service.wait_for_log("rejected a sample (non_finite)", 10s)) << service.log();
  ASSERT_TRUE(observations.write(observation(1, 1)));
  ASSERT_TRUE(take_answer(actions, 1, 1, a));

  // A valid adapter is applied (answers to a repeated observation show its version).
  ASSERT_TRUE(deltas.write(adapter(1, 1)));
  for (int i = 0; i < 50 && a.adapter_version() != 1; ++i) {
    ASSERT_TRUE(observations.write(observation(1, 2)));
    ASSERT_TRUE(take_answer(actions, 1, 2, a));
  }
  ASSERT_EQ(a.adapter_version(), 1u);

  // Bad adapters: another base model, wrong shapes, NaN, an old version, another episode.
  msg::LoraDelta other_base = adapter(2, 1);
  other_base.base_model_id("fnv1a64:0123456789abcdef");
  ttvla::dds::seal(other_base);
  ASSERT_TRUE(deltas.write(other_base));
  EXPECT_TRUE(service.wait_for_log("adapter: rejected a sample (base_model_id)", 10s)) << service.log();
  msg::LoraDelta wrong_shape = adapter(2, 1);
  wrong_shape.tensors()[0].cols(wrong_shape.tensors()[0].cols() - 1);
  wrong_shape.tensors()[0].A().resize(size_t{wrong_shape.tensors()[0].rank()} * wrong_shape.tensors()[0].cols());
  ttvla::dds::seal(wrong_shape);
  ASSERT_TRUE(deltas.write(wrong_shape));
  EXPECT_TRUE(service.wait_for_log("adapter: rejected a sample (adapter_layout)", 10s)) << service.log();
  msg::LoraDelta nan_delta = adapter(2, 1);
  nan_delta.tensors()[1].B()[0] = std::numeric_limits<float>::quiet_NaN();
  ttvla::dds::seal(nan_delta);
  ASSERT_TRUE(raw_delta.write(nan_delta));
  EXPECT_TRUE(service.wait_for_log("Reader<ttvla/lora_delta>: rejected a sample (non_finite)", 10s)) << service.log();
  ASSERT_TRUE(deltas.write(adapter(1, 1, 0.9f)));
  EXPECT_TRUE(service.wait_for_log("adapter: rejected a sample (stale_version)", 10s)) << service.log();
  ASSERT_TRUE(deltas.write(adapter(2, 77)));
  EXPECT_TRUE(service.wait_for_log("adapter: rejected a sample (other_episode)", 10s)) << service.log();
  ASSERT_TRUE(observations.write(observation(1, 3)));
  ASSERT_TRUE(take_answer(actions, 1, 3, a));
  EXPECT_EQ(a.adapter_version(), 1u) << "a rejected adapter replaced the current one";

  // Lockstep: step 16 needs adapter 2; the service holds the action until it arrives.
  ASSERT_TRUE(observations.write(observation(1, 16)));
  EXPECT_FALSE(take_answer(actions, 1, 16, a, 300ms)) << "acted before the due adapter arrived";
  ASSERT_TRUE(deltas.write(adapter(2, 1)));
  ASSERT_TRUE(take_answer(actions, 1, 16, a));
  EXPECT_EQ(a.adapter_version(), 2u);
  // Step 24 needs adapter 3, which never comes: after the bounded wait it acts with adapter 2.
  ASSERT_TRUE(observations.write(observation(1, 24)));
  ASSERT_TRUE(take_answer(actions, 1, 24, a));
  EXPECT_EQ(a.adapter_version(), 2u);
  EXPECT_TRUE(service.wait_for_log("adapter version 3 is due", 10s)) << service.log();

  // A new episode starts from the base adapter; the same seed gives the same action.
  ASSERT_TRUE(commands.write(start(2, 5)));
  ASSERT_TRUE(observations.write(observation(2, 0)));
  ASSERT_TRUE(take_answer(actions, 2, 0, a));
  EXPECT_EQ(a.adapter_version(), 0u);
  for (int d = 0; d < 7; ++d) EXPECT_EQ(a.tokens()[d], base_step0.tokens()[d]) << "dimension " << d;
}
