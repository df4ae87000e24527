// SIGINT/SIGTERM handling: the flag, waking every waiter, the poll()-able fd, timeouts and the
// forced exit on a second signal.
#include <gtest/gtest.h>

#include <poll.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <thread>
#include <vector>

#include "ttvla/common/shutdown.h"

using namespace std::chrono_literals;

namespace {

class Shutdown : public ::testing::Test {
 protected:
  void SetUp() override {
    ttvla::install_shutdown_handlers();
    ttvla::reset_shutdown_for_testing();
  }
  void TearDown() override { ttvla::reset_shutdown_for_testing(); }
};

bool fd_readable(int fd) {
  pollfd p{fd, POLLIN, 0};
  return ::poll(&p, 1, 0) == 1 && (p.revents & POLLIN);
}

}  // namespace

TEST_F(Shutdown, NotRequestedInitially) {
  EXPECT_FALSE(ttvla::shutdown_requested());
  EXPECT_EQ(ttvla::shutdown_signal(), 0);
  EXPECT_FALSE(fd_readable(ttvla::shutdown_fd()));
}

TEST_F(Shutdown, SigintSetsTheFlagAndRecordsTheSignal) {
  ASSERT_EQ(::raise(SIGINT), 0);  // the process must survive: the handler is installed
  EXPECT_TRUE(ttvla::shutdown_requested());
  EXPECT_EQ(ttvla::shutdown_signal(), SIGINT);
  EXPECT_TRUE(ttvla::wait_for_shutdown(0ms));
  EXPECT_TRUE(fd_readable(ttvla::shutdown_fd()));
}

TEST_F(Shutdown, SigtermSentWithKillIsHandled) {
  ASSERT_EQ(::kill(::getpid(), SIGTERM), 0);
  EXPECT_TRUE(ttvla::wait_for_shutdown(2s));
  EXPECT_EQ(ttvla::shutdown_signal(), SIGTERM);
}

TEST_F(Shutdown, WaitTimesOutWhenNothingHappens) {
  const auto start = std::chrono::steady_clock::now();
  EXPECT_FALSE(ttvla::wait_for_shutdown(60ms));
  EXPECT_GE(std::chrono::steady_clock::now() - start, 55ms);
}

TEST_F(Shutdown, RequestWakesEveryWaiter) {
  std::atomic<int> woke{0};
  std::vector<std::thread> waiters;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < 4; ++i)
    waiters.emplace_back([&] {
      if (ttvla::wait_for_shutdown(10s)) ++woke;
    });
  std::this_thread::sleep_for(30ms);
  ttvla::request_shutdown();
  for (auto& t : waiters) t.join();
  EXPECT_EQ(woke.load(), 4);
  EXPECT_LT(std::chrono::steady_clock::now() - start, 2s);
  EXPECT_EQ(ttvla::shutdown_signal(), 0);  // requested from code, not by a signal
}

TEST_F(Shutdown, ResetClearsTheRequest) {
  ttvla::request_shutdown();
  ASSERT_TRUE(ttvla::shutdown_requested());
  ttvla::reset_shutdown_for_testing();
  EXPECT_FALSE(ttvla::shutdown_requested());
  EXPECT_FALSE(fd_readable(ttvla::shutdown_fd()));
}

TEST_F(Shutdown, AnExitRequestCarriesItsStatusAndStopsLikeAnyRequest) {
  EXPECT_EQ(ttvla::exit_status(), 0);
  ttvla::request_exit(75);
  EXPECT_TRUE(ttvla::shutdown_requested());
  EXPECT_TRUE(fd_readable(ttvla::shutdown_fd()));
  EXPECT_EQ(ttvla::exit_status(), 75);
  ttvla::reset_shutdown_for_testing();
  EXPECT_EQ(ttvla::exit_status(), 0);
}

TEST_F(Shutdown, SecondSignalEndsTheProcess) {
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // A process that ignores the first request and keeps running.
    ttvla::reset_shutdown_for_testing();
    ::raise(SIGTERM);
    if (!ttvla::shutdown_requested()) ::_exit(3);
    ::raise(SIGTERM);  // must not return: the default action ends the process
    ::_exit(4);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status)) << "exit status " << WEXITSTATUS(status);
  EXPECT_EQ(WTERMSIG(status), SIGTERM);
}
