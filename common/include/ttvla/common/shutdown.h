// Clean shutdown on SIGINT / SIGTERM for every ttvla process. The signal handler only sets an
// atomic flag and writes one byte to a self-pipe (both async-signal-safe); everything else
// happens in normal threads that poll shutdown_requested() or block in wait_for_shutdown().
// A second signal while shutting down restores the default action and re-raises it, so a
// double Ctrl-C always ends a stuck process.
//
//   ttvla::install_shutdown_handlers();
//   while (!ttvla::shutdown_requested()) { ... }
//   // or: ttvla::wait_for_shutdown(std::chrono::seconds(1)) in a waiting thread
//   // or, for a node that runs until stopped:
//   ttvla::ShutdownWatch watch([&] { node.stop(); });
//   node.run();
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <thread>

namespace ttvla {

// Installs the SIGINT and SIGTERM handlers (once; later calls do nothing). Throws
// std::system_error when the self-pipe or the handlers cannot be set up.
void install_shutdown_handlers();

// True once a handled signal arrived or request_shutdown() was called.
bool shutdown_requested();

// Blocks until shutdown is requested or `timeout` passes; returns shutdown_requested().
// Any number of threads may wait at the same time; all of them wake up.
bool wait_for_shutdown(std::chrono::milliseconds timeout);

// Requests shutdown from code (an episode command, a test); wakes all waiters.
void request_shutdown();

// The signal that requested shutdown (SIGINT, SIGTERM), or 0 (none, or request_shutdown()).
int shutdown_signal();

// Requests shutdown so that the process exits with `status` (its main returns exit_status()):
// for a fault that only a new process mends, which its supervisor then starts.
void request_exit(int status);
int exit_status();  // 0 unless request_exit() was called

// A file descriptor that becomes readable when shutdown is requested, for poll()/epoll loops.
// Never read from it. Valid after install_shutdown_handlers() (or any other call here).
int shutdown_fd();

// Clears the request so that one process can exercise shutdown more than once (tests only).
void reset_shutdown_for_testing();

// Runs `on_shutdown` once, on a thread of its own, when shutdown is requested while the watch
// lives: a service's main stops its node this way, so the node itself knows nothing of signals.
class ShutdownWatch {
 public:
  explicit ShutdownWatch(std::function<void()> on_shutdown);
  ~ShutdownWatch();  // joins within about 100 ms
  ShutdownWatch(const ShutdownWatch&) = delete;
  ShutdownWatch& operator=(const ShutdownWatch&) = delete;

 private:
  std::atomic<bool> done_{false};
  std::thread thread_;
};

}  // namespace ttvla
