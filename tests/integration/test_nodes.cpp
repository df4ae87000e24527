// The services' nodes in one process, a participant each, as the services would run them: the
// lockstep answer, adapter acceptance (another base model, another episode, a stale version),
// the wait for the adapter due at step K, transport rejects counted by reason, the sim's join
// timeout, and a whole TT-VLA episode through sim, inference, oracle reward and learner.
#include <gtest/gtest.h>

#include <unistd.h>

#include <chrono>
#include <functional>
#include <thread>

#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/shm.h"
#include "ttvla/inference/node.h"
#include "ttvla/learner_node/node.h"
#include "ttvla/reward/node.h"
#include "ttvla/sim/catalog.h"
#include "ttvla/sim/task_suite.h"
#include "ttvla/sim_node/node.h"
#include "../support/domain.h"
#include "../support/messages.h"
#include "../support/raw_writer.h"
#include "../support/small_vla.h"

using namespace ttvla;
using namespace std::chrono_literals;

namespace {

// A node's run() on a thread of its own, stopped and joined when this goes out of scope.
template <typename Node>
class Running {
 public:
  explicit Running(Node& node) : node_(node), thread_([this] { node_.run(); }) {}
  ~Running() {
    node_.stop();
    thread_.join();
  }

 private:
  Node& node_;
  std::thread thread_;
};

// Polls `done` until it holds or `timeout` passes (the nodes' counters have no wake-up).
bool eventually(const std::function<bool()>& done, std::chrono::milliseconds timeout = 20s) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(10ms);
  }
  return true;
}

class Nodes : public ::testing::Test {
 protected:
  void SetUp() override {
    ttvla::dds::clean_shared_memory();
    domain_ = static_cast<uint32_t>(ttvla::testing::test_domain());
    partition_ = "nodes-" + std::to_string(::getpid()) + "-" +
                 ::testing::UnitTest::GetInstance()->current_test_info()->name();
  }
  ttvla::dds::ParticipantOptions options(const std::string& name) const {
    return {.name = name, .domain_id = domain_, .partition = partition_};
  }
  uint32_t domain_ = 0;
  std::string partition_;
};

// Sends `obs` until its answer comes: matching is per side, so right after discovery the node's
// action writer may not have matched this reader yet, and an answer written then is lost.
bool ask(ttvla::dds::Writer<msg::Observation>& observations, ttvla::dds::Reader<msg::Action>& actions, const msg::Observation& obs,
         msg::Action& out) {
  for (int attempt = 0; attempt < 50; ++attempt) {
    if (!observations.write(obs)) return false;
    const auto deadline = std::chrono::steady_clock::now() + 200ms;
    while (std::chrono::steady_clock::now() < deadline)
      if (actions.take(out, 50ms) && out.episode_id() == obs.episode_id() && out.step() == obs.step()) return true;
  }
  return false;
}

// Writes `delta` until `arrived` holds (at most 10 s): the node's reader may not have matched
// this writer yet, and a sample it receives before that is dropped.
bool deliver(ttvla::dds::Writer<msg::LoraDelta>& deltas, const msg::LoraDelta& delta, const std::function<bool()>& arrived) {
  for (int attempt = 0; attempt < 20; ++attempt) {
    if (!deltas.write(delta)) return false;
    if (eventually(arrived, 500ms)) return true;
  }
  return false;
}

msg::LoraDelta adapter(const policy::CompactVla& model, uint32_t version, uint64_t episode) {
  policy::CompactVla m = model;
  Rng rng(version);
  policy::LoraTargets targets;
  targets.config.rank = 4;
  m.attach_lora(targets, rng);
  for (const auto& name : m.lora_layers()) m.layer(name)->B.setConstant(0.01f * version);
  msg::LoraDelta d = ttvla::dds::make_sample<msg::LoraDelta>();
  bridge::fill_lora_delta(m.export_adapter(), version, episode, version * 8 - 1, d);
  return d;
}

policy::ActorConfig small_actor_config() {
  policy::ActorConfig c;
  c.lora.config.rank = 4;
  return c;
}

