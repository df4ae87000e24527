// Actor (the core of ttvla-inference): the base adapter acts as the base model, sampling depends
// only on the episode seed and step, adapters are validated before they replace the current one,
// and an episode start returns to the base adapter.
#include <gtest/gtest.h>

#include "../../support/small_vla.h"

#include "ttvla/policy/actor.h"

using namespace ttvla;
using namespace ttvla::policy;

namespace {

CompactVla small_model(uint64_t seed) { return ttvla::testing::small_vla(seed); }

ActorConfig small_actor() {
  ActorConfig a;
  a.lora.config.rank = 4;
  return a;
}

struct Frame {
  std::vector<uint8_t> rgb = std::vector<uint8_t>(32 * 24 * 3);
  std::array<float, 8> proprio{0.1f, 0.0f, 0.2f, 1, 0, 0, 0, 0.04f};
  explicit Frame(uint64_t seed) {
    Rng rng(seed);
    for (auto& v : rgb) v = static_cast<uint8_t>(rng.below(256));
  }
};

std::vector<ActionTokenizer::Tokens> run(Actor& actor, uint64_t episode_seed, const Frame& f, int steps) {
  actor.start_episode(episode_seed);
  std::vector<ActionTokenizer::Tokens> out;
  for (int t = 0; t < steps; ++t)
    out.push_back(actor.act(f.rgb.data(), 32, 24, f.proprio.data(), "put the cup on the plate", t).tokens);
  return out;
}

// A trained-looking adapter: the base adapter's tensors with B filled.
Safetensors trained_adapter(const Actor& actor, float value) {
  Safetensors a = actor.base_adapter();
  for (auto& [name, t] : a.tensors)
    if (name.size() > 7 && name.compare(name.size() - 7, 7, ".lora_B") == 0)
      for (size_t i = 0; i < t.data.size(); ++i) t.data[i] = value * static_cast<float>((i % 7) - 3);
  return a;
}

}  // namespace

TEST(Actor, BaseAdapterActsExactlyAsTheBaseModel) {
  CompactVla base = small_model(1);
  ActorConfig cfg = small_actor();
  cfg.greedy = true;
  Actor actor(base, cfg);
  const Frame f(3);
  const auto tokens = run(actor, 0, f, 1)[0];
  VlaWorkspace ws;
  const std::vector<int32_t> instruction = base.tokenizer.encode("put the cup on the plate");
  base.forward({{f.rgb.data(), 32, 24, f.proprio.data(), &instruction}}, ws);
  for (int d = 0; d < ActionTokenizer::kDims; ++d) {
    Eigen::Index best = 0;
    ws.logits.row(0).segment(d * ActionTokenizer::kBins, ActionTokenizer::kBins).maxCoeff(&best);
    EXPECT_EQ(tokens[d], best) << "dimension " << d;
  }
}

TEST(Actor, SamplingDependsOnlyOnEpisodeSeedAndStep) {
  Actor actor(small_model(1), small_actor());
  const Frame f(3);
  const auto a = run(actor, 11, f, 6);
  run(actor, 12, f, 3);  // something else in between
  EXPECT_EQ(run(actor, 11, f, 6), a);
  EXPECT_NE(run(actor, 12, f, 6), a);
  // Steps differ in their draws even on the same frame.
  EXPECT_NE(a[0], a[1]);
}

TEST(Actor, LogProbabilityIsOfTheSampledTokens) {
  Actor actor(small_model(2), small_actor());
  const Frame f(4);
  actor.start_episode(5);
  const ActResult r = actor.act(f.rgb.data(), 32, 24, f.proprio.data(), "put the cup on the plate", 0);
  EXPECT_LT(r.logp, 0.0f);
  EXPECT_GT(r.logp, -7 * std::log(256.0f) * 4);
  EXPECT_EQ(actor.model().actions.decode(r.tokens), r.action);
}

