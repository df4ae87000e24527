// The project's one launcher of child processes: the services `ttvla eval` starts, the command
// `ttvla record` wraps, the latency probe's echo peer and the system tests' services. A
// ChildProcess is stopped (SIGTERM, then SIGKILL after a grace period) when it goes out of scope,
// so a failing caller never leaves processes behind.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace ttvla {

struct LaunchOptions {
  std::string log_path;            // stdout and stderr go here; empty: the caller's own stdio
  bool truncate_log = false;       // else the log is appended to
  bool search_path = false;        // `program` may be a bare name looked up in PATH
  std::vector<std::string> env;    // NAME=value added to (or replacing in) the caller's environment;
                                   // a bare NAME removes the variable
};

class ChildProcess {
 public:
  // Starts `program` with `args` (argv[1...]). Throws std::runtime_error naming the program when
  // it is not an executable or cannot be started.
  ChildProcess(std::string program, std::vector<std::string> args, LaunchOptions options = {});
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  const std::string& program() const { return program_; }
  const std::vector<std::string>& args() const { return args_; }
  const std::string& name() const { return name_; }  // the program's file name
  const std::string& log_path() const { return options_.log_path; }
  // False once the process has exited (its status is kept for exit_code() and exit_description()).
  bool running();
  // The exit status, or 128 + the signal that ended it; nullopt while it runs.
  std::optional<int> exit_code();
  std::string exit_description() const;
  // Waits up to `timeout` for the process to exit by itself; its exit_code(), nullopt on timeout.
  std::optional<int> wait_exit(std::chrono::milliseconds timeout);
  // Sends `sig` if the process still runs (and does not wait).
  void signal(int sig);
  // SIGTERM, wait up to `grace`, then SIGKILL.
  void stop(std::chrono::milliseconds grace = std::chrono::milliseconds(3000));
  // Starts the same program again (after stop() if it still runs) with `extra_env` (NAME=value)
  // added to the launch environment; the log is appended to, and log_since_start() is what the
  // new process writes.
  void restart(const std::vector<std::string>& extra_env = {});
  int restarts() const { return restarts_; }
  // Time since the process (or its latest restart) was started.
  std::chrono::steady_clock::duration uptime() const { return std::chrono::steady_clock::now() - started_; }
  // What the process wrote to its log since it (or its latest restart) started; "" without a log.
  std::string log_since_start() const;
  bool log_contains(const std::string& text) const { return log_since_start().find(text) != std::string::npos; }

 private:
  void spawn(const std::vector<std::string>& extra_env);

  std::string program_, name_;
  std::vector<std::string> args_;
  LaunchOptions options_;
  pid_t pid_ = -1;
  int status_ = 0;
  bool exited_ = false;
  uintmax_t log_start_ = 0;  // the log's size when the process started
  int restarts_ = 0;
  std::chrono::steady_clock::time_point started_{};
};

}  // namespace ttvla
