// The learner's join of observations, actions and progress: ordering, reordering, duplicates,
// gaps, the memory bound, batches, episodes and rejected input.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <stdexcept>
#include <vector>

#include "ttvla/common/rng.h"
#include "ttvla/learner/transition_buffer.h"

using namespace ttvla::learner;

namespace {

constexpr uint64_t kEpisode = 42;

ObservationPart obs(uint32_t step, uint64_t episode = kEpisode) { return {episode, step, 1000 + step}; }
ActionPart action(uint32_t step, uint64_t episode = kEpisode) {
  ActionPart a;
  a.episode_id = episode;
  a.step = step;
  a.tokens = {uint8_t(step), 1, 2, 3, 4, 5, uint8_t(255 - step)};
  a.logp = -40.0 - step;
  a.adapter_version = step / 8;
  return a;
}
double progress_at(uint32_t step) { return std::min(1.0, 0.05 * step + 0.01 * (step % 3)); }
ProgressPart progress(uint32_t step, uint64_t episode = kEpisode) { return {episode, step, progress_at(step)}; }

// All three parts of `step`, in order.
void feed(TransitionBuffer& buf, uint32_t step) {
  EXPECT_EQ(buf.add(obs(step)), Verdict::accepted);
  EXPECT_EQ(buf.add(action(step)), Verdict::accepted);
  EXPECT_EQ(buf.add(progress(step)), Verdict::accepted);
}

void expect_transition(const Transition& t, uint32_t step) {
  EXPECT_EQ(t.episode_id, kEpisode);
  EXPECT_EQ(t.step, step);
  EXPECT_EQ(t.observation, 1000u + step);
  EXPECT_EQ(t.tokens, action(step).tokens);
  EXPECT_EQ(t.logp_old, action(step).logp);
  EXPECT_EQ(t.adapter_version, step / 8);
  EXPECT_EQ(t.progress, progress_at(step));
  EXPECT_EQ(t.next_progress, progress_at(step + 1));
  EXPECT_DOUBLE_EQ(t.reward, progress_at(step + 1) - progress_at(step));
}

TransitionBufferConfig config(size_t k = 8, uint32_t max_lag = 16, size_t capacity = 1024) {
  TransitionBufferConfig c;
  c.batch_size = k;
  c.max_lag = max_lag;
  c.capacity = capacity;
  return c;
}

}  // namespace

TEST(TransitionBuffer, JoinsStepsIntoTransitionsWithTheProgressDifferenceAsReward) {
  TransitionBuffer buf(config());
  buf.begin_episode(kEpisode, 160);
  std::vector<Transition> batch;
  for (uint32_t s = 0; s < 8; ++s) feed(buf, s);
  // Transition 7 needs p_8.
  EXPECT_EQ(buf.ready(), 7u);
  EXPECT_FALSE(buf.pop_batch(batch));
  EXPECT_EQ(buf.add(progress(8)), Verdict::accepted);
  ASSERT_TRUE(buf.pop_batch(batch));
  ASSERT_EQ(batch.size(), 8u);
  for (uint32_t s = 0; s < 8; ++s) expect_transition(batch[s], s);
  EXPECT_EQ(buf.frontier(), 8u);
  EXPECT_EQ(buf.stats().transitions_joined, 8u);
  EXPECT_EQ(buf.stats().transitions_emitted, 8u);
  EXPECT_EQ(buf.stats().count(Verdict::accepted), 25u);
}

namespace {

using AddPart = std::function<Verdict(TransitionBuffer&)>;

// Every part of steps [first, last], as calls to make in any order.
std::vector<AddPart> parts_of(uint32_t first, uint32_t last) {
  std::vector<AddPart> parts;
  for (uint32_t s = first; s <= last; ++s) {
    parts.push_back([s](TransitionBuffer& b) { return b.add(obs(s)); });
    parts.push_back([s](TransitionBuffer& b) { return b.add(action(s)); });
    parts.push_back([s](TransitionBuffer& b) { return b.add(progress(s)); });
  }
  return parts;
}

void expect_two_batches(TransitionBuffer& buf, uint64_t seed) {
  std::vector<Transition> batch;
  for (uint32_t first : {0u, 8u}) {
    ASSERT_TRUE(buf.pop_batch(batch)) << "seed " << seed;
    for (uint32_t i = 0; i < 8; ++i) expect_transition(batch[i], first + i);
  }
  EXPECT_EQ(buf.ready(), 1u);  // transition 16
  EXPECT_EQ(buf.stats().gaps, 0u);
}

}  // namespace

