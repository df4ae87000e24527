// Test support for system tests: a service executable as a child process (SIGTERM and reap on
// destruction; output optionally to a log file that the test can poll and that a failed test
// prints), and a DDS domain (leased) and partition of the test's own so parallel tests never
// cross-talk.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "ttvla/common/process.h"
#include "ttvla/dds/shm.h"
#include "domain.h"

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
  Service(const std::string& path, std::vector<std::string> args, std::string log_path, int) {
    ttvla::LaunchOptions launch;
    launch.log_path = std::move(log_path);
    launch.truncate_log = true;
    try {
      process_ = std::make_unique<ttvla::ChildProcess>(path, std::move(args), std::move(launch));
    } catch (const std::exception& e) {
      ADD_FAILURE() << e.what();
    }
  }

 public:
  ~Service() {
    if (!process_) return;
    process_->stop();
    if (::testing::Test::HasFailure() && !process_->log_path().empty()) print_log_tail();
  }
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  // Waits for the process to exit by itself; its exit code, or -1 on timeout (it is then left
  // to the destructor).
  int wait_exit(std::chrono::milliseconds timeout) {
    if (!process_) return -1;
    return process_->wait_exit(timeout).value_or(-1);
  }

  pid_t pid() const { return process_ ? process_->pid() : -1; }
  // SIGTERM and reap now (e.g. to read the shutdown summary in its log).
  void stop() {
    if (process_) process_->stop();
  }

  std::string log() const { return process_ ? process_->log_since_start() : ""; }
  // What a failed test shows of each of its services: the end of the log, after the service
  // stopped (a failure that names no log is then still explained).
  void print_log_tail() const {
    if (!process_) return;
    constexpr size_t kTail = 6000;
    const std::string text = log();
    std::string command = process_->name();
    for (const auto& a : process_->args()) command += " " + a;
    std::cerr << "---- " << command << " (log " << process_->log_path() << ")" << (text.size() > kTail ? ", last part" : "")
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
  std::unique_ptr<ttvla::ChildProcess> process_;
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
