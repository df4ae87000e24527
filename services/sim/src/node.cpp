// SimNode: the cell's episode protocol on DDS (see node.h): commands, the join wait, lockstep
// and realtime stepping, statuses.
#include "ttvla/sim_node/node.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <deque>
#include <set>
#include <thread>

#include "ttvla/bridge/conversions.h"
#include "ttvla/common/text.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/waiter.h"
#include "ttvla/sim/env.h"

namespace ttvla::nodes {

namespace {
using Clock = std::chrono::steady_clock;
}  // namespace

struct SimNode::Impl {
  Impl(dds::Participant& participant, const sim::Catalog& catalog, const sim::TaskSuite& suite, SimOptions options)
      : options_(options),
        env_(catalog, suite),
        participant_(participant),
        observations_(participant_),
        states_(participant_),
        statuses_(participant_),
        commands_(participant_),
        actions_(participant_) {
    observations_.attach(waiter_);
    states_.attach(waiter_);
    commands_.attach(waiter_);
    actions_.attach(waiter_);
  }

  bool stopping() const { return stop_requested_.load(); }

  void run() {
    spdlog::info("ready on domain {} (partition '{}')", participant_.domain_id(), participant_.partition());
    msg::EpisodeCommand command;
    while (!stopping()) {
      const uint64_t seen = waiter_.count();
      if (!deferred_.empty()) {
        command = deferred_.front();
        deferred_.pop_front();
      } else if (!commands_.try_take(command)) {
        waiter_.wait(seen, std::chrono::seconds(1));
        continue;
      }
      if (command.kind() != msg::START) continue;  // STOP outside an episode: nothing to stop
      // EpisodeCommand is TRANSIENT_LOCAL: a restarted reader sees the last command again.
      if (!finished_.insert(command.episode_id()).second) continue;
      ++episodes_;
      run_episode(command);
    }
    spdlog::info("shutting down: {} episodes run, {} stale and {} rejected actions", finished_.size(),
                 stale_actions_.load(), actions_.reject_count());
  }

  void publish_status(const msg::EpisodeCommand& c, msg::EpisodeState state, uint32_t step, bool success,
                      const std::string& reason) {
    msg::EpisodeStatus s = dds::make_sample<msg::EpisodeStatus>();
    s.episode_id(c.episode_id());
    s.suite(c.suite());
    s.task(c.task());
    s.seed(c.seed());
    s.state(state);
    s.step(step);
    s.success(success);
    s.reason(reason.substr(0, 255));
    if (!statuses_.write(s)) spdlog::error("episode {}: could not publish its status", c.episode_id());
  }

  void publish_observation(uint64_t episode_id, uint32_t step) {
    const uint64_t stamp_ns = bridge::monotonic_ns();
    msg::Observation& o = observations_.sample();
    bridge::fill_observation(env_, episode_id, step, stamp_ns, o);
    if (!observations_.write(o)) spdlog::error("episode {} step {}: observation not published", episode_id, step);
    msg::SimState& s = states_.sample();
    bridge::fill_sim_state(env_, episode_id, step, stamp_ns, s);
    if (!states_.write(s)) spdlog::error("episode {} step {}: sim state not published", episode_id, step);
  }

  // A STOP for this episode arrived (checked between steps and while waiting for an action).
  // Other commands (the next episode's START) are kept for the main loop.
  bool stop_requested(uint64_t episode_id) {
    msg::EpisodeCommand c;
    bool stop = false;
    while (commands_.try_take(c)) {
      if (c.kind() == msg::STOP && c.episode_id() == episode_id)
        stop = true;
      else if (c.kind() == msg::START)
        deferred_.push_back(c);
    }
    return stop;
  }

