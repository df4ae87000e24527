// Training-time image augmentation, the one implementation behind the policy's behaviour cloning
// (CompactVla::forward with an Augmentation) and the progress estimator's training
// (ProgressNet::trunk): a DrQ random shift, edge-replicating, then colour jitter, on an image
// already at the model's size in [-1, 1]. Never applied at inference.
#pragma once

#include <vector>

#include "ttvla/common/rng.h"

namespace ttvla::policy {

struct Augmentation {
  int max_shift_px = 4;        // shift ~ U{-max, ..., max} per axis, in the model's pixels
  float contrast = 0.2f;       // scale about the image's mean ~ U(1 - c, 1 + c)
  float channel_gain = 0.05f;  // per-channel gain ~ U(1 - g, 1 + g)
  float brightness = 0.1f;     // offset ~ U(-b, b)
};

// Augments one height x width x 3 image (row-major, top row first, values in [-1, 1]) in place.
// Pixel (x, y) takes the value of (x + dx, y + dy), clamped to the image, so content moves by
// (-dx, -dy); then v -> clamp(((v - mean) * contrast + mean) * gain[channel] + brightness, -1, 1).
// The draws from `rng`, in this order: dy, dx (only when max_shift_px > 0), then contrast,
// brightness, gain[0..2] (only when some jitter is non-zero). The order is part of the contract:
// the shipped policy was trained with it, and a seed fixes a training run. `scratch` holds a copy
// of the image during the shift (kept by the caller, so that a batch does not allocate).
void augment_image(float* image, int width, int height, const Augmentation& aug, Rng& rng,
                   std::vector<float>& scratch);

}  // namespace ttvla::policy
