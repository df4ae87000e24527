// SIGINT/SIGTERM handling: atomic flag + self-pipe. The handler does nothing that is not
// async-signal-safe (atomic store, write(2), sigaction(2), raise(3)).
#include "ttvla/common/shutdown.h"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <mutex>
#include <system_error>

namespace ttvla {

namespace {

std::atomic<bool> g_requested{false};
std::atomic<int> g_signal{0};
// The pipe exists before any handler is installed and is never closed, so the handler can
// always write to it.
int g_pipe[2] = {-1, -1};
std::once_flag g_pipe_once;
std::once_flag g_handlers_once;

static_assert(std::atomic<bool>::is_always_lock_free && std::atomic<int>::is_always_lock_free,
              "the signal handler needs lock-free atomics");

void make_pipe() {
  if (::pipe2(g_pipe, O_CLOEXEC | O_NONBLOCK) != 0)
    throw std::system_error(errno, std::generic_category(), "shutdown: cannot create the self-pipe");
}

void ensure_pipe() { std::call_once(g_pipe_once, make_pipe); }

// The byte stays in the pipe (nobody reads it), so the read end stays readable for every waiter.
void notify_pipe() {
  const char byte = 1;
  const int saved_errno = errno;
  [[maybe_unused]] const ssize_t n = ::write(g_pipe[1], &byte, 1);
  errno = saved_errno;
}

extern "C" void on_shutdown_signal(int signo) {
  if (g_requested.exchange(true)) {
    // Second signal: the process did not stop; let the default action end it.
    struct sigaction dfl {};
    dfl.sa_handler = SIG_DFL;
    sigemptyset(&dfl.sa_mask);
    ::sigaction(signo, &dfl, nullptr);
    ::raise(signo);
    return;
  }
  g_signal.store(signo);
  notify_pipe();
}

void install_handlers() {
  ensure_pipe();
  struct sigaction action {};
  action.sa_handler = on_shutdown_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;  // other code should not see EINTR because of us
  for (int signo : {SIGINT, SIGTERM}) {
    if (::sigaction(signo, &action, nullptr) != 0)
      throw std::system_error(errno, std::generic_category(), "shutdown: cannot install the signal handler");
  }
}

}  // namespace

void install_shutdown_handlers() { std::call_once(g_handlers_once, install_handlers); }

bool shutdown_requested() { return g_requested.load(); }

bool wait_for_shutdown(std::chrono::milliseconds timeout) {
  ensure_pipe();
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!g_requested.load()) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd fd{g_pipe[0], POLLIN, 0};
    const int rc = ::poll(&fd, 1, static_cast<int>(std::min<long long>(left.count(), 1 << 30)));
    if (rc < 0 && errno != EINTR) break;
  }
  return g_requested.load();
}

void request_shutdown() {
  ensure_pipe();
  if (!g_requested.exchange(true)) notify_pipe();
}

int shutdown_signal() { return g_signal.load(); }

namespace {
std::atomic<int> g_exit_status{0};
}  // namespace

void request_exit(int status) {
  g_exit_status.store(status);
  request_shutdown();
}

int exit_status() { return g_exit_status.load(); }

int shutdown_fd() {
  ensure_pipe();
  return g_pipe[0];
}

ShutdownWatch::ShutdownWatch(std::function<void()> on_shutdown)
    : thread_([this, on_shutdown = std::move(on_shutdown)] {
        while (!done_.load())
          if (wait_for_shutdown(std::chrono::milliseconds(100))) return on_shutdown();
      }) {}

ShutdownWatch::~ShutdownWatch() {
  done_.store(true);
  thread_.join();
}

void reset_shutdown_for_testing() {
  ensure_pipe();
  char buffer[64];
  while (::read(g_pipe[0], buffer, sizeof buffer) > 0) {
  }
  g_signal.store(0);
  g_exit_status.store(0);
  g_requested.store(false);
}

}  // namespace ttvla