TEST(TransitionBuffer, AnyOrderGivesTheSameTransitionsWithoutALagBound) {
  // Every part of steps 0..16 plus p_17 in a random order: batches of steps 0..7 and 8..15.
  std::vector<AddPart> parts = parts_of(0, 16);
  parts.push_back([](TransitionBuffer& b) { return b.add(progress(17)); });
  for (uint64_t seed = 0; seed < 20; ++seed) {
    ttvla::Rng rng(seed);
    rng.shuffle(parts);
    TransitionBuffer buf(config(8, 0));
    buf.begin_episode(kEpisode);
    for (auto& add : parts) EXPECT_EQ(add(buf), Verdict::accepted);
    expect_two_batches(buf, seed);
  }
}

TEST(TransitionBuffer, ReorderingWithinTheLagIsToleratedWithoutGaps) {
  // Blocks of 8 steps, each block's parts shuffled, with max_lag 16: nothing is given up.
  for (uint64_t seed = 0; seed < 20; ++seed) {
    ttvla::Rng rng(seed);
    TransitionBuffer buf(config(8, 16));
    buf.begin_episode(kEpisode);
    for (uint32_t first : {0u, 8u, 16u}) {
      std::vector<AddPart> block = parts_of(first, first + 7);
      if (first == 16) block = parts_of(16, 17);
      rng.shuffle(block);
      for (auto& add : block) EXPECT_EQ(add(buf), Verdict::accepted);
    }
    expect_two_batches(buf, seed);
  }
}

TEST(TransitionBuffer, DuplicatesAreCountedAndTheFirstCopyKept) {
  TransitionBuffer buf(config(2));
  buf.begin_episode(kEpisode);
  feed(buf, 0);
  EXPECT_EQ(buf.add(obs(0)), Verdict::duplicate);
  ObservationPart other = obs(0);
  other.handle = 7;
  EXPECT_EQ(buf.add(other), Verdict::duplicate);
  EXPECT_EQ(buf.stats().conflicting_duplicates, 1u);
  feed(buf, 1);
  EXPECT_EQ(buf.add(progress(2)), Verdict::accepted);
  // Steps 0 and 1 have left the buffer: their parts are still recognised as duplicates.
  EXPECT_EQ(buf.frontier(), 2u);
  EXPECT_EQ(buf.add(action(1)), Verdict::duplicate);
  EXPECT_EQ(buf.add(progress(2)), Verdict::duplicate);
  std::vector<Transition> batch;
  ASSERT_TRUE(buf.pop_batch(batch));
  expect_transition(batch[0], 0);  // handle 1000, not 7
  expect_transition(batch[1], 1);
  EXPECT_EQ(buf.stats().count(Verdict::duplicate), 4u);
  EXPECT_EQ(buf.stats().rejected(), 0u);
}

TEST(TransitionBuffer, AGapWaitsUntilATransitionMaxLagStepsLaterIsReady) {
  TransitionBuffer buf(config(4, 6));
  buf.begin_episode(kEpisode);
  for (uint32_t s = 0; s <= 12; ++s) {
    EXPECT_EQ(buf.add(obs(s)), Verdict::accepted);
    if (s != 2) {  // action 2 is lost
      EXPECT_EQ(buf.add(action(s)), Verdict::accepted);
    }
    EXPECT_EQ(buf.add(progress(s)), Verdict::accepted);
    // Transitions 0 and 1 pass; 3.. wait behind the gap until transition 8 (= 2 + 6) is ready.
    if (s >= 2 && s <= 8) {
      EXPECT_EQ(buf.frontier(), 2u) << "after step " << s;
    }
  }
  EXPECT_EQ(buf.stats().gaps, 1u);
  EXPECT_EQ(buf.frontier(), 12u);
  std::vector<Transition> batch;
  ASSERT_TRUE(buf.pop_batch(batch));
  const uint32_t expected_steps[] = {0, 1, 3, 4};
  for (int i = 0; i < 4; ++i) expect_transition(batch[i], expected_steps[i]);
  ASSERT_TRUE(buf.pop_batch(batch));
  EXPECT_EQ(batch[0].step, 5u);
  // The lost action turns up late: its transition was given up.
  EXPECT_EQ(buf.add(action(2)), Verdict::stale_step);
  EXPECT_EQ(buf.stats().count(Verdict::stale_step), 1u);
}

