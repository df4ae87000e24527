// Tokenizers: instructions never fail and are deterministic; actions round-trip within half a
// bin, clamp outside the percentiles, and binarise the gripper.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "ttvla/common/rng.h"
#include "ttvla/common/stats.h"
#include "ttvla/policy/tokenizer.h"

namespace ttvla::policy {
namespace {

TEST(InstructionTokenizer, DeterministicAndInRange) {
  InstructionTokenizer tok;
  const auto a = tok.encode("Put the red cube on the plate.");
  EXPECT_EQ(a, InstructionTokenizer().encode("Put the red cube on the plate."));
  EXPECT_EQ(a, tok.encode("put THE red   cube, on the plate"));  // case and punctuation are separators
  for (int32_t t : a) {
    EXPECT_GE(t, 0);
    EXPECT_LT(t, tok.config().buckets);
  }
  // "put" -> word + n-grams of "<put>" (3 trigrams, 2 four-grams) = 6 tokens, plus the start token.
  EXPECT_EQ(tok.encode("put").size(), 7u);
  InstructionTokenizerConfig other;
  other.seed = 99;
  EXPECT_NE(a, InstructionTokenizer(other).encode("Put the red cube on the plate."));
}

TEST(InstructionTokenizer, NeverFailsOnUnseenInput) {
  InstructionTokenizer tok;
  tok.add_known_words("put the red cube on the plate");
  EXPECT_EQ(tok.encode("").size(), 1u);  // start token only
  EXPECT_EQ(tok.encode("!!! ??").size(), 1u);
  EXPECT_GT(tok.encode("déposez le cube rouge sur l'assiette").size(), 10u);  // UTF-8 kept as word bytes
  EXPECT_EQ(tok.unknown_words("Put the CRIMSON cube on the plate"), std::vector<std::string>{"crimson"});
  // An unseen inflection shares n-grams with the known word.
  const auto cube = tok.encode("cube"), cubes = tok.encode("cubes");
  int shared = 0;
  for (int32_t t : cube)
    if (std::find(cubes.begin(), cubes.end(), t) != cubes.end()) ++shared;
  EXPECT_GE(shared, 4);
  const std::string long_text(100000, 'a');
  EXPECT_LE(tok.encode(long_text).size(), static_cast<size_t>(tok.config().max_tokens));
}

TEST(InstructionTokenizer, JsonRoundTrip) {
  InstructionTokenizerConfig c;
  c.buckets = 1000;
  c.seed = 5;
  InstructionTokenizer tok(c);
  tok.add_known_words("pick the apple");
  const InstructionTokenizer back = InstructionTokenizer::from_json(tok.to_json(), "meta");
  EXPECT_EQ(back.encode("pick the pear"), tok.encode("pick the pear"));
  EXPECT_EQ(back.known_words(), tok.known_words());
  EXPECT_THROW(InstructionTokenizer::from_json("{\"kind\": \"bpe\"}", "meta"), std::invalid_argument);
}

TEST(ActionTokenizer, FitsPercentilesAndRoundTripsWithinHalfABin) {
  Rng rng(3);
  std::vector<ActionTokenizer::Action> data(2001);
  for (auto& a : data) {
    for (int d = 0; d < 6; ++d) a[d] = static_cast<float>(rng.normal(0.01 * d, 0.02 + 0.01 * d));
    a[6] = rng.uniform() < 0.5 ? -1.0f : 1.0f;
  }
  const ActionTokenizer tok = ActionTokenizer::fit(data);
  std::vector<double> col(data.size());
  for (size_t i = 0; i < data.size(); ++i) col[i] = data[i][2];
  EXPECT_FLOAT_EQ(tok.low()[2], static_cast<float>(stats::percentile(col, 0.01)));
  EXPECT_FLOAT_EQ(tok.high()[2], static_cast<float>(stats::percentile(col, 0.99)));
  EXPECT_EQ(tok.low()[6], -1.0f);

  for (const auto& a : data) {
    const auto t = tok.encode(a);
    const auto back = tok.decode(t);
    for (int d = 0; d < 6; ++d) {
      if (a[d] < tok.low()[d] || a[d] > tok.high()[d]) continue;  // clamped, checked below
      EXPECT_LE(std::abs(back[d] - a[d]), 0.5f * tok.bin_width(d) * 1.001f) << "dim " << d;
    }
    EXPECT_EQ(back[6], a[6]);
  }
  // Every token's centre encodes back to the token.
  for (int t = 0; t < ActionTokenizer::kBins; ++t) EXPECT_EQ(tok.encode(0, tok.decode(0, t)), t);
}

// The expert's yaw turns in under 1% of its steps and is 0 otherwise; over all steps its 1st..99th
// percentiles would be the point 0, and no token could turn the gripper.
TEST(ActionTokenizer, RarelyMovedDimensionKeepsItsRange) {
  Rng rng(5);
  std::vector<ActionTokenizer::Action> data(5000);
  for (size_t i = 0; i < data.size(); ++i) {
    auto& a = data[i];
    a = {};
    a[0] = i % 4 == 0 ? 0.0f : static_cast<float>(rng.uniform(-0.04, 0.04));  // idle a quarter of the time
    if (i % 200 == 0) a[5] = (i / 200) % 2 ? 0.4f : -0.4f;                  // 0.5% of steps turn
    a[6] = 1.0f;
  }
  const ActionTokenizer tok = ActionTokenizer::fit(data);
  EXPECT_FLOAT_EQ(tok.low()[5], -0.4f);
  EXPECT_FLOAT_EQ(tok.high()[5], 0.4f);
  EXPECT_NEAR(tok.decode(5, tok.encode(5, 0.4f)), 0.4f, tok.bin_width(5));
  EXPECT_NEAR(tok.decode(5, tok.encode(5, 0.0f)), 0.0f, tok.bin_width(5));
  EXPECT_NEAR(tok.low()[0], -0.04f, 0.002f);  // the idle zeros do not shrink the range
  EXPECT_NEAR(tok.high()[0], 0.04f, 0.002f);
  // Never moved: the constant 0.
  EXPECT_EQ(tok.low()[3], 0.0f);
  EXPECT_EQ(tok.high()[3], 0.0f);
  EXPECT_EQ(tok.decode(3, 17), 0.0f);
}

TEST(ActionTokenizer, ClampsOutsideTheRange) {
  ActionTokenizer::Action low{}, high{};
  low.fill(-0.05f);
  high.fill(0.05f);
  const ActionTokenizer tok(low, high);
  EXPECT_EQ(tok.encode(0, -0.05f), 0);
  EXPECT_EQ(tok.encode(0, 0.05f), 255);  // the upper edge belongs to the last bin
  EXPECT_EQ(tok.encode(0, -3.0f), 0);
  EXPECT_EQ(tok.encode(0, 3.0f), 255);
  EXPECT_EQ(tok.encode(0, std::nanf("")), 128);  // NaN -> centre, never out of range
  EXPECT_EQ(tok.encode(1, 0.0f), 128);
  EXPECT_NEAR(tok.decode(1, 0), -0.05f + 0.05f / 256, 1e-7f);
  EXPECT_EQ(tok.encode(6, 0.0f), 255);  // >= 0 opens
  EXPECT_EQ(tok.encode(6, -0.01f), 0);
  EXPECT_EQ(tok.decode(6, 200), 1.0f);
  EXPECT_EQ(tok.decode(6, 3), -1.0f);
  // A constant dimension decodes to its constant.
  low[3] = high[3] = 0.2f;
  const ActionTokenizer flat(low, high);
  EXPECT_FLOAT_EQ(flat.decode(3, flat.encode(3, 0.7f)), 0.2f);
}

TEST(ActionTokenizer, JsonRoundTripAndValidation) {
  ActionTokenizer::Action low{}, high{};
  for (int d = 0; d < 7; ++d) {
    low[d] = -0.1f * (d + 1);
    high[d] = 0.2f * (d + 1);
  }
  const ActionTokenizer tok(low, high);
  const ActionTokenizer back = ActionTokenizer::from_json(tok.to_json(), "meta");
  EXPECT_EQ(back.low(), tok.low());
  EXPECT_EQ(back.high(), tok.high());
  EXPECT_THROW(ActionTokenizer::from_json("{\"bins\": 128}", "meta"), std::invalid_argument);
  high[0] = -1.0f;
  EXPECT_THROW(ActionTokenizer(low, high), std::invalid_argument);
}

}  // namespace
}  // namespace ttvla::policy