TEST_F(Nodes, TheInferenceAnswersEachObservationAndWaitsForTheAdapterDueAtStepK) {
  const policy::CompactVla model = ttvla::testing::small_vla(1);
  ttvla::dds::Participant service(options("ttvla-inference"));
  nodes::InferenceNode node(service, policy::Actor(model, small_actor_config()), {.adapter_wait_ms = 10000});
  Running running(node);

  ttvla::dds::Participant test(options("test"));
  ttvla::dds::Writer<msg::EpisodeCommand> commands(test);
  ttvla::dds::Writer<msg::Observation> observations(test);
  ttvla::dds::Writer<msg::LoraDelta> deltas(test);  // a learner, to the node
  ttvla::dds::Reader<msg::Action> actions(test);
  // The node must know the learner before the episode starts (one that joins mid-episode sends
  // nothing due): an adapter it applies in episode 0 shows it does.
  ASSERT_TRUE(commands.write(ttvla::testing::start_command(0, "training", 5, 160)));
  msg::Action a;
  ASSERT_TRUE(ask(observations, actions, ttvla::testing::observation(0, 0, 16, 12), a));
  ASSERT_TRUE(deltas.wait_for_matched(1, 10s));
  ASSERT_TRUE(deliver(deltas, adapter(model, 1, 0), [&] { return node.counts().adapters_applied == 1; }));
  ASSERT_TRUE(commands.write(ttvla::testing::start_command(1, "training", 5, 160)));
  ASSERT_TRUE(ask(observations, actions, ttvla::testing::observation(1, 0, 16, 12), a));
  EXPECT_EQ(a.adapter_version(), 0u) << "an episode starts from the base adapter";
  // Step 8 is due version 1 (K = 8): the node waits for it however late it comes.
  std::thread late([&] {
    std::this_thread::sleep_for(300ms);
    EXPECT_TRUE(deltas.write(adapter(model, 1, 1)));
  });
  ASSERT_TRUE(ask(observations, actions, ttvla::testing::observation(1, 8, 16, 12), a));
  late.join();
  EXPECT_EQ(a.adapter_version(), 1u);
  EXPECT_EQ(node.counts().adapters_applied, 2u);
  EXPECT_EQ(node.counts().adapter_timeouts, 0u);
  EXPECT_GE(node.counts().actions, 2u);
}

TEST_F(Nodes, TheInferenceRefusesAdaptersOfAnotherModelAnotherEpisodeOrAStaleVersion) {
  const policy::CompactVla model = ttvla::testing::small_vla(1);
  ttvla::dds::Participant service(options("ttvla-inference"));
  nodes::InferenceNode node(service, policy::Actor(model, small_actor_config()), {.adapter_wait_ms = 0});
  Running running(node);

  ttvla::dds::Participant test(options("test"));
  ttvla::dds::Writer<msg::EpisodeCommand> commands(test);
  ttvla::dds::Writer<msg::Observation> observations(test);
  ttvla::dds::Writer<msg::LoraDelta> deltas(test);
  ttvla::dds::Reader<msg::Action> actions(test);
  ASSERT_TRUE(commands.write(ttvla::testing::start_command(1, "training", 5, 160)));
  msg::Action a;
  ASSERT_TRUE(ask(observations, actions, ttvla::testing::observation(1, 0, 16, 12), a));
  ASSERT_TRUE(deltas.wait_for_matched(1, 10s));
  ASSERT_TRUE(deliver(deltas, adapter(model, 2, 1), [&] { return node.counts().adapters_applied == 1; }));
  ASSERT_TRUE(ask(observations, actions, ttvla::testing::observation(1, 1, 16, 12), a));
  EXPECT_EQ(a.adapter_version(), 2u);

  // One at a time: the node keeps only the newest pending adapter.
  auto refused_for = [&](const char* reason) { return [&node, reason] { return node.counts().adapters_rejected.count(reason) > 0; }; };
  EXPECT_TRUE(deliver(deltas, adapter(ttvla::testing::small_vla(2), 3, 1), refused_for("base_model_id")));
  EXPECT_TRUE(deliver(deltas, adapter(model, 3, 99), refused_for("other_episode")));
  EXPECT_TRUE(deliver(deltas, adapter(model, 1, 1), refused_for("stale_version")));
  ASSERT_TRUE(ask(observations, actions, ttvla::testing::observation(1, 2, 16, 12), a));
  const auto rejected = node.counts().adapters_rejected;
  EXPECT_EQ(rejected.size(), 3u);
  EXPECT_EQ(node.counts().adapters_applied, 1u);
  EXPECT_EQ(a.adapter_version(), 2u) << "a refused adapter replaced the current one";
}

TEST_F(Nodes, AnInvalidFrameIsCountedByReasonAndTheNextOneIsAnswered) {
  const policy::CompactVla model = ttvla::testing::small_vla(1);
  ttvla::dds::Participant service(options("ttvla-inference"));
  nodes::InferenceNode node(service, policy::Actor(model, small_actor_config()), {});
  Running running(node);

  ttvla::testing::RawWriter<msg::Observation, msg::ObservationPubSubType> raw(
      domain_, partition_, ttvla::dds::TopicTraits<msg::Observation>::kTopic, ttvla::dds::TopicTraits<msg::Observation>::kProfile);
  ASSERT_TRUE(raw.wait_for_matched(10s));
  msg::Observation bad = ttvla::testing::observation(1, 0, 16, 12);
  bad.pixels().resize(10);  // not width x height x 3
  ASSERT_TRUE(raw.write(bad));
  ASSERT_TRUE(eventually([&] { return !node.counts().observations_rejected.empty(); }));
  for (const auto& [reason, n] : node.counts().observations_rejected)
    EXPECT_EQ(reason.rfind("transport:", 0), 0u) << reason << " " << n;

  ttvla::dds::Participant test(options("test"));
  ttvla::dds::Writer<msg::Observation> observations(test);
  ttvla::dds::Reader<msg::Action> actions(test);
  msg::Action a;
  EXPECT_TRUE(ask(observations, actions, ttvla::testing::observation(2, 0, 16, 12), a));
  // Counted once write() returns: the answer can be here first (delivery within the process is
  // synchronous), as seen under ThreadSanitizer's slowdown.
  EXPECT_TRUE(eventually([&] { return node.counts().actions >= 1u; })) << node.counts().actions;
}

