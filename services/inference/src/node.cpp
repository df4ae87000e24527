// InferenceNode: the policy's protocol on DDS (see node.h): episodes from their commands,
// adapter acceptance and the lockstep wait for the adapter due at each step.
#include "ttvla/inference/node.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <mutex>
#include <optional>
#include <string_view>
#include <vector>

#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/waiter.h"

namespace ttvla::nodes {

namespace {

using Clock = std::chrono::steady_clock;

// The node's own reasons and its readers' transport reasons ("transport:<reason>") in one map.
std::map<std::string, uint64_t> merged(const dds::RejectStats& own, const std::map<std::string, uint64_t>& transport) {
  std::map<std::string, uint64_t> out = own.by_reason();
  for (const auto& [reason, n] : transport) out["transport:" + reason] += n;
  return out;
}

}  // namespace

struct InferenceNode::Impl {
  Impl(dds::Participant& participant, policy::Actor actor, InferenceOptions o)
      : options(std::move(o)),
        actor(std::move(actor)),
        participant(participant),
        observations(participant),
        commands(participant),
        actions(participant),
        deltas(participant, [this](const msg::LoraDelta& d) { on_delta(d); }) {
    observations.attach(waiter);
    commands.attach(waiter);
    actions.attach(waiter);
    deltas.attach(waiter);
  }

  bool stopping() const { return stop_requested.load(); }

  void run() {
    spdlog::info("ready on domain {}: base model {}, temperature {}{}, LoRA {} (r {}, alpha {}), K {}",
                 participant.domain_id(), actor.base_model_id(), actor.config().temperature,
                 actor.config().greedy ? " (greedy)" : "", options.lora_layers, actor.config().lora.config.rank,
                 actor.config().lora.config.alpha, options.update_interval);
    msg::Observation obs;
    dds::SampleMeta meta;
    while (!stopping()) {
      const uint64_t seen = waiter.count();
      drain_commands();
      apply_pending();
      actions.open_once_matched(observations);
      if (observations.try_take(obs, &meta)) {
        handle(obs, meta.writer_participant, Clock::now());
        continue;
      }
      waiter.wait(seen, std::chrono::seconds(1));
    }
    spdlog::info("shutting down: {} actions; observations rejected: {} (+{} at the transport); adapters applied {}, "
                 "rejected: {} (+{} at the transport); adapter waits timed out {}",
                 actions_written.load(), bad_observations.summary(), observations.reject_count(),
                 adapters_applied.load(), bad_adapters.summary(), deltas.reject_count(), adapter_timeouts.load());
  }

  // On a DDS thread. Another base model's adapter is refused here, at once: only the newest
  // pending adapter is kept, and a foreign one must not push the learner's out.
  void on_delta(const msg::LoraDelta& d) {
    if (d.base_model_id() != actor.base_model_id())
      return bad_adapters.count({"base_model_id", "LoraDelta version " + std::to_string(d.version()) + " of episode " +
                                                      std::to_string(d.episode_id()) + " is for base model " +
                                                      d.base_model_id() + ", this is " + actor.base_model_id()});
    std::lock_guard lock(mutex);
    pending = d;
  }

  bool has_pending() {
    std::lock_guard lock(mutex);
    return pending.has_value();
  }

  void drain_commands() {
    msg::EpisodeCommand c;
    while (commands.try_take(c))
      if (c.kind() == msg::START) commands_by_episode[c.episode_id()] = c;
  }

  // Starts the episode of an observation: its command gives the seed, mode and continual flag.
  void start_episode(uint64_t episode_id) {
    note_learners();
    learner_changed_this_episode = false;
    waiter.wait_until(
        [&] {
          drain_commands();
          return commands_by_episode.count(episode_id) > 0 || stopping();
        },
        std::chrono::milliseconds(options.command_wait_ms));
    auto it = commands_by_episode.find(episode_id);
    // What the learner publishes per episode: one update per K joined transitions, so
    // floor(horizon / K) of them, the last after the episode's final step.
    const uint32_t versions_after_previous =
        options.update_interval > 0 && horizon > 0
            ? first_version + horizon / static_cast<uint32_t>(options.update_interval)
            : adapter_version;
    const bool previous_known = episode != ~0ull && horizon > 0;
    episode = episode_id;
    if (it == commands_by_episode.end()) {
      spdlog::warn("episode {}: no EpisodeCommand seen; sampling from seed = episode id, lockstep", episode_id);
      seed = episode_id, lockstep = true, continual = false, horizon = 0;
    } else {
      seed = it->second.seed(), lockstep = it->second.mode() == msg::LOCKSTEP, continual = it->second.continual();
      horizon = it->second.horizon_steps();
    }
    // Commands of finished episodes are no longer needed (bounded memory).
    commands_by_episode.erase(commands_by_episode.begin(), commands_by_episode.upper_bound(episode_id));
    actor.start_episode(seed, continual);
    if (!continual) adapter_version = 0;
    // Continual: the previous episode's last update (after its final step) is due before this
    // episode's step 0, whether or not it has arrived yet; otherwise which adapter step 0 used
    // would depend on timing.
    first_version = continual && previous_known ? std::max(adapter_version, versions_after_previous) : adapter_version;
    spdlog::info("episode {}: seed {}, {}{}", episode_id, seed, lockstep ? "lockstep" : "realtime",
                 continual ? ", continual" : "");
  }

