// LoRA adapters as topic messages: a CompactVla adapter (policy::CompactVla::export_adapter, a
// "ttvla.lora.v1" safetensors map) <-> msg::LoraDelta. Shared by ttvla-learner (publishes) and
// ttvla-inference (applies), so both sides agree on names and layout by construction.
#pragma once

#include <ttvla/msg/ttvla.h>

#include <cstdint>

#include "ttvla/policy/safetensors.h"

namespace ttvla::bridge {

// One LoraTensor per adapted layer (name = layer name, A: rank x cols, B: rows x rank); sealed.
// An adapter without layers gives an empty tensor list (the pretrained policy).
void fill_lora_delta(const policy::Safetensors& adapter, uint32_t version, uint64_t episode_id, uint32_t after_step,
                     msg::LoraDelta& out);

// The adapter a (transport-validated) LoraDelta carries, in the form import_adapter checks
// against the model. Throws std::invalid_argument if the tensors disagree on rank or alpha.
policy::Safetensors adapter_from_lora_delta(const msg::LoraDelta& delta);

}  // namespace ttvla::bridge