TEST(TransitionBuffer, RecordlessStepsAreSkippedTogether) {
  // Nothing at all arrives for steps 0..4 (e.g. the learner joined late).
  TransitionBuffer buf(config(2, 3));
  buf.begin_episode(kEpisode);
  for (uint32_t s = 5; s <= 9; ++s) feed(buf, s);
  EXPECT_EQ(buf.stats().gaps, 5u);
  EXPECT_EQ(buf.frontier(), 9u);
  std::vector<Transition> batch;
  ASSERT_TRUE(buf.pop_batch(batch));
  expect_transition(batch[0], 5);
  expect_transition(batch[1], 6);
}

TEST(TransitionBuffer, LockstepIsNeverCutShortWhenMaxLagIsAtLeastK) {
  // In lockstep the sim can run to the end of a block (K - 1 steps ahead) while a progress message
  // is late; the late message must still complete the block.
  TransitionBuffer buf(config(8, 8));
  buf.begin_episode(kEpisode);
  for (uint32_t s = 0; s <= 8; ++s) {
    EXPECT_EQ(buf.add(obs(s)), Verdict::accepted);
    if (s < 8) {
      EXPECT_EQ(buf.add(action(s)), Verdict::accepted);
    }
    if (s != 1) {
      EXPECT_EQ(buf.add(progress(s)), Verdict::accepted);
    }
  }
  EXPECT_EQ(buf.ready(), 0u);
  EXPECT_EQ(buf.add(progress(1)), Verdict::accepted);
  std::vector<Transition> batch;
  ASSERT_TRUE(buf.pop_batch(batch));
  for (uint32_t s = 0; s < 8; ++s) expect_transition(batch[s], s);
  EXPECT_EQ(buf.stats().gaps, 0u);
}

TEST(TransitionBuffer, MaxLagZeroNeverGivesUp) {
  TransitionBuffer buf(config(2, 0));
  buf.begin_episode(kEpisode);
  EXPECT_EQ(buf.add(action(0)), Verdict::accepted);
  EXPECT_EQ(buf.add(progress(0)), Verdict::accepted);
  for (uint32_t s = 1; s < 50; ++s) feed(buf, s);
  EXPECT_EQ(buf.ready(), 0u);
  EXPECT_EQ(buf.add(obs(0)), Verdict::accepted);  // the late observation completes everything
  EXPECT_EQ(buf.ready(), 49u);
  EXPECT_EQ(buf.stats().gaps, 0u);
}

TEST(TransitionBuffer, MemoryIsBoundedAndTheOldestReadyTransitionsGoFirst) {
  TransitionBuffer buf(config(2, 16, 6));
  buf.begin_episode(kEpisode);
  for (uint32_t s = 0; s < 20; ++s) {
    feed(buf, s);
    EXPECT_LE(buf.held(), 6u);
  }
  // Held: record 19 (waiting for p_20) and 5 ready transitions, the newest ones.
  EXPECT_EQ(buf.ready(), 5u);
  EXPECT_EQ(buf.stats().dropped_capacity, 19u - 5u);
  std::vector<Transition> all;
  EXPECT_EQ(buf.pop_all(all), 5u);
  for (uint32_t i = 0; i < 5; ++i) expect_transition(all[i], 14 + i);
}

TEST(TransitionBuffer, MemoryIsBoundedBehindAStalledFrontier) {
  // With max_lag 0 a missing observation stalls the frontier; records pile up to the capacity,
  // then the oldest goes (and the frontier with it).
  TransitionBuffer buf(config(2, 0, 8));
  buf.begin_episode(kEpisode);
  EXPECT_EQ(buf.add(action(0)), Verdict::accepted);
  EXPECT_EQ(buf.add(progress(0)), Verdict::accepted);
  for (uint32_t s = 1; s < 8; ++s) feed(buf, s);
  EXPECT_EQ(buf.held(), 8u);
  EXPECT_EQ(buf.ready(), 0u);
  feed(buf, 8);  // one record too many: record 0 is dropped and transitions 1..7 flow
  EXPECT_LE(buf.held(), 8u);
  EXPECT_EQ(buf.stats().dropped_capacity, 1u);
  EXPECT_EQ(buf.ready(), 7u);
  std::vector<Transition> batch;
  ASSERT_TRUE(buf.pop_batch(batch));
  expect_transition(batch[0], 1);
  EXPECT_EQ(buf.add(obs(0)), Verdict::stale_step);
}