  // Lockstep needs a policy: one participant whose writer of actions our reader has matched and
  // whose reader of observations or sim states our writers have matched. Counting the two apart
  // is not enough: a test's or a reward service's reader of observations would stand in for the
  // policy's reader of sim states, and the first state would be written before our writer knew
  // the policy. Either mode waits for the `observers` readers of observations, which would
  // otherwise miss the first frames (a reader that has matched our writer may not yet be matched
  // by it).
  bool wait_for_readers(bool lockstep) {
    const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                             std::chrono::duration<double>(options_.join_timeout_s));
    auto policy_matched = [&] {
      const auto readers_of_observations = observations_.matched_participants();
      const auto readers_of_states = states_.matched_participants();
      auto has = [](const std::vector<dds::GuidPrefix>& v, const dds::GuidPrefix& p) {
        return std::find(v.begin(), v.end(), p) != v.end();
      };
      for (const dds::GuidPrefix& policy : actions_.matched_participants())
        if (has(readers_of_observations, policy) || has(readers_of_states, policy)) return true;
      return false;
    };
    // Woken by every match change of the node's endpoints.
    auto joined = [&] {
      return (!lockstep || policy_matched()) && observations_.matched() >= static_cast<size_t>(options_.observers);
    };
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
    return waiter_.wait_until([&] { return joined() || stopping(); }, left) && joined();
  }

