// Test support: CompactVla configurations small enough for finite differences and fast system
// tests (the architecture is the shipped one; only the sizes shrink).
#pragma once

#include "ttvla/policy/model.h"

namespace ttvla::testing {

// 16x12 input, channels {4, 5, 6, 6}, embedding 8, hidden 16, 97 token buckets.
inline policy::CompactVlaConfig small_vla_config() {
  policy::CompactVlaConfig c;
  c.image_w = 16;
  c.image_h = 12;
  c.channels = {4, 5, 6, 6};
  c.embed_dim = 8;
  c.hidden = 16;
  c.tokenizer.buckets = 97;
  return c;
}

// small_vla_config() with base weights drawn from `seed`.
inline policy::CompactVla small_vla(uint64_t seed) {
  policy::CompactVla m(small_vla_config());
  Rng rng(seed);
  m.init_base(rng);
  return m;
}

}  // namespace ttvla::testing
