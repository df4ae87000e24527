// The training-time image augmentation (policy::augment_image, shared by the policy's behaviour
// cloning and the progress estimator's training): zero settings are the identity and draw
// nothing, the shift moves content as documented with the edge replicated, the jitter is the
// documented formula with its draws in the documented order, and a seed fixes the output.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>
#include <utility>
#include <vector>

#include "ttvla/policy/augmentation.h"

namespace ttvla::policy {
namespace {

constexpr int kW = 11, kH = 7;

// Every value distinct, in [-1, 1]: pixel (x, y), channel c.
std::vector<float> ramp_image() {
  std::vector<float> img(kW * kH * 3);
  for (size_t i = 0; i < img.size(); ++i) img[i] = -0.95f + 1.9f * static_cast<float>(i) / static_cast<float>(img.size());
  return img;
}

float at(const std::vector<float>& img, int x, int y, int c) { return img[(static_cast<size_t>(y) * kW + x) * 3 + c]; }

Augmentation shift_only(int px) {
  Augmentation a;
  a.max_shift_px = px;
  a.contrast = a.channel_gain = a.brightness = 0.0f;
  return a;
}

TEST(Augmentation, ZeroSettingsAreTheIdentityAndDrawNothing) {
  const std::vector<float> original = ramp_image();
  std::vector<float> img = original, scratch;
  Rng rng(5), untouched(5);
  augment_image(img.data(), kW, kH, shift_only(0), rng, scratch);
  EXPECT_EQ(img, original);
  EXPECT_EQ(rng.next_u32(), untouched.next_u32()) << "nothing drawn";
}

TEST(Augmentation, AShiftMovesContentByTheDrawnOffsetAndReplicatesTheEdge) {
  const std::vector<float> original = ramp_image();
  std::set<std::pair<int, int>> offsets;
  for (uint64_t seed = 0; seed < 200; ++seed) {
    std::vector<float> img = original, scratch;
    Rng rng(seed), draws(seed);
    augment_image(img.data(), kW, kH, shift_only(2), rng, scratch);
    // The documented draws: dy, then dx, each uniform in {-2, ..., 2}.
    const int dy = static_cast<int>(draws.below(5)) - 2;
    const int dx = static_cast<int>(draws.below(5)) - 2;
    EXPECT_EQ(rng.next_u32(), draws.next_u32()) << "two draws, no more";
    offsets.insert({dx, dy});
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x)
        for (int c = 0; c < 3; ++c)
          ASSERT_EQ(at(img, x, y, c), at(original, std::clamp(x + dx, 0, kW - 1), std::clamp(y + dy, 0, kH - 1), c))
              << "seed " << seed << " (" << x << ", " << y << ") dx " << dx << " dy " << dy;
    if (dx == 1 && dy == 0) {  // content moves left by one; the last column repeats the edge
      EXPECT_EQ(at(img, 0, 3, 0), at(original, 1, 3, 0));
      EXPECT_EQ(at(img, kW - 1, 3, 0), at(original, kW - 1, 3, 0));
      EXPECT_EQ(at(img, kW - 2, 3, 0), at(original, kW - 1, 3, 0));
    }
  }
  EXPECT_EQ(offsets.size(), 25u) << "the offsets cover the 5 x 5 range";
  EXPECT_TRUE(offsets.count({1, 0})) << "the edge case above ran";
}

TEST(Augmentation, TheJitterIsContrastAboutTheMeanThenGainThenBrightnessClamped) {
  const std::vector<float> original = ramp_image();
  Augmentation a;
  a.max_shift_px = 0;
  a.contrast = 0.5f;
  a.channel_gain = 0.2f;
  a.brightness = 0.8f;
  std::vector<float> img = original, scratch;
  Rng rng(17), draws(17);
  augment_image(img.data(), kW, kH, a, rng, scratch);
  // The documented draws: contrast, brightness, then the three channel gains.
  const float contrast = static_cast<float>(draws.uniform(0.5, 1.5));
  const float brightness = static_cast<float>(draws.uniform(-0.8, 0.8));
  float gain[3];
  for (float& g : gain) g = static_cast<float>(draws.uniform(0.8, 1.2));
  EXPECT_EQ(rng.next_u32(), draws.next_u32()) << "five draws, no more";
  double sum = 0;
  for (float v : original) sum += v;
  const float mean = static_cast<float>(sum / original.size());
  int clamped = 0;
  for (size_t i = 0; i < img.size(); ++i) {
    const float expected = ((original[i] - mean) * contrast + mean) * gain[i % 3] + brightness;
    EXPECT_FLOAT_EQ(img[i], std::clamp(expected, -1.0f, 1.0f)) << i;
    clamped += expected < -1.0f || expected > 1.0f;
  }
  EXPECT_GT(clamped, 0) << "the settings reach the clamp, so it is tested";
}

TEST(Augmentation, TheSameRngGivesTheSameImageAndAnotherSeedAnother) {
  const std::vector<float> original = ramp_image();
  auto augmented = [&](uint64_t seed) {
    std::vector<float> img = original, scratch;
    Rng rng(seed);
    augment_image(img.data(), kW, kH, Augmentation{}, rng, scratch);
    return img;
  };
  EXPECT_EQ(augmented(3), augmented(3));
  EXPECT_NE(augmented(3), augmented(4));
  EXPECT_NE(augmented(3), original);
}

}  // namespace
}  // namespace ttvla::policy
