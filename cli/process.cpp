// Where the ttvla executables are, and which services a run has started: see process.h.
#include "process.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>

namespace ttvla::cli {

std::string executable_dir() {
  if (const char* dir = std::getenv("TTVLA_BIN_DIR")) return dir;
  return std::filesystem::read_symlink("/proc/self/exe").parent_path().string();
}

std::vector<ServiceProcess> services_of(pid_t parent) {
  std::vector<ServiceProcess> out;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/proc", ec)) {
    std::ifstream status(entry.path() / "status");
    ServiceProcess p;
    long ppid = -1;
    for (std::string line; std::getline(status, line);) {
      if (line.rfind("Name:", 0) == 0) p.name = line.substr(line.find_first_not_of(" \t", 5));
      if (line.rfind("Pid:", 0) == 0) p.pid = static_cast<pid_t>(std::stol(line.substr(4)));
      if (line.rfind("PPid:", 0) == 0) ppid = std::stol(line.substr(5));
      if (line.rfind("VmRSS:", 0) == 0) p.rss_kib = std::stol(line.substr(6));
    }
    // A zombie (exited, not yet reaped) has no VmRSS line: not live.
    if (ppid == parent && p.rss_kib > 0 && p.name.rfind("ttvla-", 0) == 0) out.push_back(p);
  }
  return out;
}

}  // namespace ttvla::cli
