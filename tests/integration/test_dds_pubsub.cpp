// ttvla_dds end to end inside one process (two participants, as two services would be): exact
// round trips of every topic type, reject accounting for invalid samples sent by a foreign
// writer, TRANSIENT_LOCAL late joiners, callback mode, partitions, timeouts and the answer writer.
#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <thread>

#include "ttvla/common/rng.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/shm.h"
#include "../support/domain.h"
#include "../support/raw_writer.h"

using namespace ttvla;
using namespace ttvla::dds;
using namespace std::chrono_literals;

namespace {

// A domain per test process (ctest runs them in parallel) and a partition per test.
class DdsPubSub : public ::testing::Test {
 protected:
  void SetUp() override {
    clean_shared_memory();
    domain_ = static_cast<uint32_t>(ttvla::testing::test_domain());
    partition_ = std::string("it-") + std::to_string(::getpid()) + "-" +
                 ::testing::UnitTest::GetInstance()->current_test_info()->name();
  }
  ParticipantOptions options(const std::string& name, const std::string& partition = {}) const {
    ParticipantOptions o;
    o.name = name;
    o.domain_id = domain_;
    o.partition = partition.empty() ? partition_ : partition;
    return o;
  }
  uint32_t domain_ = 0;
  std::string partition_;
};

void fill_frame(msg::Observation& o, uint64_t seed) {
  Rng rng(seed);
  o.episode_id(7);
  o.step(42);
  o.stamp_ns(123456789);
  o.instruction("put the eggplant in the basket");
  o.width(msg::MAX_IMAGE_WIDTH);
  o.height(msg::MAX_IMAGE_HEIGHT);
  o.pixels().resize(msg::MAX_PIXEL_BYTES);
  for (size_t i = 0; i < o.pixels().size(); i += 4) {
    const uint32_t v = rng.next_u32();
    for (size_t k = 0; k < 4 && i + k < o.pixels().size(); ++k) o.pixels()[i + k] = static_cast<uint8_t>(v >> (8 * k));
  }
  o.proprio() = {0.1f, -0.2f, 0.3f, 1.0f, 0.0f, 0.0f, 0.0f, 0.04f};
}

msg::LoraDelta make_delta(uint32_t version, size_t rows = 64, size_t cols = 48, size_t rank = 8) {
  auto d = make_sample<msg::LoraDelta>();
  d.base_model_id("base-abc");
  d.version(version);
  d.after_step(version * 8);
  msg::LoraTensor t;
  t.name("blocks.0.mlp.up");
  t.rows(static_cast<uint32_t>(rows));
  t.cols(static_cast<uint32_t>(cols));
  t.rank(static_cast<uint32_t>(rank));
  t.alpha(16.0f);
  t.A().resize(rank * cols);
  t.B().resize(rows * rank);
  for (size_t i = 0; i < t.A().size(); ++i) t.A()[i] = 0.001f * static_cast<float>(i % 97) * version;
  for (size_t i = 0; i < t.B().size(); ++i) t.B()[i] = -0.002f * static_cast<float>(i % 89);
  d.tensors().push_back(t);
  seal(d);
  return d;
}

using RawObservationWriter = ttvla::testing::RawWriter<msg::Observation, msg::ObservationPubSubType>;

}  // namespace

TEST_F(DdsPubSub, ObservationRoundTripIsByteExact) {
  Participant sim(options("sim"));
  Participant inference(options("inference"));
  Writer<msg::Observation> writer(sim);
  Reader<msg::Observation> reader(inference);
  ASSERT_TRUE(writer.wait_for_matched(1, 5s));
  ASSERT_TRUE(reader.wait_for_matched(1, 5s));
  EXPECT_EQ(writer.topic(), topic::kObservation);

  msg::Observation& sent = writer.sample();
  fill_frame(sent, 1);
  ASSERT_TRUE(writer.write(sent));
  msg::Observation got;
  SampleMeta meta;
  ASSERT_TRUE(reader.take(got, 5s, &meta));
  EXPECT_EQ(got.schema_version(), msg::CURRENT_SCHEMA_VERSION);
  EXPECT_EQ(got.episode_id(), 7u);
  EXPECT_EQ(got.step(), 42u);
  EXPECT_EQ(got.stamp_ns(), 123456789u);
  EXPECT_STREQ(got.instruction().c_str(), "put the eggplant in the basket");
  EXPECT_EQ(got.width(), msg::MAX_IMAGE_WIDTH);
  EXPECT_EQ(got.height(), msg::MAX_IMAGE_HEIGHT);
  EXPECT_EQ(got.proprio(), sent.proprio());
  ASSERT_EQ(got.pixels().size(), sent.pixels().size());
  EXPECT_TRUE(got.pixels() == sent.pixels());
  EXPECT_GT(meta.source_timestamp_ns, 0);
  EXPECT_GE(meta.reception_timestamp_ns, meta.source_timestamp_ns);
  EXPECT_EQ(reader.received(), 1u);
  EXPECT_EQ(reader.reject_count(), 0u);
  EXPECT_FALSE(reader.try_take(got));  // nothing else queued
}