TEST(Actor, AdapterChangesActionsAndEpisodeStartReturnsToBase) {
  ActorConfig cfg = small_actor();
  cfg.greedy = true;
  Actor actor(small_model(1), cfg);
  const Frame f(3);
  const auto base = run(actor, 0, f, 1);
  actor.set_adapter(trained_adapter(actor, 0.5f), "test adapter");
  std::vector<ActionTokenizer::Tokens> adapted;
  adapted.push_back(actor.act(f.rgb.data(), 32, 24, f.proprio.data(), "put the cup on the plate", 0).tokens);
  EXPECT_NE(adapted, base);
  EXPECT_EQ(run(actor, 0, f, 1), base);  // start_episode: back to the base adapter
  actor.set_adapter(trained_adapter(actor, 0.5f), "test adapter");
  actor.start_episode(0, /*keep_adapter=*/true);  // continual mode keeps it
  EXPECT_EQ(actor.act(f.rgb.data(), 32, 24, f.proprio.data(), "put the cup on the plate", 0).tokens, adapted[0]);
}

TEST(Actor, InvalidAdaptersAreRefusedAndTheCurrentOneStays) {
  ActorConfig cfg = small_actor();
  cfg.greedy = true;
  Actor actor(small_model(1), cfg);
  const Frame f(3);
  actor.set_adapter(trained_adapter(actor, 0.5f), "good");
  actor.start_episode(0, true);
  const auto before = actor.act(f.rgb.data(), 32, 24, f.proprio.data(), "put the cup on the plate", 0).tokens;

  Safetensors other_base = trained_adapter(actor, 0.1f);
  other_base.metadata["base_model_id"] = "fnv1a64:0000000000000000";
  EXPECT_THROW(actor.set_adapter(other_base, "other base"), std::invalid_argument);
  Safetensors wrong_shape = trained_adapter(actor, 0.1f);
  wrong_shape.tensors["fc1.lora_A"].shape = {4, 3};
  wrong_shape.tensors["fc1.lora_A"].data.resize(12);
  EXPECT_THROW(actor.set_adapter(wrong_shape, "wrong shape"), std::invalid_argument);
  Safetensors non_finite = trained_adapter(actor, 0.1f);
  non_finite.tensors["head.lora_B"].data[0] = std::nanf("");
  EXPECT_THROW(actor.set_adapter(non_finite, "NaN"), std::invalid_argument);
  Safetensors unknown_layer = trained_adapter(actor, 0.1f);
  unknown_layer.metadata["layers"] += ",decoder";
  EXPECT_THROW(actor.set_adapter(unknown_layer, "unknown layer"), std::invalid_argument);

  EXPECT_EQ(actor.act(f.rgb.data(), 32, 24, f.proprio.data(), "put the cup on the plate", 0).tokens, before);
}

TEST(Actor, ChecksFramesAndProprio) {
  Actor actor(small_model(1), small_actor());
  const Frame f(3);
  EXPECT_EQ(actor.check(f.rgb.data(), 32, 24, f.proprio.data()), "");
  EXPECT_NE(actor.check(f.rgb.data(), 8, 6, f.proprio.data()), "");  // smaller than the model's input
  std::array<float, 8> bad = f.proprio;
  bad[2] = std::nanf("");
  EXPECT_NE(actor.check(f.rgb.data(), 32, 24, bad.data()), "");
  EXPECT_NE(actor.check(f.rgb.data(), 32, 24, f.proprio.data(), 640, 480), "");  // not the camera's size
}

TEST(Actor, UnknownWordsAreReportedNotRefused) {
  Actor actor(small_model(1), small_actor());
  const Frame f(3);
  actor.start_episode(0);
  EXPECT_FALSE(actor.unknown_words("place the zorblax into the quux").empty());
  EXPECT_NO_THROW(actor.act(f.rgb.data(), 32, 24, f.proprio.data(), "place the zorblax into the quux", 0));
}