TEST_F(Nodes, TheSimEndsAnEpisodeWhosePolicyNeverJoinsWithTheReason) {
  const sim::Catalog catalog = sim::load_catalog(sim::default_catalog_path());
  const sim::TaskSuite suite = sim::TaskSuite::load(sim::TaskSuite::default_path());
  ttvla::dds::Participant service(options("ttvla-sim"));
  nodes::SimNode node(service, catalog, suite, {.join_timeout_s = 0.5});
  Running running(node);

  ttvla::dds::Participant test(options("test"));
  ttvla::dds::Writer<msg::EpisodeCommand> commands(test);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(test);
  ASSERT_TRUE(statuses.wait_for_matched(1, 10s));
  ASSERT_TRUE(commands.write(ttvla::testing::start_command(3, "training", 1, 8)));
  msg::EpisodeStatus s;
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < deadline)
    if (statuses.take(s, 100ms) && s.episode_id() == 3 && s.state() != msg::RUNNING) break;
  EXPECT_EQ(s.state(), msg::FAILED);
  EXPECT_EQ(s.reason().to_string(), "a policy did not join within 0.5 s");
  EXPECT_EQ(node.counts().episodes, 1u);
}

// sim + inference (the shipped policy) + oracle reward + learner, each on its own participant.
TEST_F(Nodes, AWholeTtvlaEpisodeRunsThroughTheFourNodes) {
  const sim::Catalog catalog = sim::load_catalog(sim::default_catalog_path());
  const sim::TaskSuite suite = sim::TaskSuite::load(sim::TaskSuite::default_path());
  const policy::CompactVla shipped = policy::CompactVla::load(policy::default_model_path());
  ttvla::dds::Participant sim_p(options("ttvla-sim")), inference_p(options("ttvla-inference")),
      reward_p(options("ttvla-reward")), learner_p(options("ttvla-learner"));
  nodes::SimNode sim(sim_p, catalog, suite, {});
  nodes::InferenceNode inference(inference_p, policy::Actor(shipped, {}), {});
  nodes::RewardNode reward(reward_p);
  nodes::LearnerOptions learner_options;
  learner_options.learner.buffer.batch_size = 8;
  learner_options.learner.buffer.max_lag = 16;
  nodes::LearnerNode learner(learner_p, shipped, learner_options);
  Running a(sim);
  Running b(inference);
  Running c(reward);
  Running d(learner);

  ttvla::dds::Participant test(options("test"));
  ttvla::dds::Writer<msg::EpisodeCommand> commands(test);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(test);
  ttvla::dds::Reader<msg::Progress> progress(test);
  ASSERT_TRUE(statuses.wait_for_matched(1, 10s));
  ASSERT_TRUE(progress.wait_for_matched(1, 10s));
  auto run_episode = [&](uint64_t id, uint32_t horizon, size_t* progress_seen) {
    EXPECT_TRUE(commands.write(ttvla::testing::start_command(id, "training", id, horizon)));
    msg::EpisodeStatus s;
    msg::Progress p;
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (std::chrono::steady_clock::now() < deadline) {
      while (progress.try_take(p))
        if (p.episode_id() == id) ++*progress_seen;
      if (statuses.take(s, 20ms) && s.episode_id() == id && s.state() != msg::RUNNING) break;
    }
    // The last progress may come after the status (other topic).
    eventually([&] {
      while (progress.try_take(p))
        if (p.episode_id() == id) ++*progress_seen;
      return *progress_seen >= horizon + 1;
    }, 5s);
    return s;
  };
  // Matching is per side and per pair: a warm-up episode (as `ttvla eval` runs) until the whole
  // loop answered: every observation got its progress and the learner published its update.
  bool warm = false;
  for (uint64_t id = 1; id <= 5 && !warm; ++id) {
    const uint64_t published = learner.counts().adapters_published;
    size_t seen = 0;
    const msg::EpisodeStatus s = run_episode(id, 9, &seen);
    warm = s.state() == msg::FINISHED && seen == 10 &&
           eventually([&] { return learner.counts().adapters_published == published + 1; }, 5s);
  }
  ASSERT_TRUE(warm) << "the loop never answered whole";

  const uint64_t published = learner.counts().adapters_published, applied = inference.counts().adapters_applied;
  size_t seen = 0;
  const msg::EpisodeStatus s = run_episode(100, 16, &seen);
  EXPECT_EQ(s.state(), msg::FINISHED) << s.reason().to_string();
  EXPECT_EQ(seen, 17u) << "one progress per observation, the final one included";
  EXPECT_TRUE(eventually([&] { return learner.counts().adapters_published == published + 2; }, 10s))
      << "16 steps at K = 8 make two updates";
  EXPECT_GE(inference.counts().adapters_applied, applied + 1) << "step 8 acts with the first update";
  EXPECT_EQ(inference.counts().adapter_timeouts, 0u);
}

}  // namespace