  // Applies the newest pending adapter if it is acceptable; returns whether one was applied.
  bool apply_pending() {
    std::optional<msg::LoraDelta> d;
    {
      std::lock_guard lock(mutex);
      d.swap(pending);
    }
    if (!d) return false;
    const std::string what = "LoraDelta version " + std::to_string(d->version()) + " of episode " +
                             std::to_string(d->episode_id());
    if (!continual && d->episode_id() != episode)
      return bad_adapters.count({"other_episode", what + ": the current episode is " + std::to_string(episode)}), false;
    if (d->version() <= adapter_version)
      return bad_adapters.count({"stale_version", what + ": the current adapter is version " +
                                                      std::to_string(adapter_version)}),
             false;
    try {
      actor.set_adapter(bridge::adapter_from_lora_delta(*d), what);
    } catch (const std::exception& e) {
      return bad_adapters.count({"adapter_layout", e.what()}), false;
    }
    adapter_version = d->version();
    ++adapters_applied;
    return true;
  }

  // A learner that leaves (dies, is stopped) takes no adapter with it: the policy keeps acting
  // with the last one applied, and says so. A learner that joins mid-episode (a restarted one)
  // has not seen the episode's beginning and cannot send the adapters due. Either way, waits
  // resume with the next episode. Counted as matched writers of ttvla/lora_delta: a restarted
  // learner can join before the dead one's lease ends.
  // By participant, not by count: a dead learner whose lease ends just as its replacement joins
  // leaves the count at 1, and both changes must still be seen.
  void note_learners() {
    std::vector<dds::GuidPrefix> now = deltas.matched_participants();
    auto has = [](const std::vector<dds::GuidPrefix>& v, const dds::GuidPrefix& p) {
      return std::find(v.begin(), v.end(), p) != v.end();
    };
    const size_t left = std::count_if(learners.begin(), learners.end(), [&](const auto& p) { return !has(now, p); });
    const size_t joined = std::count_if(now.begin(), now.end(), [&](const auto& p) { return !has(learners, p); });
    for (size_t i = 0; i < left; ++i)
      spdlog::warn("episode {}: a learner left the graph ({} remain); keeping adapter version {}{}", episode,
                   now.size(), adapter_version,
                   now.empty() ? " and not waiting for updates for the rest of the episode" : "");
    // A dead learner whose lease ends after its replacement joined changes nothing more.
    if (left > 0 && now.empty()) learner_changed_this_episode = true;
    for (size_t i = 0; i < joined; ++i) {
      spdlog::info("episode {}: a learner joined (a writer of ttvla/lora_delta; {} now)", episode, now.size());
      learner_changed_this_episode = true;
    }
    learners = std::move(now);
  }

  // Lockstep with a learner present: wait (bounded) until the adapter due at `step` is applied:
  // floor(step / K) updates after the one the episode started with (0 unless continual). The
  // waiter wakes on an adapter's arrival and on a learner leaving or joining.
  void wait_for_due_adapter(uint32_t step) {
    note_learners();
    if (!lockstep || learners.empty() || learner_changed_this_episode || options.update_interval <= 0) return;
    const uint32_t due = first_version + step / static_cast<uint32_t>(options.update_interval);
    if (adapter_version >= due) return;
    waiter.wait_until(
        [&] {
          apply_pending();
          note_learners();
          return adapter_version >= due || learner_changed_this_episode || stopping();
        },
        std::chrono::milliseconds(options.adapter_wait_ms));
    if (adapter_version < due && !learner_changed_this_episode && !stopping()) {
      const uint64_t n = ++adapter_timeouts;
      if (n <= 5 || n % 100 == 0)
        spdlog::warn("episode {} step {}: adapter version {} is due but not here after {} ms; acting with version {} "
                     "({} such waits so far)", episode, step, due, options.adapter_wait_ms, adapter_version, n);
    }
  }

