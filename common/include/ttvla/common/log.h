// Logging for every ttvla process: spdlog with a process name in each line, level from
// TTVLA_LOG_LEVEL (trace, debug, info, warn, error; default info), to stderr.
#pragma once

#include <spdlog/spdlog.h>

#include <string>

namespace ttvla {

// Call once at the start of main(); safe to call again (later calls rename the logger).
void init_logging(const std::string& process_name);

}  // namespace ttvla
