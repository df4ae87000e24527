// The cell's current state as topic messages: what ttvla-sim publishes after each step.
#pragma once

#include <ttvla/msg/ttvla.h>

#include <cstdint>

#include "ttvla/sim/env.h"

namespace ttvla::bridge {

// CLOCK_MONOTONIC in ns: the stamp clock of Observation and SimState.
uint64_t monotonic_ns();

// Fills `out` (a reused sample: no allocation once its pixel storage is reserved).
void fill_observation(const sim::Env& env, uint64_t episode_id, uint32_t step, uint64_t stamp_ns,
                      msg::Observation& out);
void fill_sim_state(const sim::Env& env, uint64_t episode_id, uint32_t step, uint64_t stamp_ns,
                    msg::SimState& out);

}  // namespace ttvla::bridge
