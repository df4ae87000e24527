// The learner's --diagnostics file (one JSON line per update), read as it grows: each episode's
// update lines go into that episode's record.
#pragma once

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdint>
#include <string>

namespace ttvla::orchestrator {

class UpdateLog {
 public:
  explicit UpdateLog(std::string path) : path_(std::move(path)) {}
  const std::string& path() const { return path_; }
  // The lines of `episode_id` written since the last call, waiting (bounded by `wait`) until
  // `expected` of them have come: the last update of an episode follows its final step. A line
  // still being written is read on a later call; a line that is not JSON is skipped, with a
  // message.
  nlohmann::json take(uint64_t episode_id, size_t expected, std::chrono::milliseconds wait);

 private:
  std::string path_;
  size_t offset_ = 0;
};

}  // namespace ttvla::orchestrator