  // `sim`: the participant that published the observation, the one the action answers.
  void handle(const msg::Observation& obs, const dds::GuidPrefix& sim, Clock::time_point received) {
    const std::string reason = actor.check(obs.pixels().data(), static_cast<int>(obs.width()),
                                           static_cast<int>(obs.height()), obs.proprio().data(), options.frame_w,
                                           options.frame_h);
    if (!reason.empty())
      return bad_observations.count({"bad_input", "observation (episode " + std::to_string(obs.episode_id()) +
                                                          ", step " + std::to_string(obs.step()) + "): " + reason});
    const std::string_view instruction(obs.instruction().c_str());  // no copy per step
    if (obs.episode_id() != episode) {
      start_episode(obs.episode_id());
      const std::string text(instruction);
      const auto unknown = actor.unknown_words(text);
      if (!unknown.empty()) {
        std::string words;
        for (const auto& w : unknown) words += (words.empty() ? "" : ", ") + w;
        spdlog::info("episode {}: instruction '{}' has words unseen in training: {}", episode, text, words);
      }
    }
    // The final observation (step = horizon) is for the reward service: no action follows it.
    if (horizon > 0 && obs.step() >= horizon) return;
    wait_for_due_adapter(obs.step());
    const policy::ActResult r = actor.act(obs.pixels().data(), static_cast<int>(obs.width()),
                                          static_cast<int>(obs.height()), obs.proprio().data(), instruction, obs.step());
    dds::Writer<msg::Action>& writer = actions.ready(sim, std::chrono::seconds(5));
    msg::Action& a = writer.sample();
    bridge::fill_action(r, obs.episode_id(), obs.step(), adapter_version,
                        static_cast<uint32_t>(
                            std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - received).count()),
                        a);
    if (writer.write(a)) ++actions_written;
  }

  InferenceOptions options;
  policy::Actor actor;
  dds::Participant& participant;
  dds::Waiter waiter;  // before the endpoints: they notify it until they are gone
  dds::Reader<msg::Observation> observations;
  dds::Reader<msg::EpisodeCommand> commands;
  dds::AnswerWriter<msg::Action> actions;  // opens once the sim's observations match
  std::mutex mutex;
  std::optional<msg::LoraDelta> pending;  // newest adapter received, not yet applied
  dds::RejectStats bad_observations{"observation"}, bad_adapters{"adapter"};  // the node's own checks
  dds::Reader<msg::LoraDelta> deltas;     // last endpoint: its callback uses the members above
  std::map<uint64_t, msg::EpisodeCommand> commands_by_episode;
  uint64_t episode = ~0ull, seed = 0;
  std::vector<dds::GuidPrefix> learners;  // the participants of the matched writers of ttvla/lora_delta, as last seen
  bool learner_changed_this_episode = false;
  bool lockstep = true, continual = false;
  uint32_t first_version = 0;  // the adapter version the episode started with
  uint32_t horizon = 0;        // of the current episode; 0 when its command was not seen
  uint32_t adapter_version = 0;
  std::atomic<uint64_t> actions_written{0}, adapters_applied{0}, adapter_timeouts{0};
  std::atomic<bool> stop_requested{false};
};

InferenceNode::InferenceNode(dds::Participant& participant, policy::Actor actor, InferenceOptions options)
    : impl_(std::make_unique<Impl>(participant, std::move(actor), std::move(options))) {}

InferenceNode::~InferenceNode() = default;

void InferenceNode::run() { impl_->run(); }

void InferenceNode::stop() {
  impl_->stop_requested.store(true);
  impl_->waiter.notify();
}

InferenceCounts InferenceNode::counts() const {
  InferenceCounts c;
  c.actions = impl_->actions_written.load();
  c.adapters_applied = impl_->adapters_applied.load();
  c.adapter_timeouts = impl_->adapter_timeouts.load();
  c.observations_rejected = merged(impl_->bad_observations, impl_->observations.rejects_by_reason());
  c.adapters_rejected = merged(impl_->bad_adapters, impl_->deltas.rejects_by_reason());
  return c;
}

}  // namespace ttvla::nodes
