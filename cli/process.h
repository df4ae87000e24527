// The `ttvla` command's child processes: services and workers, started through the project's
// one launcher (common/process.h, orchestrator/supervisor.h).
#pragma once

#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include "ttvla/common/process.h"
#include "ttvla/orchestrator/supervisor.h"

namespace ttvla::cli {

using orchestrator::start_service;

// Folder of the ttvla executables: $TTVLA_BIN_DIR, else the folder of the running `ttvla`.
std::string executable_dir();

// The live children of `parent` whose name (comm) starts with "ttvla-": a run's services.
struct ServiceProcess {
  pid_t pid = -1;
  std::string name;  // e.g. "ttvla-learner"
  long rss_kib = 0;  // resident memory
};
std::vector<ServiceProcess> services_of(pid_t parent);

}  // namespace ttvla::cli