  // Lockstep: the action answering (episode, step) into *out, or why none came (the timeout, a
  // STOP, the policy's own failure, whose text goes to *failure).
  enum class ActionWait { received, timed_out, stopped, policy_failed };
  ActionWait wait_for_action(uint64_t episode_id, uint32_t step, sim::Action* out, std::string* failure) {
    const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                             std::chrono::duration<double>(options_.action_timeout_s));
    msg::Action a;
    while (!stopping()) {
      const uint64_t seen = waiter_.count();
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      if (left.count() <= 0) return ActionWait::timed_out;
      if (stop_requested(episode_id)) return ActionWait::stopped;
      if (!actions_.try_take(a)) {
        waiter_.wait(seen, left);
        continue;
      }
      if (a.episode_id() != episode_id || a.step() != step) {
        ++stale_actions_;  // an answer to another episode or step (late, duplicate, foreign)
        continue;
      }
      if (dds::is_policy_failure(a)) {
        *failure = a.failure().to_string();
        return ActionWait::policy_failed;
      }
      *out = bridge::to_sim_action(a);
      return ActionWait::received;
    }
    return ActionWait::timed_out;
  }

  // Realtime: the newest action of this episode that arrived so far, if any; a policy's failure
  // goes to *failure.
  bool newest_action(uint64_t episode_id, uint32_t step, sim::Action* out, std::string* failure) {
    msg::Action a;
    bool got = false;
    while (actions_.try_take(a)) {
      if (a.episode_id() != episode_id || a.step() > step) {
        ++stale_actions_;
        continue;
      }
      if (dds::is_policy_failure(a)) {
        *failure = a.failure().to_string();
        continue;
      }
      *out = bridge::to_sim_action(a);
      got = true;
    }
    return got;
  }

  void run_episode(const msg::EpisodeCommand& c) {
    const uint64_t id = c.episode_id();
    const std::string task = c.task().to_string();
    const bool lockstep = c.mode() == msg::LOCKSTEP;
    const uint32_t horizon = c.horizon_steps();
    if (horizon == 0 || horizon > static_cast<uint32_t>(options_.max_horizon_steps)) {
      publish_status(c, msg::FAILED, 0, false, "horizon_steps " + std::to_string(horizon) + " outside 1.." +
                                                   std::to_string(options_.max_horizon_steps));
      return;
    }
    try {
      env_.reset(task, c.seed());
    } catch (const std::exception& e) {
      spdlog::warn("episode {}: cannot start: {}", id, e.what());
      publish_status(c, msg::FAILED, 0, false, e.what());
      return;
    }
    spdlog::info("episode {}: task {} seed {} {} \"{}\"", id, task, c.seed(), lockstep ? "lockstep" : "realtime",
                 env_.instruction());
    if (!wait_for_readers(lockstep)) {
      std::string missing = lockstep ? "a policy" : "";
      if (options_.observers > 0)
        missing += fmt::format("{}{} readers of observations", missing.empty() ? "" : " or ", options_.observers);
      const std::string why = fmt::format("{} did not join within {} s", missing, options_.join_timeout_s);
      spdlog::warn("episode {}: {}", id, why);
      publish_status(c, msg::FAILED, 0, false, why);
      return;
    }
    publish_status(c, msg::RUNNING, 0, false, "");
    // Drop actions left over from an earlier episode.
    msg::Action leftover;
    while (actions_.try_take(leftover)) ++stale_actions_;

    const auto start = Clock::now();
    sim::Action action;
    action.values[6] = 1.0;  // realtime: hold with the gripper open until the first action
    for (uint32_t t = 0; t < horizon; ++t) {
      publish_observation(id, t);
      if (stopping() || stop_requested(id)) {
        publish_status(c, msg::FAILED, t, false, "stopped at step " + std::to_string(t));
        return;
      }
      std::string failure;
      if (lockstep) {
        const ActionWait wait = wait_for_action(id, t, &action, &failure);
        if (wait != ActionWait::received) {
          const std::string why = wait == ActionWait::stopped       ? "stopped at step " + std::to_string(t)
                                  : wait == ActionWait::policy_failed ? policy_failure(failure)
                                                                      : "no action for step " + std::to_string(t) + " within " +
                                                                            std::to_string(options_.action_timeout_s) + " s (lockstep)";
          spdlog::warn("episode {}: {}", id, why);
          publish_status(c, msg::FAILED, t, false, why);
          return;
        }
      } else {
        std::this_thread::sleep_until(start + std::chrono::duration_cast<Clock::duration>(
                                                  std::chrono::duration<double>(sim::kControlDtS * (t + 1))));
        sim::Action newest = action;
        const bool got = newest_action(id, t, &newest, &failure);
        if (!failure.empty()) {
          const std::string why = policy_failure(failure);
          spdlog::warn("episode {} step {}: {}", id, t, why);
          publish_status(c, msg::FAILED, t, false, why);
          return;
        }
        if (got) {
          action = newest;
        } else {
          for (int d = 0; d < 6; ++d) action.values[d] = 0.0;  // hold the target, keep the gripper
        }
      }
      try {
        env_.step(action);
      } catch (const std::exception& e) {  // a non-finite action slipped through: refuse it, hold
        spdlog::warn("episode {} step {}: action refused: {}", id, t, e.what());
        env_.step(sim::Action{});
      }
    }
    publish_observation(id, horizon);
    const sim::SuccessCheck check = env_.check_success();
    spdlog::info("episode {}: {} ({})", id, check.success ? "success" : "failure",
                 check.success ? "success" : check.reason);
    publish_status(c, msg::FINISHED, horizon, check.success, check.success ? "success" : check.reason);
  }

  // The status reason of an episode its policy gave up on (within EpisodeStatus.reason's 256).
  static std::string policy_failure(const std::string& failure) { return printable_text("policy: " + failure, 256); }

  SimOptions options_;
  sim::Env env_;
  dds::Participant& participant_;
  dds::Waiter waiter_;  // before the endpoints: they notify it until they are gone
  dds::Writer<msg::Observation> observations_;
  dds::Writer<msg::SimState> states_;
  dds::Writer<msg::EpisodeStatus> statuses_;
  dds::Reader<msg::EpisodeCommand> commands_;
  dds::Reader<msg::Action> actions_;
  std::set<uint64_t> finished_;
  std::deque<msg::EpisodeCommand> deferred_;  // STARTs that arrived during an episode
  std::atomic<uint64_t> stale_actions_{0}, episodes_{0};
  std::atomic<bool> stop_requested_{false};
};


SimNode::SimNode(dds::Participant& participant, const sim::Catalog& catalog, const sim::TaskSuite& suite,
                 SimOptions options)
    : impl_(std::make_unique<Impl>(participant, catalog, suite, options)) {}

SimNode::~SimNode() = default;

void SimNode::run() { impl_->run(); }

void SimNode::stop() {
  impl_->stop_requested_.store(true);
  impl_->waiter_.notify();
}

SimCounts SimNode::counts() const {
  return {impl_->episodes_.load(), impl_->stale_actions_.load(), impl_->actions_.rejects_by_reason()};
}

}  // namespace ttvla::nodes
