// ChildProcess, the project's one launcher: exit codes and signals, logs since the latest start,
// the launch environment, PATH lookup, and stopping what outlives its owner.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "ttvla/common/process.h"

using namespace ttvla;
using namespace std::chrono_literals;

namespace {

std::string temp_log(const std::string& name) {
  return (std::filesystem::temp_directory_path() / (name + "-" + std::to_string(getpid()) + ".log")).string();
}

}  // namespace

TEST(ChildProcess, ReportsTheExitCodeAndAStopBySignal) {
  ChildProcess ok("/bin/sh", {"-c", "exit 3"});
  EXPECT_EQ(ok.wait_exit(10s), 3);
  EXPECT_EQ(ok.exit_description(), "exited with status 3");

  ChildProcess sleeper("/bin/sleep", {"30"});
  EXPECT_TRUE(sleeper.running());
  EXPECT_FALSE(sleeper.wait_exit(50ms).has_value());
  sleeper.stop();
  EXPECT_FALSE(sleeper.running());
  EXPECT_EQ(sleeper.exit_code(), 128 + SIGTERM);
}

TEST(ChildProcess, TheLogHoldsWhatTheLatestStartWrote) {
  const std::string log = temp_log("ttvla-process-log");
  std::filesystem::remove(log);
  LaunchOptions launch;
  launch.log_path = log;
  ChildProcess child("/bin/sh", {"-c", "echo out; echo err >&2"}, launch);
  ASSERT_EQ(child.wait_exit(10s), 0);
  EXPECT_TRUE(child.log_contains("out"));
  EXPECT_TRUE(child.log_contains("err"));
  child.restart();
  ASSERT_EQ(child.wait_exit(10s), 0);
  EXPECT_EQ(child.log_since_start(), "out\nerr\n");  // appended to, read from the restart on
  EXPECT_EQ(child.restarts(), 1);
  std::filesystem::remove(log);
}

TEST(ChildProcess, TheLaunchEnvironmentAddsReplacesAndRemovesVariables) {
  setenv("TTVLA_PROCESS_TEST_KEEP", "kept", 1);
  setenv("TTVLA_PROCESS_TEST_DROP", "dropped", 1);
  const std::string log = temp_log("ttvla-process-env");
  LaunchOptions launch;
  launch.log_path = log;
  launch.truncate_log = true;
  launch.env = {"TTVLA_PROCESS_TEST_NEW=new", "TTVLA_PROCESS_TEST_DROP"};
  ChildProcess child("/bin/sh",
                     {"-c", "echo \"$TTVLA_PROCESS_TEST_KEEP,$TTVLA_PROCESS_TEST_NEW,${TTVLA_PROCESS_TEST_DROP-unset}\""},
                     launch);
  ASSERT_EQ(child.wait_exit(10s), 0);
  EXPECT_EQ(child.log_since_start(), "kept,new,unset\n");
  std::filesystem::remove(log);
}

TEST(ChildProcess, FindsABareNameOnThePathOnlyWhenAsked) {
  EXPECT_THROW(ChildProcess("true", {}), std::runtime_error);
  LaunchOptions launch;
  launch.search_path = true;
  ChildProcess child("true", {}, launch);
  EXPECT_EQ(child.wait_exit(10s), 0);
}

TEST(ChildProcess, GoingOutOfScopeStopsTheProcess) {
  pid_t pid = -1;
  {
    ChildProcess sleeper("/bin/sleep", {"30"});
    pid = sleeper.pid();
    ASSERT_GT(pid, 0);
  }
  EXPECT_NE(kill(pid, 0), 0);  // reaped: no such process
}