TEST_F(DdsPubSub, ReusedSampleKeepsItsBufferAcrossWrites) {
  Participant sim(options("sim"));
  Participant learner(options("learner"));
  Writer<msg::Observation> writer(sim);
  Reader<msg::Observation> reader(learner);
  ASSERT_TRUE(writer.wait_for_matched(1, 5s));
  msg::Observation& frame = writer.sample();
  EXPECT_GE(frame.pixels().capacity(), msg::MAX_PIXEL_BYTES);
  const uint8_t* storage = nullptr;
  msg::Observation got;
  for (uint32_t i = 0; i < 5; ++i) {
    fill_frame(frame, 100 + i);
    frame.step(i);
    if (i == 0) storage = frame.pixels().data();
    EXPECT_EQ(frame.pixels().data(), storage);  // no reallocation per frame
    ASSERT_TRUE(writer.write(frame));
    ASSERT_TRUE(reader.take(got, 5s));
    EXPECT_EQ(got.step(), i);
    EXPECT_TRUE(got.pixels() == frame.pixels());
  }
  EXPECT_EQ(writer.written(), 5u);
}

TEST_F(DdsPubSub, EveryContractTypeArrivesIntact) {
  Participant a(options("a"));
  Participant b(options("b"));
  Writer<msg::Action> actions(a);
  Writer<msg::Progress> progress(a);
  Writer<msg::SimState> states(a);
  Writer<msg::EpisodeStatus> statuses(a);
  Reader<msg::Action> actions_in(b);
  Reader<msg::Progress> progress_in(b);
  Reader<msg::SimState> states_in(b);
  Reader<msg::EpisodeStatus> statuses_in(b);
  ASSERT_TRUE(actions.wait_for_matched(1, 5s));
  ASSERT_TRUE(progress.wait_for_matched(1, 5s));
  ASSERT_TRUE(states.wait_for_matched(1, 5s));
  ASSERT_TRUE(statuses.wait_for_matched(1, 5s));

  auto act = make_sample<msg::Action>();  // a plain type: written through a loan
  act.episode_id(3);
  act.step(9);
  act.tokens() = {1, 2, 3, 4, 5, 6, 255};
  act.control() = {0.01f, -0.02f, 0.03f, 0.1f, -0.1f, 0.2f, -1.0f};
  act.logp(-7.5f);
  act.adapter_version(4);
  act.latency_us(1500);
  ASSERT_TRUE(actions.write(act));
  msg::Action act_in;
  ASSERT_TRUE(actions_in.take(act_in, 5s));
  EXPECT_TRUE(act_in == act);

  auto p = make_sample<msg::Progress>();
  p.episode_id(3);
  p.step(9);
  p.estimate(0.625f);
  p.estimator("oracle");
  ASSERT_TRUE(progress.write(p));
  msg::Progress p_in;
  ASSERT_TRUE(progress_in.take(p_in, 5s));
  EXPECT_TRUE(p_in == p);

  auto s = make_sample<msg::SimState>();
  s.ee_pose().orientation().w(1.0);
  s.ee_target_pose().orientation().w(1.0);
  s.ee_pose().position().z(0.25);
  s.gripper_opening_m(0.08);
  s.object_grasped(true);
  msg::BodyState body;
  body.id("carrot");
  body.pose().orientation().w(1.0);
  body.is_target(true);
  s.objects().push_back(body);
  body.id("plate");
  s.receptacles().push_back(body);
  ASSERT_TRUE(states.write(s));
  msg::SimState s_in;
  ASSERT_TRUE(states_in.take(s_in, 5s));
  EXPECT_TRUE(s_in == s);

  auto st = make_sample<msg::EpisodeStatus>();
  st.episode_id(3);
  st.suite("vision");
  st.task("texture_w");
  st.state(msg::FINISHED);
  st.success(true);
  st.reason("success");
  ASSERT_TRUE(statuses.write(st));
  msg::EpisodeStatus st_in;
  ASSERT_TRUE(statuses_in.take(st_in, 5s));
  EXPECT_TRUE(st_in == st);
}

