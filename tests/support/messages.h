// Test support: topic messages the system tests send, built in one place.
#pragma once

#include <string>

#include "ttvla/dds/topics.h"

namespace ttvla::testing {

inline msg::EpisodeCommand start_command(uint64_t episode_id, const std::string& task, uint64_t seed,
                                         uint32_t horizon, msg::EpisodeMode mode = msg::LOCKSTEP) {
  auto c = dds::make_sample<msg::EpisodeCommand>();
  c.episode_id(episode_id);
  c.suite("test");
  c.task(task);
  c.seed(seed);
  c.mode(mode);
  c.horizon_steps(horizon);
  c.continual(false);
  c.kind(msg::START);
  return c;
}

// A w x h observation with a deterministic pattern (varying with the step) and plausible proprio.
inline msg::Observation observation(uint64_t episode_id, uint32_t step, int w, int h) {
  auto o = dds::make_sample<msg::Observation>();
  o.episode_id(episode_id);
  o.step(step);
  o.instruction("put the carrot on the plate");
  o.width(w);
  o.height(h);
  o.pixels().resize(static_cast<size_t>(w) * h * 3);
  for (size_t i = 0; i < o.pixels().size(); ++i) o.pixels()[i] = static_cast<uint8_t>((i * 37 + step) % 251);
  o.proprio() = {0.1f, 0.0f, 0.2f, 1.0f, 0.0f, 0.0f, 0.0f, 0.04f};
  return o;
}

}  // namespace ttvla::testing
