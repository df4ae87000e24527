// The learner's join: observations, actions and progress of an episode arrive on separate topics,
// keyed by (episode_id, step), in any order, possibly twice or never. The buffer joins them into
// transitions (o_t, a_t, logp_old, r_t = p_(t+1) - p_t) and hands them out in step order, K at a
// time, for one PPO update each. Model-agnostic: an observation is the caller's handle (the caller
// owns the frames), an action is its tokens and log-probability.
//
// Rules:
//  - transition t is ready when observation t, action t, progress t and progress t+1 are present;
//  - transitions leave in step order from a frontier (the lowest step not yet joined or given up);
//    a missing one is given up (a gap) only once a transition max_lag steps later is ready, so
//    lockstep runs (where at most K - 1 later transitions can be ready) are never cut short when
//    max_lag >= K;
//  - data for a step behind the frontier is a duplicate (already seen) or stale (given up);
//  - at most `capacity` records and ready transitions are held; beyond it the oldest goes first;
//  - one episode at a time; data for another one is rejected (old_episode if it ended here, else
//    unknown_episode: a service seeing that for a new episode can begin it and add again).
// Every rejection and loss has a counter. Not thread-safe: one learner thread owns it.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <set>
#include <vector>

namespace ttvla::learner {

// The caller's reference to a stored observation (e.g. an index into its frame ring).
using ObservationHandle = uint64_t;

struct ObservationPart {
  uint64_t episode_id = 0;
  uint32_t step = 0;
  ObservationHandle handle = 0;
};

struct ActionPart {
  uint64_t episode_id = 0;
  uint32_t step = 0;
  std::vector<uint8_t> tokens;   // one bin per action dimension
  double logp = 0.0;             // log pi_old(tokens | o_step), <= 0
  uint32_t adapter_version = 0;  // adapter the action was sampled with (0 = pretrained)
};

struct ProgressPart {
  uint64_t episode_id = 0;
  uint32_t step = 0;
  double progress = 0.0;  // p_step in [0, 1]
};

struct Transition {
  uint64_t episode_id = 0;
  uint32_t step = 0;
  ObservationHandle observation = 0;
  std::vector<uint8_t> tokens;
  double logp_old = 0.0;
  uint32_t adapter_version = 0;
  double progress = 0.0;       // p_t
  double next_progress = 0.0;  // p_(t+1)
  double reward = 0.0;         // p_(t+1) - p_t
};

// What became of one message.
enum class Verdict : uint8_t {
  accepted,
  duplicate,          // this part of this step was already received (the first copy is kept)
  stale_step,         // behind the frontier and not seen before: its transition was given up
  unknown_episode,    // no episode begun, or an id never begun here
  old_episode,        // an episode that has ended here
  step_out_of_range,  // beyond the episode's horizon
  invalid_progress,   // not finite or outside [0, 1]
  invalid_action,     // logp not finite or > 0, or the wrong number of tokens
};
inline constexpr size_t kVerdictCount = 8;
const char* verdict_name(Verdict v);

struct TransitionBufferConfig {
  size_t batch_size = 8;     // K
  size_t capacity = 1024;    // records + ready transitions held at once (>= batch_size)
  uint32_t max_lag = 16;     // give a missing transition up when one this far ahead is ready; 0 = never
  size_t action_dims = 7;    // tokens per action; 0 = any number
  size_t history = 1024;     // steps behind the frontier remembered to tell duplicates from stale data
  size_t old_episodes = 64;  // ended episode ids remembered (old_episode vs unknown_episode)
};

struct TransitionBufferStats {
  std::array<uint64_t, kVerdictCount> verdicts{};  // messages by verdict
  uint64_t conflicting_duplicates = 0;  // duplicates whose content differs from the first copy
  uint64_t transitions_joined = 0;      // transitions that became ready
  uint64_t transitions_emitted = 0;     // handed out by pop_batch / pop_all
  uint64_t gaps = 0;                    // transitions given up because a part never came (max_lag)
  uint64_t dropped_capacity = 0;        // records or ready transitions dropped for the memory bound
  uint64_t discarded_at_reset = 0;      // records and ready transitions left when an episode ended
  uint64_t episodes = 0;                // episodes begun

  uint64_t count(Verdict v) const { return verdicts[static_cast<size_t>(v)]; }
  uint64_t rejected() const;  // all but accepted and duplicate
};

class TransitionBuffer {
 public:
  // Throws std::invalid_argument on an inconsistent config.
  explicit TransitionBuffer(TransitionBufferConfig config = {});

  // Starts an episode from step 0 with nothing held (per-episode reset); the current one, if any,
  // ends first. horizon > 0 bounds its steps: actions at 0..horizon-1, observations and progress
  // at 0..horizon.
  void begin_episode(uint64_t episode_id, uint32_t horizon = 0);
  // Ends the current episode (its later data is old_episode) and drops what it still holds.
  void end_episode();
  std::optional<uint64_t> episode() const { return episode_; }
  bool is_old_episode(uint64_t episode_id) const;

  Verdict add(const ObservationPart& part);
  Verdict add(const ActionPart& part);
  Verdict add(const ProgressPart& part);

  // Ready transitions waiting to be taken.
  size_t ready() const { return ready_.size(); }
  bool batch_ready() const { return ready_.size() >= config_.batch_size; }
  // Replaces `out` with the next K ready transitions in step order; false (and `out` untouched)
  // while fewer are ready.
  bool pop_batch(std::vector<Transition>& out);
  // Replaces `out` with all ready transitions (the short last batch of an episode); returns how many.
  size_t pop_all(std::vector<Transition>& out);

  // The lowest step whose transition is neither handed to the ready queue nor given up.
  uint32_t frontier() const { return static_cast<uint32_t>(frontier_); }
  // Records plus ready transitions: never above capacity after an add returns.
  size_t held() const { return records_.size() + ready_.size(); }
  const TransitionBufferConfig& config() const { return config_; }
  const TransitionBufferStats& stats() const { return stats_; }

 private:
  enum Part : uint8_t { kObservation = 1, kAction = 2, kProgress = 4, kAll = 7 };
  struct Record {
    uint8_t parts = 0;
    ObservationHandle observation = 0;
    std::vector<uint8_t> tokens;
    double logp = 0.0;
    uint32_t adapter_version = 0;
    double progress = 0.0;
  };
  struct Seen {  // what a step behind the frontier had received
    uint64_t step = UINT64_MAX;
    uint8_t parts = 0;
  };

  // Common checks for a part of `kind` at (episode_id, step); accepted means go on.
  Verdict screen(uint64_t episode_id, uint32_t step, Part kind, uint32_t max_step);
  Verdict finish(Verdict v);
  void note_changed(uint64_t step);
  bool joinable(uint64_t step) const;
  const Record* held_record(uint64_t step) const;
  void retire(uint64_t step);  // forget the record at step (if any), remembering what it had
  void retire_below(uint64_t end);  // retire every record before `end`
  void advance();
  void enforce_capacity();
  void clear_episode();

  TransitionBufferConfig config_;
  std::optional<uint64_t> episode_;
  uint32_t horizon_ = 0;
  uint64_t frontier_ = 0;
  std::map<uint64_t, Record> records_;  // steps >= frontier_
  std::set<uint64_t> joinable_;         // steps >= frontier_ whose transition is complete
  std::deque<Transition> ready_;
  std::vector<Seen> history_;           // ring indexed by step % history
  std::deque<uint64_t> old_episodes_;
  TransitionBufferStats stats_;
};

}  // namespace ttvla::learner
