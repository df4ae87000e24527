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

}  // namespace ttvla::testing
