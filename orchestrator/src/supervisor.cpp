// Starting, watching and restarting a run's services: see supervisor.h.
#include "ttvla/orchestrator/supervisor.h"

#include <unistd.h>

#include <cstdio>
#include <stdexcept>
#include <string_view>

#include "ttvla/dds/topics.h"

namespace ttvla::orchestrator {

std::unique_ptr<ChildProcess> start_service(const std::string& program, std::vector<std::string> args,
                                            const std::string& log_path) {
  if (access(program.c_str(), X_OK) != 0)
    throw std::runtime_error("cannot start " + program + ": not an executable (build it, or set TTVLA_BIN_DIR)");
  LaunchOptions launch;
  launch.log_path = log_path;
  launch.env = {"TTVLA_SECURITY_IDENTITY"};  // a bare name: removed from the child's environment
  return std::make_unique<ChildProcess>(program, std::move(args), std::move(launch));
}

std::string last_error(const std::string& log) {
  std::string reason;
  size_t start = 0;
  while (start < log.size()) {
    size_t end = log.find('\n', start);
    if (end == std::string::npos) end = log.size();
    const std::string_view line(log.data() + start, end - start);
    start = end + 1;
    for (const std::string_view level : {" error [", " critical ["}) {
      const size_t at = line.find(level);
      if (at == std::string_view::npos) continue;
      const size_t close = line.find("] ", at + level.size());
      if (close != std::string_view::npos) reason = line.substr(close + 2);
    }
    constexpr std::string_view kCommand = "ttvla: error: ";
    if (line.substr(0, kCommand.size()) == kCommand) reason = line.substr(kCommand.size());
  }
  return reason;
}

std::string describe_exit(ChildProcess& process) {
  process.running();  // collects the exit status
  const std::string reason = last_error(process.log_since_start());
  return process.name() + " " + process.exit_description() + (reason.empty() ? "" : ": " + reason) +
         (process.log_path().empty() ? "" : " (log: " + process.log_path() + ")");
}

Supervisor::Supervisor(std::string bin_dir, int max_restarts)
    : bin_dir_(std::move(bin_dir)), max_restarts_(max_restarts) {}

ChildProcess& Supervisor::start(Scope scope, const std::string& name, std::vector<std::string> args,
                                const std::string& log_path) {
  group(scope).push_back(start_service(bin_dir_ + "/" + name, std::move(args), log_path));
  return *group(scope).back();
}

void Supervisor::end_arm() { arm_.clear(); }  // each stops as it goes

std::string Supervisor::restart_dead() {
  std::vector<ChildProcess*> dead;
  for (auto* services : {&run_, &arm_})
    for (auto& s : *services)
      if (!s->running()) {
        const std::string what = describe_exit(*s);
        if (!episodes_started_ || s->restarts() >= max_restarts_) throw std::runtime_error(what);
        std::fprintf(stderr, "\n%s; restarting it (%d of %d restarts)\n", what.c_str(), s->restarts() + 1, max_restarts_);
        dead.push_back(s.get());
      }
  std::string restarted;
  for (ChildProcess* s : dead) {
    replace(*s);
    restarted += (restarted.empty() ? "" : ", ") + s->name();
  }
  return restarted;
}

void Supervisor::replace(ChildProcess& service) {
  service.restart({"TTVLA_PARTICIPANT_PROFILE=" + std::string(dds::profile::kParticipantUdp)});
}

bool Supervisor::ready(Scope scope) const {
  for (const auto& s : group(scope))
    if (!s->log_contains(kReadyLine)) return false;
  return true;
}

ChildProcess* Supervisor::find(const std::string& name) {
  for (auto* services : {&run_, &arm_})
    for (auto& s : *services)
      if (s->name() == name) return s.get();
  return nullptr;
}

}  // namespace ttvla::orchestrator
