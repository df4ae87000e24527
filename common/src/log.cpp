// Logging set-up shared by all ttvla processes.
#include "ttvla/common/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>

#include <unistd.h>

#include <cstdlib>

namespace ttvla {

void init_logging(const std::string& process_name) {
  auto logger = spdlog::stderr_color_mt(process_name + "#" + std::to_string(::getpid()));
  logger->set_pattern("%H:%M:%S.%e %^%l%$ [%n] %v");
  const char* level = std::getenv("TTVLA_LOG_LEVEL");
  logger->set_level(level ? spdlog::level::from_str(level) : spdlog::level::info);
  spdlog::set_default_logger(logger);
}

}  // namespace ttvla
