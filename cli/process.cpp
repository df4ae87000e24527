// Starting and stopping the service processes of a run.
#include "process.h"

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

namespace ttvla::cli {

ChildProcess::ChildProcess(const std::string& program, const std::vector<std::string>& args,
                           const std::string& log_path)
    : name_(std::filesystem::path(program).filename().string()), log_path_(log_path), program_(program), args_(args) {
  if (access(program.c_str(), X_OK) != 0)
    throw std::runtime_error("cannot start " + program + ": not an executable (build it, or set TTVLA_BIN_DIR)");
  spawn();
}

void ChildProcess::spawn(const std::vector<std::string>& extra_env) {
  std::error_code ec;
  log_start_ = std::filesystem::exists(log_path_, ec) ? std::filesystem::file_size(log_path_, ec) : 0;
  started_ = std::chrono::steady_clock::now();
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log_path_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(program_.c_str()));
  for (const auto& a : args_) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  // This process's environment, with `extra_env` (NAME=value) replacing or adding variables. A
  // service takes its DDS Security identity from its own name, never from the caller's.
  auto name_of = [](const std::string& entry) { return entry.substr(0, entry.find('=')); };
  std::vector<std::string> env_strings;
  for (char** e = environ; *e; ++e) {
    const std::string entry(*e), name = name_of(entry);
    bool replaced = name == "TTVLA_SECURITY_IDENTITY";
    for (const auto& extra : extra_env) replaced |= name_of(extra) == name;
    if (!replaced) env_strings.push_back(entry);
  }
  for (const auto& extra : extra_env)
    if (extra.find('=') != std::string::npos) env_strings.push_back(extra);
  std::vector<char*> envp;
  for (auto& e : env_strings) envp.push_back(e.data());
  envp.push_back(nullptr);
  const int rc = posix_spawn(&pid_, program_.c_str(), &actions, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw std::runtime_error("cannot start " + program_ + ": " + std::strerror(rc));
  exited_ = false;
  status_ = 0;
}

void ChildProcess::restart(const std::vector<std::string>& extra_env) {
  stop();
  ++restarts_;
  spawn(extra_env);
}

ChildProcess::~ChildProcess() { stop(); }

bool ChildProcess::log_contains(const std::string& text) const {
  std::ifstream in(log_path_);
  in.seekg(static_cast<std::streamoff>(log_start_));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str().find(text) != std::string::npos;
}

bool ChildProcess::running() {
  if (exited_ || pid_ <= 0) return false;
  if (waitpid(pid_, &status_, WNOHANG) == pid_) exited_ = true;
  return !exited_;
}

std::string ChildProcess::exit_description() const {
  if (!exited_) return "running";
  if (WIFEXITED(status_)) return "exited with status " + std::to_string(WEXITSTATUS(status_));
  if (WIFSIGNALED(status_)) return std::string("killed by signal ") + strsignal(WTERMSIG(status_));
  return "ended";
}

void ChildProcess::stop(std::chrono::milliseconds grace) {
  if (!running()) return;
  kill(pid_, SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() + grace;
  while (std::chrono::steady_clock::now() < deadline) {
    if (!running()) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  kill(pid_, SIGKILL);
  waitpid(pid_, &status_, 0);
  exited_ = true;
}

std::string executable_dir() {
  if (const char* dir = std::getenv("TTVLA_BIN_DIR")) return dir;
  return std::filesystem::read_symlink("/proc/self/exe").parent_path().string();
}

}  // namespace ttvla::cli
