// VlaPpoModel: CompactVla behind the PpoModel interface on stored fusion inputs. Its
// log-probabilities equal the full forward's, a PPO update on it improves the advantaged actions,
// and evicted or malformed observations are refused.
#include <gtest/gtest.h>

#include "../../support/small_vla.h"

#include <array>
#include <stdexcept>
#include <vector>

#include "ttvla/learner/vla_model.h"

using namespace ttvla;
using namespace ttvla::learner;

namespace {

policy::CompactVlaConfig small_config() { return ttvla::testing::small_vla_config(); }

policy::CompactVla make_model(Rng& rng, const std::vector<std::string>& targets = {"fc1", "fc2", "head"}) {
  policy::CompactVla model(small_config());
  model.init_base(rng);
  model.attach_lora({targets, policy::LoraConfig{4, 8.0f}}, rng);
  return model;
}

struct Observations {
  std::vector<std::vector<uint8_t>> frames;
  std::vector<std::array<float, 8>> proprio;
  std::vector<int32_t> instruction;
  std::vector<policy::VlaInput> inputs;
};

Observations make_observations(const policy::CompactVla& model, int n, Rng& rng) {
  Observations o;
  o.frames.resize(n);
  o.proprio.resize(n);
  o.instruction = model.tokenizer.encode("put the carrot on the plate");
  for (int i = 0; i < n; ++i) {
    o.frames[i].resize(32 * 24 * 3);
    for (auto& v : o.frames[i]) v = static_cast<uint8_t>(rng.below(256));
    for (auto& p : o.proprio[i]) p = static_cast<float>(rng.normal());
  }
  for (int i = 0; i < n; ++i) o.inputs.push_back({o.frames[i].data(), 32, 24, o.proprio[i].data(), &o.instruction});
  return o;
}

// Transitions over the observations with random tokens, logp_old from the full forward. The
// models here are fresh, so observation i has handle i.
std::vector<Transition> make_batch(policy::CompactVla& model, const Observations& o,
                                   const std::vector<ObservationHandle>& handles, Rng& rng) {
  const int n = static_cast<int>(handles.size());
  policy::TokenMatrix tokens(n, policy::ActionTokenizer::kDims);
  for (Eigen::Index i = 0; i < tokens.size(); ++i) tokens.data()[i] = static_cast<int32_t>(rng.below(256));
  std::vector<policy::VlaInput> inputs;
  for (ObservationHandle h : handles) inputs.push_back(o.inputs.at(h));
  policy::VlaWorkspace ws;
  model.forward(inputs, ws);
  policy::Vector logp;
  model.log_prob(ws, tokens, logp);
  std::vector<Transition> batch(n);
  for (int i = 0; i < n; ++i) {
    batch[i].step = static_cast<uint32_t>(i);
    batch[i].observation = handles[i];
    for (int d = 0; d < policy::ActionTokenizer::kDims; ++d) batch[i].tokens.push_back(uint8_t(tokens(i, d)));
    batch[i].logp_old = logp[i];
    batch[i].reward = 0.05;
  }
  return batch;
}

std::vector<ObservationHandle> add_all(VlaPpoModel& vla, const Observations& o) {
  std::vector<ObservationHandle> handles;
  for (const auto& in : o.inputs) handles.push_back(vla.add_observation(in));
  return handles;
}

}  // namespace

TEST(VlaPpoModel, StoredFeaturesGiveTheFullForwardsLogProbabilities) {
  Rng rng(3);
  policy::CompactVla model = make_model(rng);
  const Observations o = make_observations(model, 8, rng);
  VlaPpoModel vla(model, 16);
  const std::vector<ObservationHandle> handles = add_all(vla, o);
  const auto batch = make_batch(model, o, handles, rng);
  const Eigen::VectorXd logp = vla.log_prob(batch);
  for (size_t i = 0; i < batch.size(); ++i) EXPECT_EQ(logp[static_cast<Eigen::Index>(i)], batch[i].logp_old);
}

TEST(VlaPpoModel, APpoUpdateRaisesTheLikelihoodOfPositivelyAdvantagedActions) {
  Rng rng(4);
  policy::CompactVla model = make_model(rng);
  const Observations o = make_observations(model, 8, rng);
  VlaPpoModel vla(model, 16);
  const std::vector<ObservationHandle> handles = add_all(vla, o);
  const auto batch = make_batch(model, o, handles, rng);
  PpoUpdateConfig config;
  config.adam.lr = 1e-3f;
  PpoUpdater updater(vla, config);
  const auto stats = updater.update(batch);
  ASSERT_TRUE(stats.applied) << stats.skipped;
  EXPECT_NEAR(stats.ratio_mean, 1.0, 1e-6);
  EXPECT_GT(stats.grad_norm, 0.0);
  const Eigen::VectorXd after = vla.log_prob(batch);
  for (size_t i = 0; i < batch.size(); ++i) EXPECT_GT(after[static_cast<Eigen::Index>(i)], batch[i].logp_old);
}

TEST(VlaPpoModel, EvictedObservationsAndBadTokensAreRefused) {
  Rng rng(5);
  policy::CompactVla model = make_model(rng);
  const Observations o = make_observations(model, 6, rng);
  VlaPpoModel vla(model, 4);
  const std::vector<ObservationHandle> handles = add_all(vla, o);
  EXPECT_FALSE(vla.holds(handles[1]));
  EXPECT_TRUE(vla.holds(handles[2]));
  auto batch = make_batch(model, o, {handles[0], handles[5]}, rng);
  PpoUpdater updater(vla, PpoUpdateConfig{});
  const std::vector<float> before(model.head.B.data(), model.head.B.data() + model.head.B.size());
  const auto stats = updater.update(batch);
  EXPECT_FALSE(stats.applied);
  EXPECT_NE(stats.skipped.find("no longer stored"), std::string::npos) << stats.skipped;
  EXPECT_EQ(std::vector<float>(model.head.B.data(), model.head.B.data() + model.head.B.size()), before);

  batch = make_batch(model, o, {handles[4], handles[5]}, rng);
  batch[1].tokens.pop_back();
  EXPECT_THROW(vla.log_prob(batch), std::invalid_argument);
  vla.clear();
  EXPECT_FALSE(vla.holds(handles[5]));

  policy::VlaInput bad = o.inputs[0];
  bad.rgb = nullptr;
  EXPECT_THROW(vla.add_observation(bad), std::invalid_argument);
}

TEST(VlaPpoModel, RequiresAnAdapterAboveTheTrunk) {
  Rng rng(6);
  policy::CompactVla bare(small_config());
  bare.init_base(rng);
  EXPECT_THROW(VlaPpoModel(bare, 8), std::invalid_argument);
  policy::CompactVla deep = make_model(rng, {"conv4", "fc1"});
  EXPECT_THROW(VlaPpoModel(deep, 8), std::invalid_argument);
}