TEST_F(DdsPubSub, InvalidSamplesAreCountedByReasonAndNeverDelivered) {
  Participant inference(options("inference"));
  Reader<msg::Observation> reader(inference);
  RawObservationWriter foreign(domain_, partition_, topic::kObservation, profile::kObservationLockstep);
  ASSERT_TRUE(reader.wait_for_matched(1, 5s));
  ASSERT_TRUE(foreign.wait_for_matched(5s));

  msg::Observation bad_pixels = make_sample<msg::Observation>();
  bad_pixels.width(4);
  bad_pixels.height(4);
  bad_pixels.pixels().assign(10, 1);
  msg::Observation old_schema = bad_pixels;
  old_schema.schema_version(0);
  old_schema.pixels().assign(4 * 4 * 3, 1);
  msg::Observation nan_proprio = old_schema;
  nan_proprio.schema_version(msg::CURRENT_SCHEMA_VERSION);
  nan_proprio.proprio()[0] = std::numeric_limits<float>::quiet_NaN();
  msg::Observation good = nan_proprio;
  good.proprio()[0] = 0.5f;
  good.step(99);
  ASSERT_TRUE(foreign.write(bad_pixels));
  ASSERT_TRUE(foreign.write(old_schema));
  ASSERT_TRUE(foreign.write(nan_proprio));
  ASSERT_TRUE(foreign.write(good));

  msg::Observation got;
  ASSERT_TRUE(reader.take(got, 5s));
  EXPECT_EQ(got.step(), 99u);  // the only valid one
  EXPECT_FALSE(reader.take(got, 100ms));
  EXPECT_EQ(reader.reject_count(), 3u);
  const auto by_reason = reader.rejects_by_reason();
  EXPECT_EQ(by_reason.at(reason::kPixelCount), 1u);
  EXPECT_EQ(by_reason.at(reason::kSchemaVersion), 1u);
  EXPECT_EQ(by_reason.at(reason::kNonFinite), 1u);
  EXPECT_EQ(reader.received(), 1u);
}

TEST_F(DdsPubSub, WriterRefusesInvalidSamples) {
  Participant sim(options("sim"));
  Writer<msg::Observation> writer(sim);
  msg::Observation unset;  // schema_version 0
  EXPECT_FALSE(writer.write(unset));
  msg::Observation& frame = writer.sample();
  frame.width(2);
  frame.height(2);
  frame.pixels().assign(5, 0);
  EXPECT_FALSE(writer.write(frame));
  EXPECT_EQ(writer.reject_count(), 2u);
  EXPECT_EQ(writer.rejects_by_reason().at(reason::kPixelCount), 1u);
  EXPECT_EQ(writer.written(), 0u);
}

TEST_F(DdsPubSub, LateJoinerGetsTheNewestLoraDelta) {
  Participant learner(options("learner"));
  Writer<msg::LoraDelta> deltas(learner);
  EXPECT_FALSE(deltas.data_sharing());  // unbounded type: the transports carry it
  ASSERT_TRUE(deltas.write(make_delta(1)));
  const msg::LoraDelta newest = make_delta(2, 512, 384, 16);  // ~100 k floats, fragmented
  ASSERT_TRUE(deltas.write(newest));

  // The inference service starts after both were published.
  Participant inference(options("inference"));
  Reader<msg::LoraDelta> reader(inference);
  msg::LoraDelta got;
  ASSERT_TRUE(reader.take(got, 5s));
  EXPECT_EQ(got.version(), 2u);  // KEEP_LAST 1: only the newest adapter
  EXPECT_TRUE(got == newest);
  EXPECT_FALSE(reader.take(got, 200ms));
}

