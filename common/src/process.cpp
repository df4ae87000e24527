// Starting, watching and stopping child processes: see process.h.
#include "ttvla/common/process.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

extern char** environ;

namespace ttvla {

ChildProcess::ChildProcess(std::string program, std::vector<std::string> args, LaunchOptions options)
    : program_(std::move(program)),
      name_(std::filesystem::path(program_).filename().string()),
      args_(std::move(args)),
      options_(std::move(options)) {
  if (!options_.search_path && access(program_.c_str(), X_OK) != 0)
    throw std::runtime_error("cannot start " + program_ + ": not an executable");
  spawn({});
}

ChildProcess::~ChildProcess() { stop(); }

void ChildProcess::spawn(const std::vector<std::string>& extra_env) {
  std::error_code ec;
  const std::string& log = options_.log_path;
  const bool appending = !log.empty() && !options_.truncate_log;
  log_start_ = appending && std::filesystem::exists(log, ec) ? std::filesystem::file_size(log, ec) : 0;
  started_ = std::chrono::steady_clock::now();
  // The child would fail to open it and posix_spawn report only ENOENT, as if for the program.
  if (const auto folder = std::filesystem::path(log).parent_path(); !log.empty() && !folder.empty() &&
                                                                     !std::filesystem::is_directory(folder, ec))
    throw std::runtime_error("cannot start " + program_ + ": the folder of its log " + log + " does not exist");
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (!log.empty()) {
    const int flags = O_WRONLY | O_CREAT | (options_.truncate_log ? O_TRUNC : O_APPEND);
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(), flags, 0644);
    posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  }
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(program_.c_str()));
  for (const auto& a : args_) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  // The caller's environment with the launch's and the restart's variables replacing or adding.
  std::vector<std::string> added = options_.env;
  added.insert(added.end(), extra_env.begin(), extra_env.end());
  auto name_of = [](const std::string& entry) { return entry.substr(0, entry.find('=')); };
  std::vector<std::string> env_strings;
  for (char** e = environ; *e; ++e) {
    const std::string entry(*e), name = name_of(entry);
    bool replaced = false;
    for (const auto& extra : added) replaced |= name_of(extra) == name;
    if (!replaced) env_strings.push_back(entry);
  }
  for (const auto& extra : added)
    if (extra.find('=') != std::string::npos) env_strings.push_back(extra);
  std::vector<char*> envp;
  for (auto& e : env_strings) envp.push_back(e.data());
  envp.push_back(nullptr);
  const int rc = options_.search_path
                     ? posix_spawnp(&pid_, program_.c_str(), &actions, nullptr, argv.data(), envp.data())
                     : posix_spawn(&pid_, program_.c_str(), &actions, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    pid_ = -1;
    throw std::runtime_error("cannot start " + program_ + ": " + std::strerror(rc));
  }
  exited_ = false;
  status_ = 0;
}

void ChildProcess::restart(const std::vector<std::string>& extra_env) {
  stop();
  ++restarts_;
  spawn(extra_env);
}

std::string ChildProcess::log_since_start() const {
  if (options_.log_path.empty()) return "";
  std::ifstream in(options_.log_path);
  in.seekg(static_cast<std::streamoff>(log_start_));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool ChildProcess::running() {
  if (exited_ || pid_ <= 0) return false;
  if (waitpid(pid_, &status_, WNOHANG) == pid_) exited_ = true;
  return !exited_;
}

std::optional<int> ChildProcess::exit_code() {
  if (running() || !exited_) return std::nullopt;
  return WIFEXITED(status_) ? WEXITSTATUS(status_) : 128 + WTERMSIG(status_);
}

std::string ChildProcess::exit_description() const {
  if (!exited_) return "running";
  if (WIFEXITED(status_)) return "exited with status " + std::to_string(WEXITSTATUS(status_));
  if (WIFSIGNALED(status_)) return std::string("killed by signal ") + strsignal(WTERMSIG(status_));
  return "ended";
}

std::optional<int> ChildProcess::wait_exit(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (running()) {
    if (std::chrono::steady_clock::now() >= deadline) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return exit_code();
}

void ChildProcess::signal(int sig) {
  if (running()) kill(pid_, sig);
}

void ChildProcess::stop(std::chrono::milliseconds grace) {
  if (!running()) return;
  kill(pid_, SIGTERM);
  if (wait_exit(grace)) return;
  kill(pid_, SIGKILL);
  waitpid(pid_, &status_, 0);
  exited_ = true;
}

}  // namespace ttvla
