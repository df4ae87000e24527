// Child processes of the `ttvla` command: the services it starts for a run. A ChildProcess is
// stopped (SIGTERM, then SIGKILL after a grace period) when it goes out of scope, so a failing
// command never leaves services behind.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

namespace ttvla::cli {

class ChildProcess {
 public:
  // Starts `program` (a path) with `args`, stdout+stderr appended to `log_path`.
  ChildProcess(const std::string& program, const std::vector<std::string>& args, const std::string& log_path);
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  const std::string& name() const { return name_; }
  const std::string& log_path() const { return log_path_; }
  // False once the process has exited (its status is kept for exit_description()).
  bool running();
  std::string exit_description() const;
  // Whether what this process wrote to its log (since it started) contains `text`.
  bool log_contains(const std::string& text) const;
  // SIGTERM, wait up to `grace`, then SIGKILL.
  void stop(std::chrono::milliseconds grace = std::chrono::milliseconds(3000));
  // Starts the same program again (after stop() if it still runs), with `extra_env` (NAME=value)
  // added to the environment; its log is appended to and log_contains() looks at what the new
  // process writes.
  void restart(const std::vector<std::string>& extra_env = {});
  int restarts() const { return restarts_; }
  // Time since the process (or its latest restart) was started.
  std::chrono::steady_clock::duration uptime() const { return std::chrono::steady_clock::now() - started_; }

 private:
  void spawn(const std::vector<std::string>& extra_env = {});

  pid_t pid_ = -1;
  int status_ = 0;
  bool exited_ = false;
  std::string name_, log_path_;
  uintmax_t log_start_ = 0;  // the log's size when the process started (logs are appended to)
  std::string program_;
  std::vector<std::string> args_;
  int restarts_ = 0;
  std::chrono::steady_clock::time_point started_{};
};

// Folder of the ttvla executables: $TTVLA_BIN_DIR, else the folder of the running `ttvla`.
std::string executable_dir();

}  // namespace ttvla::cli
