// The `ttvla` command's child processes: services and workers, started through the project's
// one launcher (common/process.h, orchestrator/supervisor.h).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "ttvla/common/process.h"
#include "ttvla/orchestrator/supervisor.h"

namespace ttvla::cli {

using orchestrator::start_service;

// Folder of the ttvla executables: $TTVLA_BIN_DIR, else the folder of the running `ttvla`.
std::string executable_dir();

}  // namespace ttvla::cli
