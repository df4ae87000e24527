// Starting, watching and restarting a run's services: see supervisor.h.
#include "ttvla/orchestrator/supervisor.h"

#include <unistd.h>

#include <cstdio>
#include <stdexcept>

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
        const std::string what = s->name() + " " + s->exit_description() + " (log: " + s->log_path() + ")";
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
