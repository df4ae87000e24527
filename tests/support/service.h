// Test support for system tests: a service executable as a child process (SIGTERM and reap on
// destruction; output optionally to a log file that the test can poll and that a failed test
// prints), and a DDS domain (leased) and partition of the test's own so parallel tests never
// cross-talk.
#pragma once

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "ttvla/dds/shm.h"
#include "domain.h"

extern char** environ;

namespace ttvla::testing {

class Service {
 public:
  // Runs build/bin/<name> with `args`; stdout and stderr go to `log_path` if not empty.
  explicit Service(const std::string& name, std::vector<std::string> args = {}, std::string log_path = "")
      : Service(std::string(TTVLA_BINARY_DIR) + "/bin/" + name, std::move(args), std::move(log_path), 0) {}

  // Any program (an absolute path), e.g. /usr/sbin/ip netns exec HOST build/bin/ttvla-sim.
  static std::unique_ptr<Service> program(const std::string& path, std::vector<std::string> args, std::string log_path) {
    return std::unique_ptr<Service>(new Service(path, std::move(args), std::move(log_path), 0));
  }

 private:
  Service(const std::string& path, std::vector<std::string> args, std::string log_path, int)
      : path_(path), log_path_(std::move(log_path)) {
    std::vector<char*> argv{const_cast<char*>(path.c_str())};
    for (auto& a : args_ = std::move(args)) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    if (!log_path_.empty()) {
      posix_spawn_file_actions_addopen(&actions, 1, log_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      posix_spawn_file_actions_adddup2(&actions, 1, 2);
    }
    EXPECT_EQ(posix_spawn(&pid_, path.c_str(), &actions, nullptr, argv.data(), environ), 0) << path;
    posix_spawn_file_actions_destroy(&actions);
  }

 public:
  ~Service() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      for (int i = 0; i < 300 && waitpid(pid_, &status, WNOHANG) == 0; ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      if (waitpid(pid_, &status, WNOHANG) == 0) {
        kill(pid_, SIGKILL);
        waitpid(pid_, &status, 0);
      }
    }
    if (::testing::Test::HasFailure() && !log_path_.empty()) print_log_tail();
  }
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  // Waits for the process to exit by itself; its exit code, or -1 on timeout (it is then left
  // to the destructor).
  int wait_exit(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    int status = 0;
    while (std::chrono::steady_clock::now() < deadline) {
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return -1;
  }

  pid_t pid() const { return pid_; }

  std::string log() const {
    std::ifstream in(log_path_);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  // What a failed test shows of each of its services: the end of the log, after the service
  // stopped (a failure that names no log is then still explained).
  void print_log_tail() const {
    constexpr size_t kTail = 6000;
    const std::string text = log();
    std::string command = path_.substr(path_.find_last_of('/') + 1);
    for (const auto& a : args_) command += " " + a;
    std::cerr << "---- " << command << " (log " << log_path_ << ")" << (text.size() > kTail ? ", last part" : "")
              << " ----\n"
              << (text.size() > kTail ? text.substr(text.size() - kTail) : text) << "---- end ----\n";
  }

  // Waits until the log contains `text` (the service logs as it goes); false on timeout.
  bool wait_for_log(const std::string& text, std::chrono::milliseconds timeout) const {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      if (log().find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

 private:
  pid_t pid_ = -1;
  std::string path_;
  std::vector<std::string> args_;
  std::string log_path_;
};

// Sets TTVLA_DOMAIN and TTVLA_PARTITION for this test process and its children; returns the domain.
inline int isolate_dds(const std::string& partition_prefix) {
  ttvla::dds::clean_shared_memory();
  const int domain = test_domain();
  setenv("TTVLA_DOMAIN", std::to_string(domain).c_str(), 1);
  // A partition per call: the services of an earlier test in this process may still be known to
  // DDS (lease 3 s) after they exited, and must not match the next test's endpoints.
  static int calls = 0;
  setenv("TTVLA_PARTITION", (partition_prefix + "-" + std::to_string(getpid()) + "-" + std::to_string(++calls)).c_str(), 1);
  return domain;
}

}  // namespace ttvla::testing
