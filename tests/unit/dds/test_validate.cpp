// The per-type validators of the topic contract: valid samples pass, each kind of bad sample is
// rejected with the right reason key.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "ttvla/dds/topics.h"
#include "ttvla/dds/validate.h"

using namespace ttvla;
using namespace ttvla::dds;

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

msg::Observation good_observation(uint32_t w = 4, uint32_t h = 3) {
  auto o = make_sample<msg::Observation>();
  o.episode_id(1);
  o.step(2);
  o.width(w);
  o.height(h);
  o.pixels().assign(size_t{w} * h * 3, 128);
  o.instruction("put the carrot on the plate");
  o.proprio() = {0.1f, 0.0f, 0.2f, 1.0f, 0.0f, 0.0f, 0.0f, 0.04f};
  return o;
}

msg::Pose3d unit_pose() {
  msg::Pose3d p;
  p.orientation().w(1.0);
  return p;
}

msg::SimState good_state() {
  auto s = make_sample<msg::SimState>();
  s.ee_pose(unit_pose());
  s.ee_target_pose(unit_pose());
  s.gripper_opening_m(0.05);
  msg::BodyState carrot;
  carrot.id("carrot");
  carrot.pose(unit_pose());
  carrot.is_target(true);
  s.objects().push_back(carrot);
  msg::BodyState plate;
  plate.id("plate");
  plate.pose(unit_pose());
  s.receptacles().push_back(plate);
  return s;
}

msg::LoraDelta good_delta() {
  auto d = make_sample<msg::LoraDelta>();
  d.base_model_id("base-1234");
  d.version(3);
  d.episode_id(1);
  d.after_step(16);
  msg::LoraTensor t;
  t.name("blocks.0.attn.q");
  t.rows(6);
  t.cols(5);
  t.rank(2);
  t.alpha(4.0f);
  t.A().assign(2 * 5, 0.01f);
  t.B().assign(6 * 2, -0.02f);
  d.tensors().push_back(t);
  seal(d);
  return d;
}

template <typename T>
std::string reason_of(const T& sample) {
  const auto r = validate(sample);
  return r ? r->reason : "valid";
}

}  // namespace

TEST(ObservationValidator, AcceptsAWellFormedFrame) {
  EXPECT_EQ(reason_of(good_observation()), "valid");
  EXPECT_EQ(reason_of(good_observation(msg::MAX_IMAGE_WIDTH, msg::MAX_IMAGE_HEIGHT)), "valid");
}

TEST(ObservationValidator, RejectsWrongSchemaVersion) {
  auto o = good_observation();
  o.schema_version(0);
  const auto r = validate(o);
  ASSERT_TRUE(r);
  EXPECT_STREQ(r->reason, reason::kSchemaVersion);
  EXPECT_NE(r->detail.find("make_sample"), std::string::npos) << r->detail;
  o.schema_version(msg::CURRENT_SCHEMA_VERSION + 1);
  EXPECT_EQ(reason_of(o), reason::kSchemaVersion);
}

TEST(ObservationValidator, RejectsWrongPixelCount) {
  auto o = good_observation(4, 3);
  o.pixels().resize(4 * 3 * 3 - 1);
  const auto r = validate(o);
  ASSERT_TRUE(r);
  EXPECT_STREQ(r->reason, reason::kPixelCount);
  EXPECT_EQ(r->detail, "pixels.size() = 35, expected 4*3*3 = 36");
  o.pixels().resize(4 * 3 * 4);  // RGBA is not RGB
  EXPECT_EQ(reason_of(o), reason::kPixelCount);
}

TEST(ObservationValidator, RejectsZeroOrOversizedImage) {
  auto o = good_observation();
  o.width(0);
  o.pixels().clear();
  EXPECT_EQ(reason_of(o), reason::kImageSize);
  auto big = good_observation();
  big.width(msg::MAX_IMAGE_WIDTH + 1);
  big.height(1);
  big.pixels().assign((msg::MAX_IMAGE_WIDTH + 1) * 3, 0);
  EXPECT_EQ(reason_of(big), reason::kImageSize);
}

