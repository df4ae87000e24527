// Reading the learner's update lines as they come: see update_log.h.
#include "ttvla/orchestrator/update_log.h"

#include <cstdio>
#include <fstream>
#include <thread>

namespace ttvla::orchestrator {

nlohmann::json UpdateLog::take(uint64_t episode_id, size_t expected, std::chrono::milliseconds wait) {
  using Clock = std::chrono::steady_clock;
  nlohmann::json out = nlohmann::json::array();
  const auto deadline = Clock::now() + wait;
  for (;;) {
    std::ifstream in(path_);
    in.seekg(static_cast<std::streamoff>(offset_));
    std::string line;
    while (in && std::getline(in, line)) {
      if (in.eof()) break;  // a line still being written: read again next time
      offset_ += line.size() + 1;
      try {
        nlohmann::json j = nlohmann::json::parse(line);
        if (j.value("episode_id", uint64_t{0}) == episode_id) out.push_back(std::move(j));
      } catch (const nlohmann::json::exception&) {
        std::fprintf(stderr, "%s: skipping a line that is not JSON\n", path_.c_str());
      }
    }
    if (out.size() >= expected || Clock::now() >= deadline) return out;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

}  // namespace ttvla::orchestrator
