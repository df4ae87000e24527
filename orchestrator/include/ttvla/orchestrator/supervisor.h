// The supervisor of a run's local services: starts them as child processes (each its own DDS
// participant), says when they are ready, and restarts one that died (up to a bound each), so
// that the episode it disrupted can run again. The run's services (sim, policy) live as long as
// the run; a learning arm's (reward, learner) as long as the arm.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "ttvla/common/process.h"

namespace ttvla::orchestrator {

// What every service logs once its endpoints are up (the services' mains print it).
inline constexpr const char* kReadyLine = "ready on domain";

// `program` with `args`, stdout and stderr appended to `log_path`. The child takes its DDS
// Security identity from its own name, never from the caller's (TTVLA_SECURITY_IDENTITY is not
// passed on). Throws std::runtime_error naming the program when it is not an executable.
std::unique_ptr<ChildProcess> start_service(const std::string& program, std::vector<std::string> args,
                                            const std::string& log_path);

// The reason a process gave for its failure: the message of the last error (or critical) line a
// service logged ("HH:MM:SS.mmm error [name] message"), or of the last "ttvla: error: message"
// line of the `ttvla` command; "" when the log names none.
std::string last_error(const std::string& log);

// "NAME exited with status N: REASON (log: PATH)", the reason from the process's own log.
std::string describe_exit(ChildProcess& process);

class Supervisor {
 public:
  enum class Scope { run, arm };

  // `bin_dir`: the folder of the service executables; `max_restarts`: per service.
  Supervisor(std::string bin_dir, int max_restarts);

  // Starts bin_dir/`name` for the run or for the current arm.
  ChildProcess& start(Scope scope, const std::string& name, std::vector<std::string> args, const std::string& log_path);
  // Stops the current arm's services (they are not needed by the next arm).
  void end_arm();
  // From now on a death is a disruption to recover from (restart, run the episode again), not a
  // start-up failure.
  void episodes_started() { episodes_started_ = true; }

  // Restarts the services that died; returns their names ("a, b"), or "" when none died. Throws
  // std::runtime_error with describe_exit() before episodes started, or when a
  // service has used up its restarts. A restarted service talks UDP only: its peers keep the
  // dead one's shared-memory port mapped until its lease ends, and a newcomer that took that port
  // over would never receive what they send there.
  std::string restart_dead();
  // Restarts `service` now (a suspect of a failed warm-up), UDP only as above.
  void replace(ChildProcess& service);

  // Whether every service of `scope` has logged kReadyLine since it (re)started.
  bool ready(Scope scope) const;
  // The service of this name (e.g. "ttvla-learner") in either scope, or nullptr.
  ChildProcess* find(const std::string& name);
  bool empty(Scope scope) const { return group(scope).empty(); }

 private:
  std::vector<std::unique_ptr<ChildProcess>>& group(Scope scope) { return scope == Scope::run ? run_ : arm_; }
  const std::vector<std::unique_ptr<ChildProcess>>& group(Scope scope) const { return scope == Scope::run ? run_ : arm_; }

  std::string bin_dir_;
  int max_restarts_;
  bool episodes_started_ = false;
  std::vector<std::unique_ptr<ChildProcess>> run_, arm_;
};

}  // namespace ttvla::orchestrator