TEST(ObservationValidator, RejectsNonFiniteProprio) {
  auto o = good_observation();
  o.proprio()[3] = kNaN;
  const auto r = validate(o);
  ASSERT_TRUE(r);
  EXPECT_STREQ(r->reason, reason::kNonFinite);
  EXPECT_NE(r->detail.find("proprio[3]"), std::string::npos);
  o.proprio()[3] = std::numeric_limits<float>::infinity();
  EXPECT_EQ(reason_of(o), reason::kNonFinite);
}

TEST(ObservationValidator, RejectsInvalidUtf8AndControlCharacters) {
  auto o = good_observation();
  o.instruction("put the \xff carrot");
  EXPECT_EQ(reason_of(o), reason::kBadString);
  o.instruction("line\nbreak");
  EXPECT_EQ(reason_of(o), reason::kBadString);
  o.instruction("\xc3");  // truncated two-byte sequence
  EXPECT_EQ(reason_of(o), reason::kBadString);
  o.instruction("\xc0\xaf");  // overlong '/'
  EXPECT_EQ(reason_of(o), reason::kBadString);
  o.instruction("mets la carotte sur l'assiette, s'il te pla\xc3\xaet");
  EXPECT_EQ(reason_of(o), "valid");
}

TEST(ActionValidator, AcceptsAndRejectsByField) {
  auto a = make_sample<msg::Action>();
  a.control() = {0.01f, 0, 0, 0, 0, 0.1f, -1.0f};
  a.logp(-3.2f);
  EXPECT_EQ(reason_of(a), "valid");
  a.control()[6] = kNaN;
  EXPECT_EQ(reason_of(a), reason::kNonFinite);
  a.control()[6] = 1.0f;
  a.logp(0.5f);  // a log-probability above 0
  EXPECT_EQ(reason_of(a), reason::kOutOfRange);
  a.logp(kNaN);
  EXPECT_EQ(reason_of(a), reason::kNonFinite);
  EXPECT_EQ(reason_of(msg::Action{}), reason::kSchemaVersion);
  a.logp(-1.0f);
  a.failure("policy server ws://h:8000: no reply within 5000 ms");  // a policy's failure: printable text
  EXPECT_EQ(reason_of(a), "valid");
  a.failure("Traceback (most recent call last):\n  File ...");
  EXPECT_EQ(reason_of(a), reason::kBadString);
}

TEST(ProgressValidator, RejectsOutOfRangeAndMissingEstimator) {
  auto p = make_sample<msg::Progress>();
  p.estimate(0.4f);
  p.estimator("learned");
  EXPECT_EQ(reason_of(p), "valid");
  p.estimate(1.2f);
  EXPECT_EQ(reason_of(p), reason::kOutOfRange);
  p.estimate(-0.01f);
  EXPECT_EQ(reason_of(p), reason::kOutOfRange);
  p.estimate(kNaN);
  EXPECT_EQ(reason_of(p), reason::kNonFinite);
  p.estimate(1.0f);
  p.estimator("");
  EXPECT_EQ(reason_of(p), reason::kMissingField);
}

TEST(LoraDeltaValidator, AcceptsASealedAdapter) {
  EXPECT_EQ(reason_of(good_delta()), "valid");
  auto reset = make_sample<msg::LoraDelta>();  // version 0, no tensors: the pretrained policy
  reset.base_model_id("base-1234");
  seal(reset);
  EXPECT_EQ(reason_of(reset), "valid");
}

TEST(LoraDeltaValidator, RejectsChecksumMismatch) {
  auto d = good_delta();
  d.tensors()[0].A()[3] = 0.5f;  // changed after sealing
  const auto r = validate(d);
  ASSERT_TRUE(r);
  EXPECT_STREQ(r->reason, reason::kChecksum);
  EXPECT_NE(r->detail.find("seal()"), std::string::npos);
  auto unsealed = good_delta();
  unsealed.checksum(0);
  EXPECT_EQ(reason_of(unsealed), reason::kChecksum);
}

