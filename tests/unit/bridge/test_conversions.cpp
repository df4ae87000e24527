// Message <-> core conversions (conversions.h): what a node writes passes the transport's
// validation, and what it reads back is what was written: actions both ways, progress, the
// model's input and the expert's input.
#include <gtest/gtest.h>

#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/topics.h"
#include "ttvla/dds/validate.h"
#include "ttvla/sim/env.h"

using namespace ttvla;

TEST(Conversions, ALearnedPolicysAnswerBecomesAValidActionAndBackTheSameNumbers) {
  policy::ActResult r;
  for (int d = 0; d < policy::ActionTokenizer::kDims; ++d) {
    r.tokens[d] = 10 * d + 3;
    r.action[d] = 0.125f * static_cast<float>(d) - 0.25f;
  }
  r.logp = -3.5f;
  auto a = dds::make_sample<msg::Action>();
  bridge::fill_action(r, 42, 7, 2, 1500, a);
  EXPECT_FALSE(dds::validate(a)) << dds::validate(a)->detail;
  EXPECT_EQ(a.episode_id(), 42u);
  EXPECT_EQ(a.step(), 7u);
  EXPECT_EQ(a.adapter_version(), 2u);
  EXPECT_EQ(a.latency_us(), 1500u);
  const sim::Action cell = bridge::to_sim_action(a);
  const learner::ActionPart part = bridge::to_action_part(a);
  for (int d = 0; d < sim::kActionDims; ++d) EXPECT_FLOAT_EQ(static_cast<float>(cell.values[d]), r.action[d]) << d;
  ASSERT_EQ(part.tokens.size(), static_cast<size_t>(policy::ActionTokenizer::kDims));
  for (int d = 0; d < policy::ActionTokenizer::kDims; ++d) EXPECT_EQ(part.tokens[d], r.tokens[d]) << d;
  EXPECT_EQ(part.episode_id, 42u);
  EXPECT_EQ(part.step, 7u);
  EXPECT_FLOAT_EQ(static_cast<float>(part.logp), -3.5f);
  EXPECT_EQ(part.adapter_version, 2u);
}

TEST(Conversions, ADeterministicPolicysActionHasProbabilityOneAndTheBaseAdapter) {
  sim::Action action;
  for (int d = 0; d < sim::kActionDims; ++d) action.values[d] = 0.01 * d;
  auto a = dds::make_sample<msg::Action>();
  bridge::fill_action(action, 1, 0, 5, a);
  EXPECT_FALSE(dds::validate(a));
  EXPECT_EQ(a.logp(), 0.0f);
  EXPECT_EQ(a.adapter_version(), 0u);
  EXPECT_TRUE(a.failure().to_string().empty());
  const sim::Action back = bridge::to_sim_action(a);
  for (int d = 0; d < sim::kActionDims; ++d) EXPECT_FLOAT_EQ(static_cast<float>(back.values[d]), static_cast<float>(action.values[d]));
}

TEST(Conversions, AnEstimateBecomesAValidProgressAndTheLearnersPart) {
  auto p = dds::make_sample<msg::Progress>();
  bridge::fill_progress(9, 160, 0.75f, "learned", 800, p);
  EXPECT_FALSE(dds::validate(p));
  EXPECT_EQ(p.estimator().to_string(), "learned");
  const learner::ProgressPart part = bridge::to_progress_part(p);
  EXPECT_EQ(part.episode_id, 9u);
  EXPECT_EQ(part.step, 160u);
  EXPECT_DOUBLE_EQ(part.progress, 0.75);
}

TEST(Conversions, TheCellsStateBecomesAnObservationTheModelReadsAndAStateTheExpertReads) {
  const sim::Catalog catalog = sim::load_catalog(sim::default_catalog_path());
  const sim::TaskSuite suite = sim::TaskSuite::load(sim::TaskSuite::default_path());
  sim::Env env(catalog, suite);
  env.reset("training", 3);
  auto obs = dds::make_sample<msg::Observation>();
  bridge::fill_observation(env, 5, 0, bridge::monotonic_ns(), obs);
  EXPECT_FALSE(dds::validate(obs));
  const std::vector<int32_t> tokens = {1, 2, 3};
  const policy::VlaInput in = bridge::to_vla_input(obs, &tokens);
  EXPECT_EQ(in.width, env.width());
  EXPECT_EQ(in.height, env.height());
  EXPECT_EQ(in.rgb, obs.pixels().data());
  EXPECT_EQ(in.proprio, obs.proprio().data());
  EXPECT_EQ(in.instruction, &tokens);

  auto state = dds::make_sample<msg::SimState>();
  bridge::fill_sim_state(env, 5, 0, bridge::monotonic_ns(), state);
  EXPECT_FALSE(dds::validate(state));
  const sim::ExpertInput direct = sim::observe_world(env.physics());
  const sim::ExpertInput through = bridge::to_expert_input(state, catalog);
  EXPECT_TRUE(through.object_pose.isApprox(direct.object_pose, 1e-5));
  EXPECT_TRUE(through.receptacle_pose.isApprox(direct.receptacle_pose, 1e-5));
  EXPECT_TRUE(through.ee_pose.isApprox(direct.ee_pose, 1e-5));
  EXPECT_EQ(through.obstacles.size(), direct.obstacles.size());
  state.objects().clear();
  EXPECT_THROW(bridge::to_expert_input(state, catalog), std::runtime_error) << "a state without its target";
}