TEST_F(DdsPubSub, LateJoinerGetsTheCurrentEpisodeCommand) {
  Participant eval(options("eval"));
  Writer<msg::EpisodeCommand> commands(eval);
  for (uint64_t id : {1, 2}) {
    auto c = make_sample<msg::EpisodeCommand>();
    c.episode_id(id);
    c.suite("training");
    c.task("training");
    c.seed(1000 + id);
    c.mode(msg::LOCKSTEP);
    c.horizon_steps(160);
    c.kind(msg::START);
    ASSERT_TRUE(commands.write(c));
  }
  Participant sim(options("sim"));
  Reader<msg::EpisodeCommand> reader(sim);
  msg::EpisodeCommand got;
  ASSERT_TRUE(reader.take(got, 5s));
  EXPECT_EQ(got.episode_id(), 2u);
  EXPECT_EQ(got.seed(), 1002u);
}

TEST_F(DdsPubSub, CallbackModeDeliversEveryValidSample) {
  Participant a(options("a"));
  Participant b(options("b"));
  std::mutex mutex;
  std::condition_variable cv;
  std::vector<uint32_t> steps;
  Reader<msg::Action> reader(b, [&](const msg::Action& action) {
    std::lock_guard<std::mutex> lock(mutex);
    steps.push_back(action.step());
    cv.notify_all();
  });
  Writer<msg::Action> writer(a);
  ASSERT_TRUE(writer.wait_for_matched(1, 5s));
  for (uint32_t i = 0; i < 20; ++i) {
    auto act = make_sample<msg::Action>();
    act.step(i);
    act.logp(-1.0f);
    ASSERT_TRUE(writer.write(act));
  }
  std::unique_lock<std::mutex> lock(mutex);
  ASSERT_TRUE(cv.wait_for(lock, 5s, [&] { return steps.size() == 20; })) << steps.size() << " of 20";
  for (uint32_t i = 0; i < 20; ++i) EXPECT_EQ(steps[i], i);
  msg::Action unused;
  EXPECT_THROW(reader.try_take(unused), std::logic_error);
}