TEST(TransitionBuffer, EpisodesResetAndForeignDataIsRejectedWithAReason) {
  TransitionBuffer buf(config());
  EXPECT_EQ(buf.add(obs(0)), Verdict::unknown_episode);  // nothing begun yet
  buf.begin_episode(kEpisode);
  for (uint32_t s = 0; s < 5; ++s) feed(buf, s);
  EXPECT_EQ(buf.add(obs(0, 99)), Verdict::unknown_episode);
  EXPECT_FALSE(buf.is_old_episode(99));

  buf.begin_episode(43);
  EXPECT_EQ(buf.episode(), 43u);
  EXPECT_EQ(buf.held(), 0u);
  EXPECT_EQ(buf.frontier(), 0u);
  EXPECT_EQ(buf.stats().discarded_at_reset, 5u);  // 4 ready transitions and record 4
  EXPECT_TRUE(buf.is_old_episode(kEpisode));
  EXPECT_EQ(buf.add(progress(5)), Verdict::old_episode);
  EXPECT_EQ(buf.add(obs(0, 43)), Verdict::accepted);  // step 0 again, in the new episode

  buf.end_episode();
  EXPECT_FALSE(buf.episode().has_value());
  EXPECT_EQ(buf.add(obs(1, 43)), Verdict::old_episode);
  EXPECT_EQ(buf.stats().count(Verdict::old_episode), 2u);
  EXPECT_EQ(buf.stats().count(Verdict::unknown_episode), 2u);
  EXPECT_EQ(buf.stats().episodes, 2u);
}

TEST(TransitionBuffer, InvalidValuesAndStepsBeyondTheHorizonAreRejected) {
  TransitionBufferConfig c = config();
  c.action_dims = 7;
  TransitionBuffer buf(c);
  buf.begin_episode(kEpisode, 10);
  for (double p : {std::nan(""), -0.1, 1.5, std::numeric_limits<double>::infinity()}) {
    EXPECT_EQ(buf.add(ProgressPart{kEpisode, 3, p}), Verdict::invalid_progress) << p;
  }
  ActionPart a = action(3);
  a.logp = std::nan("");
  EXPECT_EQ(buf.add(a), Verdict::invalid_action);
  a.logp = 0.5;  // a log-probability above 0
  EXPECT_EQ(buf.add(a), Verdict::invalid_action);
  a = action(3);
  a.tokens.pop_back();
  EXPECT_EQ(buf.add(a), Verdict::invalid_action);
  EXPECT_EQ(buf.add(ProgressPart{7, 3, std::nan("")}), Verdict::unknown_episode);  // foreign first

  EXPECT_EQ(buf.add(obs(10)), Verdict::accepted);       // the final observation
  EXPECT_EQ(buf.add(progress(10)), Verdict::accepted);  // and its progress
  EXPECT_EQ(buf.add(action(10)), Verdict::step_out_of_range);
  EXPECT_EQ(buf.add(obs(11)), Verdict::step_out_of_range);
  EXPECT_EQ(buf.stats().count(Verdict::invalid_progress), 4u);
  EXPECT_EQ(buf.stats().count(Verdict::invalid_action), 3u);
  EXPECT_EQ(buf.stats().count(Verdict::step_out_of_range), 2u);
  EXPECT_EQ(buf.stats().rejected(), 10u);
  EXPECT_EQ(buf.held(), 1u);  // only record 10
  EXPECT_STREQ(verdict_name(Verdict::invalid_progress), "invalid_progress");
}

TEST(TransitionBuffer, AWholeEpisodeGivesHorizonOverKBatches) {
  TransitionBuffer buf(config(16));
  buf.begin_episode(kEpisode, 40);
  std::vector<Transition> batch;
  int batches = 0;
  for (uint32_t s = 0; s <= 40; ++s) {
    EXPECT_EQ(buf.add(obs(s)), Verdict::accepted);
    if (s < 40) {
      EXPECT_EQ(buf.add(action(s)), Verdict::accepted);
    }
    EXPECT_EQ(buf.add(progress(s)), Verdict::accepted);
    while (buf.pop_batch(batch)) {
      EXPECT_EQ(batch.front().step, 16u * batches);
      ++batches;
    }
  }
  EXPECT_EQ(batches, 2);
  EXPECT_EQ(buf.pop_all(batch), 8u);  // the short last batch: steps 32..39
  EXPECT_EQ(batch.front().step, 32u);
  EXPECT_EQ(batch.back().step, 39u);
  EXPECT_EQ(buf.held(), 1u);  // the final observation's record
}

TEST(TransitionBuffer, RejectsAnInconsistentConfig) {
  EXPECT_THROW(TransitionBuffer{config(0)}, std::invalid_argument);
  EXPECT_THROW(TransitionBuffer{config(8, 16, 4)}, std::invalid_argument);
  TransitionBufferConfig c = config();
  c.history = 0;
  EXPECT_THROW(TransitionBuffer{c}, std::invalid_argument);
}