TEST(LoraDeltaValidator, RejectsTensorShapesThatDoNotMatchRank) {
  auto d = good_delta();
  d.tensors()[0].A().pop_back();
  seal(d);
  EXPECT_EQ(reason_of(d), reason::kTensorShape);
  auto b = good_delta();
  b.tensors()[0].B().push_back(0.0f);
  seal(b);
  EXPECT_EQ(reason_of(b), reason::kTensorShape);
  auto rank0 = good_delta();
  rank0.tensors()[0].rank(0);
  rank0.tensors()[0].A().clear();
  rank0.tensors()[0].B().clear();
  seal(rank0);
  EXPECT_EQ(reason_of(rank0), reason::kTensorShape);
}

TEST(LoraDeltaValidator, RejectsNonFiniteWeightsAndMissingIds) {
  auto d = good_delta();
  d.tensors()[0].B()[0] = kNaN;
  seal(d);
  EXPECT_EQ(reason_of(d), reason::kNonFinite);
  auto no_base = good_delta();
  no_base.base_model_id("");
  seal(no_base);
  EXPECT_EQ(reason_of(no_base), reason::kMissingField);
  auto no_name = good_delta();
  no_name.tensors()[0].name("");
  seal(no_name);
  EXPECT_EQ(reason_of(no_name), reason::kMissingField);
}

TEST(LoraChecksum, CoversEveryFieldAndIsStable) {
  const auto d = good_delta();
  EXPECT_EQ(lora_checksum(d), lora_checksum(good_delta()));
  auto v = good_delta();
  v.version(4);
  EXPECT_NE(lora_checksum(v), lora_checksum(d));
  auto alpha = good_delta();
  alpha.tensors()[0].alpha(4.5f);
  EXPECT_NE(lora_checksum(alpha), lora_checksum(d));
  auto name = good_delta();
  name.tensors()[0].name("blocks.0.attn.k");
  EXPECT_NE(lora_checksum(name), lora_checksum(d));
}

TEST(EpisodeCommandValidator, StartNeedsTaskAndHorizon) {
  auto c = make_sample<msg::EpisodeCommand>();
  c.kind(msg::START);
  c.mode(msg::LOCKSTEP);
  c.suite("training");
  c.task("training");
  c.horizon_steps(160);
  EXPECT_EQ(reason_of(c), "valid");
  c.horizon_steps(0);
  EXPECT_EQ(reason_of(c), reason::kOutOfRange);
  c.horizon_steps(160);
  c.task("");
  EXPECT_EQ(reason_of(c), reason::kMissingField);
  c.kind(msg::STOP);  // a stop needs no task
  EXPECT_EQ(reason_of(c), "valid");
  c.mode(static_cast<msg::EpisodeMode>(7));
  EXPECT_EQ(reason_of(c), reason::kBadEnum);
}

TEST(EpisodeStatusValidator, RejectsUnknownState) {
  auto s = make_sample<msg::EpisodeStatus>();
  s.state(msg::FINISHED);
  s.reason("horizon");
  EXPECT_EQ(reason_of(s), "valid");
  s.state(static_cast<msg::EpisodeState>(42));
  EXPECT_EQ(reason_of(s), reason::kBadEnum);
}

TEST(SimStateValidator, AcceptsUnitPosesAndRejectsBadOnes) {
  EXPECT_EQ(reason_of(good_state()), "valid");
  auto zero_quat = good_state();
  zero_quat.ee_pose().orientation().w(0.0);
  EXPECT_EQ(reason_of(zero_quat), reason::kOutOfRange);
  auto nan_pos = good_state();
  nan_pos.objects()[0].pose().position().x(std::nan(""));
  EXPECT_EQ(reason_of(nan_pos), reason::kNonFinite);
  auto no_id = good_state();
  no_id.receptacles()[0].id("");
  EXPECT_EQ(reason_of(no_id), reason::kMissingField);
}

TEST(SimStateValidator, RejectsMoreBodiesThanTheBound) {
  auto s = good_state();
  while (s.objects().size() <= msg::MAX_SIM_OBJECTS) s.objects().push_back(s.objects()[0]);
  EXPECT_EQ(reason_of(s), reason::kSequenceBound);
}
