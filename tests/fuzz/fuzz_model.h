// The model the LoRA fuzz inputs go into.
#pragma once

#include "ttvla/common/rng.h"
#include "../support/small_vla.h"

namespace ttvla::fuzz {

// A small CompactVla with rank-4 adapters on fc1, fc2 and head: what the LoRA inputs go into.
inline policy::CompactVla small_adapted_vla() {
  policy::CompactVla m = testing::small_vla(1);
  policy::LoraTargets targets;
  targets.config.rank = 4;
  Rng rng(2);
  m.attach_lora(targets, rng);
  return m;
}

}  // namespace ttvla::fuzz
