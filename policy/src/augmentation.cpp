// Training-time image augmentation: see augmentation.h.
#include "ttvla/policy/augmentation.h"

#include <algorithm>
#include <cstddef>

namespace ttvla::policy {

void augment_image(float* image, int width, int height, const Augmentation& aug, Rng& rng,
                   std::vector<float>& scratch) {
  const int w = width, h = height, shift = aug.max_shift_px;
  const size_t plane = static_cast<size_t>(h) * w * 3;
  if (shift > 0) {
    // DrQ: pad by replicating the edge, crop back at a random offset = shift with clamping.
    const int dy = static_cast<int>(rng.below(2 * shift + 1)) - shift;
    const int dx = static_cast<int>(rng.below(2 * shift + 1)) - shift;
    scratch.assign(image, image + plane);
    for (int y = 0; y < h; ++y) {
      const int sy = std::clamp(y + dy, 0, h - 1);
      for (int x = 0; x < w; ++x) {
        const int sx = std::clamp(x + dx, 0, w - 1);
        const float* src = scratch.data() + (static_cast<size_t>(sy) * w + sx) * 3;
        std::copy(src, src + 3, image + (static_cast<size_t>(y) * w + x) * 3);
      }
    }
  }
  if (aug.contrast == 0.0f && aug.channel_gain == 0.0f && aug.brightness == 0.0f) return;
  // Colour jitter: contrast about the image's mean, per-channel gain, brightness offset.
  const float contrast = static_cast<float>(rng.uniform(1.0 - aug.contrast, 1.0 + aug.contrast));
  const float brightness = static_cast<float>(rng.uniform(-aug.brightness, aug.brightness));
  float gain[3];
  for (float& g : gain) g = static_cast<float>(rng.uniform(1.0 - aug.channel_gain, 1.0 + aug.channel_gain));
  double mean = 0.0;
  for (size_t i = 0; i < plane; ++i) mean += image[i];
  const float m = static_cast<float>(mean / static_cast<double>(plane));
  for (size_t i = 0; i < plane; ++i)
    image[i] = std::clamp(((image[i] - m) * contrast + m) * gain[i % 3] + brightness, -1.0f, 1.0f);
}

}  // namespace ttvla::policy
