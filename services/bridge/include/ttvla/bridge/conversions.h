// Every conversion between a topic message (idl/ttvla.idl) and a core type, in both directions,
// in one place: the services' nodes, the CLI's benches and the tests publish and read exactly
// the same samples. Fill functions write into a reused sample (no allocation once its storage
// is reserved); the others read a sample that passed transport validation (dds/validate.h).
#pragma once

#include <ttvla/msg/ttvla.h>

#include <cstdint>
#include <string>
#include <vector>

#include "ttvla/learner/transition_buffer.h"
#include "ttvla/policy/actor.h"
#include "ttvla/policy/safetensors.h"
#include "ttvla/sim/catalog.h"
#include "ttvla/sim/env.h"
#include "ttvla/sim/expert.h"

namespace ttvla::bridge {

// CLOCK_MONOTONIC in ns: the stamp clock of Observation and SimState.
uint64_t monotonic_ns();

// ---- the cell: Env -> Observation / SimState (ttvla-sim publishes them after each step)
void fill_observation(const sim::Env& env, uint64_t episode_id, uint32_t step, uint64_t stamp_ns,
                      msg::Observation& out);
void fill_sim_state(const sim::Env& env, uint64_t episode_id, uint32_t step, uint64_t stamp_ns,
                    msg::SimState& out);

// ---- a policy's input: Observation -> the model's input (the pointers are into `obs` and
// `tokens`, which must outlive the result)
policy::VlaInput to_vla_input(const msg::Observation& obs, const std::vector<int32_t>* tokens);

// ---- the expert's input: SimState -> ExpertInput (target object and receptacle, the others as
// obstacles, shapes from the catalog). Throws std::runtime_error when the state names no target
// or an id the catalog does not know.
sim::ExpertInput to_expert_input(const msg::SimState& state, const sim::Catalog& catalog);

// ---- actions: a policy's answer -> Action, and Action -> what the cell and the learner take
// The learned policy's answer: its tokens, continuous action, logp and the adapter it used.
void fill_action(const policy::ActResult& result, uint64_t episode_id, uint32_t step, uint32_t adapter_version,
                 uint32_t latency_us, msg::Action& out);
// A deterministic policy's answer (the scripted expert): no tokens, logp 0, adapter 0.
void fill_action(const sim::Action& action, uint64_t episode_id, uint32_t step, uint32_t latency_us, msg::Action& out);
sim::Action to_sim_action(const msg::Action& action);
learner::ActionPart to_action_part(const msg::Action& action);

// ---- progress: an estimate -> Progress, and Progress -> the learner's part
void fill_progress(uint64_t episode_id, uint32_t step, float estimate, const char* estimator, uint32_t latency_us,
                   msg::Progress& out);
learner::ProgressPart to_progress_part(const msg::Progress& progress);

// ---- adapters: a CompactVla adapter (policy::CompactVla::export_adapter, a "ttvla.lora.v1"
// safetensors map) <-> LoraDelta, so the learner (publishes) and the inference (applies) agree on
// names and layout by construction.
// One LoraTensor per adapted layer (name = layer name, A: rank x cols, B: rows x rank); sealed.
// An adapter without layers gives an empty tensor list (the pretrained policy).
void fill_lora_delta(const policy::Safetensors& adapter, uint32_t version, uint64_t episode_id, uint32_t after_step,
                     msg::LoraDelta& out);
// The adapter a LoraDelta carries, in the form import_adapter checks against the model. Throws
// std::invalid_argument if the tensors disagree on rank or alpha.
policy::Safetensors adapter_from_lora_delta(const msg::LoraDelta& delta);

}  // namespace ttvla::bridge
