// The warm-up verdict names the suspect service for each way the loop can be incomplete; the
// update log hands each episode its own lines, waits for a line still being written, and skips
// what is not JSON.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>

#include "ttvla/orchestrator/update_log.h"
#include "ttvla/orchestrator/warmup.h"

using namespace ttvla::orchestrator;
using namespace std::chrono_literals;

namespace {

EpisodeRecord warmup(bool finished, const std::string& reason, int scored, int horizon) {
  EpisodeRecord r;
  r.finished = finished;
  r.reason = reason;
  r.progress.assign(static_cast<size_t>(horizon + 1), -1.0f);
  for (int i = 0; i < scored; ++i) r.progress[static_cast<size_t>(i)] = 0.1f;
  return r;
}

}  // namespace

TEST(WarmupShortfall, NamesTheSuspectOfEachIncompleteLoop) {
  const ActionsSeen adapted{.count = 9, .newest_adapter = 1, .last_step = 8};
  EXPECT_EQ(warmup_shortfall(warmup(false, "a policy did not join within 60 s", 0, 9), 9, {}).suspect,
            WarmupSuspect::policy);
  EXPECT_EQ(warmup_shortfall(warmup(false, "no final status", 0, 9), 9, {}).suspect, WarmupSuspect::none);
  const auto unscored = warmup_shortfall(warmup(true, "horizon", 7, 9), 9, adapted);
  EXPECT_EQ(unscored.suspect, WarmupSuspect::reward);
  EXPECT_EQ(unscored.why, "progress came for 7 of its 10 observations");
  EXPECT_EQ(warmup_shortfall(warmup(true, "horizon", 10, 9), 9, {}).suspect, WarmupSuspect::none);  // none heard
  const ActionsSeen base_only{.count = 9, .newest_adapter = 0, .last_step = 8};
  EXPECT_EQ(warmup_shortfall(warmup(true, "horizon", 10, 9), 9, base_only).suspect, WarmupSuspect::learner);
  EXPECT_TRUE(warmup_shortfall(warmup(true, "horizon", 10, 9), 9, adapted).why.empty());
  // A policy that adapts itself (no learner of this run): every observation scored is enough.
  EXPECT_TRUE(warmup_shortfall(warmup(true, "horizon", 10, 9), 9, base_only, false).why.empty());
}

TEST(UpdateLog, HandsEachEpisodeItsOwnLinesAndWaitsForAPartialOne) {
  const auto path = std::filesystem::temp_directory_path() / ("ttvla-updates-" + std::to_string(getpid()) + ".jsonl");
  {
    std::ofstream out(path, std::ios::trunc);
    out << "{\"episode_id\": 1, \"version\": 1}\n{\"episode_id\": 2, \"version\": 1}\nnot json\n"
        << "{\"episode_id\": 1, \"ver";  // still being written
  }
  UpdateLog log(path.string());
  const auto first = log.take(1, 2, 20ms);  // the second line of episode 1 is not complete yet
  ASSERT_EQ(first.size(), 1u);
  EXPECT_EQ(first[0]["version"], 1);
  { std::ofstream(path, std::ios::app) << "sion\": 2}\n"; }
  const auto rest = log.take(1, 1, 1000ms);
  ASSERT_EQ(rest.size(), 1u);
  EXPECT_EQ(rest[0]["version"], 2);
  EXPECT_TRUE(log.take(2, 0, 0ms).empty());  // episode 2's line was read past already
  std::filesystem::remove(path);
}