TEST_F(DdsPubSub, CallbackExceptionsDoNotStopDelivery) {
  Participant a(options("a"));
  Participant b(options("b"));
  std::atomic<int> calls{0};
  Reader<msg::Progress> reader(b, [&](const msg::Progress&) {
    if (++calls == 1) throw std::runtime_error("estimator exploded");
  });
  Writer<msg::Progress> writer(a);
  ASSERT_TRUE(writer.wait_for_matched(1, 5s));
  auto p = make_sample<msg::Progress>();
  p.estimator("learned");
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(writer.write(p));
  const auto deadline = std::chrono::steady_clock::now() + 5s;
  while (calls < 3 && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(5ms);
  EXPECT_EQ(calls.load(), 3);
}

TEST_F(DdsPubSub, PartitionsIsolateRuns) {
  Participant worker1(options("worker1", partition_ + "-w1"));
  Participant worker2(options("worker2", partition_ + "-w2"));
  Writer<msg::Action> writer(worker1);
  Reader<msg::Action> reader(worker2);
  EXPECT_FALSE(reader.wait_for_matched(1, 500ms));
  EXPECT_EQ(writer.matched(), 0u);
}

TEST_F(DdsPubSub, TakeAndMatchTimeOut) {
  Participant alone(options("alone"));
  Reader<msg::Observation> reader(alone);
  Writer<msg::Progress> writer(alone);
  msg::Observation o;
  const auto start = std::chrono::steady_clock::now();
  EXPECT_FALSE(reader.take(o, 150ms));
  const auto waited = std::chrono::steady_clock::now() - start;
  EXPECT_GE(waited, 140ms);
  EXPECT_LT(waited, 1s);
  EXPECT_FALSE(writer.wait_for_matched(1, 100ms));
}

TEST_F(DdsPubSub, EndpointsMayOutliveTheirParticipantObject) {
  auto participant = std::make_unique<Participant>(options("short-lived"));
  auto writer = std::make_unique<Writer<msg::Action>>(*participant);
  auto reader = std::make_unique<Reader<msg::Action>>(*participant);
  participant.reset();  // the DDS participant stays until the last endpoint goes
  ASSERT_TRUE(writer->wait_for_matched(1, 5s));
  auto act = make_sample<msg::Action>();
  ASSERT_TRUE(writer->write(act));
  msg::Action got;
  EXPECT_TRUE(reader->take(got, 5s));
  writer.reset();
  reader.reset();
}

TEST_F(DdsPubSub, TopicNameClashWithAnotherTypeIsAnError) {
  Participant p(options("p"));
  Writer<msg::Action> actions(p);
  EndpointOptions clash;
  clash.topic = topic::kAction;
  clash.profile = profile::kProgress;
  EXPECT_THROW(Writer<msg::Progress>(p, clash), DdsError);
  EndpointOptions missing;
  missing.profile = "no_such_profile";
  EXPECT_THROW(Reader<msg::Action>(p, missing), DdsError);
}

// A policy's answer writer appears only once its reader of requests has matched a requester's
// writer, so the requester, seeing that writer, knows a request it writes now is received.
TEST_F(DdsPubSub, AnswerWriterOpensOnlyOnceItsRequestsHaveMatched) {
  Participant policy(options("policy"));
  Reader<msg::Observation> requests(policy);
  AnswerWriter<msg::Action> answers(policy);
  answers.open_once_matched(requests);
  EXPECT_FALSE(answers.is_open());  // nobody publishes requests yet

  Participant sim(options("sim"));
  Reader<msg::Action> answers_seen(sim);
  EXPECT_FALSE(answers_seen.wait_for_matched(1, 300ms));  // no writer of answers exists
  Writer<msg::Observation> frames(sim);
  ASSERT_TRUE(requests.wait_for_matched(1, 10s));
  answers.open_once_matched(requests);
  ASSERT_TRUE(answers.is_open());
  ASSERT_TRUE(answers_seen.wait_for_matched(1, 10s));  // what the sim waits for
  ASSERT_TRUE(frames.wait_for_matched(1, 10s));

  msg::Observation& frame = frames.sample();
  fill_frame(frame, 1);
  ASSERT_TRUE(frames.write(frame));
  msg::Observation got;
  SampleMeta meta;
  ASSERT_TRUE(requests.take(got, 5s, &meta));
  EXPECT_EQ(meta.writer_participant, sim.guid_prefix());
  auto action = make_sample<msg::Action>();
  action.episode_id(got.episode_id());
  ASSERT_TRUE(answers.ready(meta.writer_participant, 5s).write(action));
  msg::Action answer;
  ASSERT_TRUE(answers_seen.take(answer, 5s));
  EXPECT_EQ(answer.episode_id(), 7u);
}

// Each endpoint names the participants it has matched (its own half of each match), and forgets
// one whose endpoint went away: what the sim's join rule and AnswerWriter::ready rest on.
TEST_F(DdsPubSub, MatchedParticipantsNameThePeersOnEachSideAndForgetThoseThatLeft) {
  Participant sim(options("sim"));
  Writer<msg::Observation> frames(sim);
  Reader<msg::Action> actions(sim);
  EXPECT_TRUE(frames.matched_participants().empty());
  Participant policy(options("policy"));
  {
    Reader<msg::Observation> requests(policy);
    Writer<msg::Action> answers(policy);
    ASSERT_TRUE(frames.wait_for_match_with(policy.guid_prefix(), 10s));
    ASSERT_TRUE(actions.wait_for_matched(1, 10s));
    ASSERT_TRUE(requests.wait_for_matched(1, 10s));
    EXPECT_EQ(frames.matched_participants(), std::vector<GuidPrefix>{policy.guid_prefix()});
    EXPECT_EQ(actions.matched_participants(), std::vector<GuidPrefix>{policy.guid_prefix()});
    EXPECT_EQ(requests.matched_participants(), std::vector<GuidPrefix>{sim.guid_prefix()});
    EXPECT_FALSE(frames.wait_for_match_with(sim.guid_prefix(), 100ms));  // not a reader of its own frames
  }
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while ((!frames.matched_participants().empty() || !actions.matched_participants().empty()) &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(10ms);
  EXPECT_TRUE(frames.matched_participants().empty());
  EXPECT_TRUE(actions.matched_participants().empty());
}
