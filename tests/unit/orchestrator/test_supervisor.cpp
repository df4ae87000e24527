// The supervisor: a service that dies before the episodes start is an error that names it; after,
// it is restarted (talking UDP only) up to its bound; readiness is the service's own ready line.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "ttvla/orchestrator/supervisor.h"

using namespace ttvla::orchestrator;
using namespace std::chrono_literals;

namespace {

std::string log_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / (name + "-" + std::to_string(getpid()) + ".log")).string();
}

void wait_until_exited(ttvla::ChildProcess& p) { ASSERT_TRUE(p.wait_exit(10s).has_value()); }

}  // namespace

TEST(Supervisor, ADeathBeforeTheEpisodesStartIsAnErrorNamingTheService) {
  Supervisor services("/bin", 3);
  auto& sh = services.start(Supervisor::Scope::run, "sh", {"-c", "exit 2"}, log_path("ttvla-sup-early"));
  wait_until_exited(sh);
  try {
    services.restart_dead();
    FAIL() << "a service that could not start was restarted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("sh exited with status 2"), std::string::npos) << e.what();
  }
}

TEST(Supervisor, RestartsADeadServiceUpToItsBoundTalkingUdpOnly) {
  const std::string log = log_path("ttvla-sup-restart");
  std::filesystem::remove(log);
  Supervisor services("/bin", 1);
  auto& sh = services.start(Supervisor::Scope::arm, "sh", {"-c", "echo profile=$TTVLA_PARTICIPANT_PROFILE; exit 1"}, log);
  services.episodes_started();
  wait_until_exited(sh);
  EXPECT_EQ(services.restart_dead(), "sh");
  wait_until_exited(sh);
  EXPECT_TRUE(sh.log_contains("profile=ttvla_participant_udp"));
  EXPECT_THROW(services.restart_dead(), std::runtime_error);  // its one restart is used up
  services.end_arm();
  EXPECT_TRUE(services.empty(Supervisor::Scope::arm));
  EXPECT_EQ(services.restart_dead(), "");
  std::filesystem::remove(log);
}

TEST(Supervisor, AScopeIsReadyOnceEachServiceLoggedItsReadyLine) {
  Supervisor services("/bin", 0);
  services.start(Supervisor::Scope::run, "sh", {"-c", std::string("sleep 0.2; echo ") + kReadyLine + " 7; sleep 30"},
                 log_path("ttvla-sup-ready"));
  EXPECT_FALSE(services.ready(Supervisor::Scope::run));
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while (!services.ready(Supervisor::Scope::run) && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(20ms);
  EXPECT_TRUE(services.ready(Supervisor::Scope::run));
  EXPECT_NE(services.find("sh"), nullptr);
  EXPECT_EQ(services.find("ttvla-learner"), nullptr);
}

TEST(Supervisor, AFailedServiceIsDescribedWithTheReasonFromItsOwnLog) {
  EXPECT_EQ(last_error("07:00:00.001 info [ttvla-inference] loading\n"
                       "07:00:00.002 error [ttvla-inference] tensor 'conv3.weight': data_offsets out of range\n"),
            "tensor 'conv3.weight': data_offsets out of range");
  EXPECT_EQ(last_error("ttvla: error: --trials must be > 0\n"), "--trials must be > 0");
  EXPECT_EQ(last_error("07:00:00.001 warning [ttvla-sim] slow step\n"), "");
  Supervisor services("/bin", 0);
  auto& sh = services.start(Supervisor::Scope::run, "sh",
                            {"-c", "echo '07:00:00.002 error [sh] weights file truncated'; exit 2"},
                            log_path("ttvla-sup-reason"));
  wait_until_exited(sh);
  EXPECT_EQ(describe_exit(sh).rfind("sh exited with status 2: weights file truncated (log: ", 0), 0u) << describe_exit(sh);
}
