// ttvla-inference: the compact VLA as a DDS participant. It answers each Observation with an
// Action (tokens, continuous action, logp, adapter_version, latency_us) from policy::Actor, and
// applies the LoRA adapters the learner publishes on ttvla/lora_delta.
//
// Adapters. A LoraDelta is accepted only if it passed transport validation (sizes, finite values,
// checksum), is for this base model, belongs to the current episode (any episode in continual
// mode), is newer than the current adapter and fits the model's layers and shapes; otherwise the
// reason is logged and counted and the current adapter stays. Versions count updates within an
// episode (1, 2, ...); at each episode start the actor returns to the base adapter (version 0),
// except in continual mode.
// Lockstep. While a learner is on the graph (a LoraDelta writer is matched), the action for step
// t must use adapter version floor(t / K): the service waits for it, bounded by --adapter-wait-ms,
// and then acts with what it has (logged and counted). In a continual episode the count starts
// after the previous episode's last update (floor(horizon / K) of them), which step 0 waits for.
// In realtime mode it never waits.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <map>
#include <mutex>
#include <optional>
#include <string_view>

#include "ttvla/bridge/lora_messages.h"
#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/policy/actor.h"

namespace {

using namespace ttvla;
using Clock = std::chrono::steady_clock;

struct Options {
  std::string weights = policy::default_model_path();
  policy::ActorConfig actor;
  std::string lora_layers = "fc1,fc2,head";
  int update_interval = 8;
  int adapter_wait_ms = 5000;
  int command_wait_ms = 2000;
  std::string frame_size = "640x480";  // the camera's; "any": whatever the model can take
  int frame_w = 0, frame_h = 0;
};

class InferenceService {
 public:
  InferenceService(const Options& o, policy::Actor actor)
      : options_(o),
        actor_(std::move(actor)),
        participant_({.name = "ttvla-inference"}),
        observations_(participant_),
        commands_(participant_),
        actions_(participant_),
        deltas_(participant_, [this](const msg::LoraDelta& d) { on_delta(d); }) {}

  void run() {
    spdlog::info("ready on domain {}: base model {}, temperature {}{}, LoRA {} (r {}, alpha {}), K {}",
                 participant_.domain_id(), actor_.base_model_id(), options_.actor.temperature,
                 options_.actor.greedy ? " (greedy)" : "", options_.lora_layers, options_.actor.lora.config.rank,
                 options_.actor.lora.config.alpha, options_.update_interval);
    msg::Observation obs;
    dds::SampleMeta meta;
    while (!shutdown_requested()) {
      drain_commands();
      apply_pending();
      actions_.open_once_matched(observations_);
      if (!observations_.take(obs, std::chrono::milliseconds(100), &meta)) continue;
      const auto received = Clock::now();
      handle(obs, meta.writer_participant, received);
    }
    spdlog::info("shutting down: {} actions; observations rejected: {} (+{} at the transport); adapters applied {}, "
                 "rejected: {} (+{} at the transport); adapter waits timed out {}",
                 actions_written_, bad_observations_.summary(), observations_.reject_count(), adapters_applied_,
                 bad_adapters_.summary(), deltas_.reject_count(), adapter_timeouts_);
  }

 private:
  void on_delta(const msg::LoraDelta& d) {
    std::lock_guard lock(mutex_);
    pending_ = d;
    arrived_.notify_all();
  }

  void drain_commands() {
    msg::EpisodeCommand c;
    while (commands_.try_take(c))
      if (c.kind() == msg::START) commands_by_episode_[c.episode_id()] = c;
  }

  // Starts the episode of an observation: its command gives the seed, mode and continual flag.
  void start_episode(uint64_t episode_id) {
    note_learners();
    learner_changed_this_episode_ = false;
    auto it = commands_by_episode_.find(episode_id);
    const auto deadline = Clock::now() + std::chrono::milliseconds(options_.command_wait_ms);
    while (it == commands_by_episode_.end() && Clock::now() < deadline && !shutdown_requested()) {
      msg::EpisodeCommand c;
      if (commands_.take(c, std::chrono::milliseconds(20)) && c.kind() == msg::START)
        commands_by_episode_[c.episode_id()] = c;
      it = commands_by_episode_.find(episode_id);
    }
    // What the learner publishes per episode: one update per K joined transitions, so
    // floor(horizon / K) of them, the last after the episode's final step.
    const uint32_t versions_after_previous =
        options_.update_interval > 0 && horizon_ > 0 ? first_version_ + horizon_ / static_cast<uint32_t>(options_.update_interval)
                                                     : adapter_version_;
    const bool previous_known = episode_ != ~0ull && horizon_ > 0;
    episode_ = episode_id;
    if (it == commands_by_episode_.end()) {
      spdlog::warn("episode {}: no EpisodeCommand seen; sampling from seed = episode id, lockstep", episode_id);
      seed_ = episode_id, lockstep_ = true, continual_ = false, horizon_ = 0;
    } else {
      seed_ = it->second.seed(), lockstep_ = it->second.mode() == msg::LOCKSTEP, continual_ = it->second.continual();
      horizon_ = it->second.horizon_steps();
    }
    // Commands of finished episodes are no longer needed (bounded memory).
    commands_by_episode_.erase(commands_by_episode_.begin(), commands_by_episode_.upper_bound(episode_id));
    actor_.start_episode(seed_, continual_);
    if (!continual_) adapter_version_ = 0;
    // Continual: the previous episode's last update (after its final step) is due before this
    // episode's step 0, whether or not it has arrived yet; otherwise which adapter step 0 used
    // would depend on timing.
    first_version_ = continual_ && previous_known ? std::max(adapter_version_, versions_after_previous) : adapter_version_;
    spdlog::info("episode {}: seed {}, {}{}", episode_id, seed_, lockstep_ ? "lockstep" : "realtime",
                 continual_ ? ", continual" : "");
  }

  // Applies the newest pending adapter if it is acceptable; returns whether one was applied.
  bool apply_pending() {
    std::optional<msg::LoraDelta> d;
    {
      std::lock_guard lock(mutex_);
      d.swap(pending_);
    }
    if (!d) return false;
    const std::string what = "LoraDelta version " + std::to_string(d->version()) + " of episode " +
                             std::to_string(d->episode_id());
    if (d->base_model_id() != actor_.base_model_id())
      return bad_adapters_.count({"base_model_id", what + " is for base model " + d->base_model_id() +
                                                       ", this is " + actor_.base_model_id()}),
             false;
    if (!continual_ && d->episode_id() != episode_)
      return bad_adapters_.count({"other_episode", what + ": the current episode is " + std::to_string(episode_)}),
             false;
    if (d->version() <= adapter_version_)
      return bad_adapters_.count({"stale_version", what + ": the current adapter is version " +
                                                       std::to_string(adapter_version_)}),
             false;
    try {
      actor_.set_adapter(bridge::adapter_from_lora_delta(*d), what);
    } catch (const std::exception& e) {
      return bad_adapters_.count({"adapter_layout", e.what()}), false;
    }
    adapter_version_ = d->version();
    ++adapters_applied_;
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
    std::vector<dds::GuidPrefix> learners = deltas_.matched_participants();
    auto has = [](const std::vector<dds::GuidPrefix>& v, const dds::GuidPrefix& p) {
      return std::find(v.begin(), v.end(), p) != v.end();
    };
    const size_t left = std::count_if(learners_.begin(), learners_.end(), [&](const auto& p) { return !has(learners, p); });
    const size_t joined = std::count_if(learners.begin(), learners.end(), [&](const auto& p) { return !has(learners_, p); });
    for (size_t i = 0; i < left; ++i)
      spdlog::warn("episode {}: a learner left the graph ({} remain); keeping adapter version {}{}", episode_,
                   learners.size(), adapter_version_,
                   learners.empty() ? " and not waiting for updates for the rest of the episode" : "");
    // A dead learner whose lease ends after its replacement joined changes nothing more.
    if (left > 0 && learners.empty()) learner_changed_this_episode_ = true;
    for (size_t i = 0; i < joined; ++i) {
      spdlog::info("episode {}: a learner joined (a writer of ttvla/lora_delta; {} now)", episode_, learners.size());
      learner_changed_this_episode_ = true;
    }
    learners_ = std::move(learners);
  }

  // Lockstep with a learner present: wait (bounded) until the adapter due at `step` is applied:
  // floor(step / K) updates after the one the episode started with (0 unless continual).
  void wait_for_due_adapter(uint32_t step) {
    note_learners();
    if (!lockstep_ || learners_.empty() || learner_changed_this_episode_ || options_.update_interval <= 0) return;
    const uint32_t due = first_version_ + step / static_cast<uint32_t>(options_.update_interval);
    if (adapter_version_ >= due) return;
    const auto deadline = Clock::now() + std::chrono::milliseconds(options_.adapter_wait_ms);
    while (adapter_version_ < due && !shutdown_requested() && Clock::now() < deadline) {
      {
        // Wakes at least every 100 ms to see a learner leave or join.
        std::unique_lock lock(mutex_);
        const auto until = std::min(deadline, Clock::now() + std::chrono::milliseconds(100));
        arrived_.wait_until(lock, until, [this] { return pending_.has_value(); });
      }
      apply_pending();
      note_learners();
      if (learner_changed_this_episode_) return;  // no adapter is coming for this episode
    }
    if (adapter_version_ < due && (++adapter_timeouts_ <= 5 || adapter_timeouts_ % 100 == 0))
      spdlog::warn("episode {} step {}: adapter version {} is due but not here after {} ms; acting with version {} "
                   "({} such waits so far)", episode_, step, due, options_.adapter_wait_ms, adapter_version_,
                   adapter_timeouts_);
  }

  // `sim`: the participant that published the observation, the one the action answers.
  void handle(const msg::Observation& obs, const dds::GuidPrefix& sim, Clock::time_point received) {
    const std::string reason = actor_.check(obs.pixels().data(), static_cast<int>(obs.width()),
                                            static_cast<int>(obs.height()), obs.proprio().data(), options_.frame_w,
                                            options_.frame_h);
    if (!reason.empty())
      return bad_observations_.count({"bad_input", "observation (episode " + std::to_string(obs.episode_id()) +
                                                           ", step " + std::to_string(obs.step()) + "): " + reason});
    const std::string_view instruction(obs.instruction().c_str());  // no copy per step
    if (obs.episode_id() != episode_) {
      start_episode(obs.episode_id());
      const std::string text(instruction);
      const auto unknown = actor_.unknown_words(text);
      if (!unknown.empty()) {
        std::string words;
        for (const auto& w : unknown) words += (words.empty() ? "" : ", ") + w;
        spdlog::info("episode {}: instruction '{}' has words unseen in training: {}", episode_, text, words);
      }
    }
    // The final observation (step = horizon) is for the reward service: no action follows it.
    if (horizon_ > 0 && obs.step() >= horizon_) return;
    wait_for_due_adapter(obs.step());
    const policy::ActResult r = actor_.act(obs.pixels().data(), static_cast<int>(obs.width()),
                                           static_cast<int>(obs.height()), obs.proprio().data(),
                                           instruction, obs.step());
    dds::Writer<msg::Action>& writer = actions_.ready(sim, std::chrono::seconds(5));
    msg::Action& a = writer.sample();
    a.episode_id(obs.episode_id());
    a.step(obs.step());
    for (int d = 0; d < policy::ActionTokenizer::kDims; ++d) {
      a.tokens()[d] = static_cast<uint8_t>(r.tokens[d]);
      a.control()[d] = r.action[d];
    }
    a.logp(r.logp);
    a.adapter_version(adapter_version_);
    a.latency_us(static_cast<uint32_t>(
        std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - received).count()));
    if (writer.write(a)) ++actions_written_;
  }

  Options options_;
  policy::Actor actor_;
  dds::Participant participant_;
  dds::Reader<msg::Observation> observations_;
  dds::Reader<msg::EpisodeCommand> commands_;
  dds::AnswerWriter<msg::Action> actions_;  // opens once the sim's observations match
  std::mutex mutex_;
  std::condition_variable arrived_;
  std::optional<msg::LoraDelta> pending_;  // newest adapter received, not yet applied
  dds::Reader<msg::LoraDelta> deltas_;     // last member: its callback uses the members above
  std::map<uint64_t, msg::EpisodeCommand> commands_by_episode_;
  uint64_t episode_ = ~0ull, seed_ = 0;
  std::vector<dds::GuidPrefix> learners_;  // the participants of the matched writers of ttvla/lora_delta, as last seen
  bool learner_changed_this_episode_ = false;
  bool lockstep_ = true, continual_ = false;
  uint32_t first_version_ = 0;  // the adapter version the episode started with
  uint32_t horizon_ = 0;  // of the current episode; 0 when its command was not seen
  uint32_t adapter_version_ = 0;
  uint64_t actions_written_ = 0, adapters_applied_ = 0, adapter_timeouts_ = 0;
  dds::RejectStats bad_observations_{"observation"}, bad_adapters_{"adapter"};  // the service's own checks
};

}  // namespace

int main(int argc, char** argv) {
  init_logging("ttvla-inference");
  Options o;
  CLI::App app{"ttvla-inference: the compact VLA policy as a DDS participant"};
  app.add_option("--weights", o.weights, "base weights (.safetensors)")->capture_default_str();
  app.add_option("--temperature", o.actor.temperature, "sampling temperature")->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_flag("--greedy", o.actor.greedy, "take the most likely bin instead of sampling");
  app.add_option("--sampling-seed", o.actor.sampling_seed, "mixed with each episode's seed")->capture_default_str();
  app.add_option("--lora-layers", o.lora_layers, "adapted layers (must match the learner)")->capture_default_str();
  app.add_option("--lora-rank", o.actor.lora.config.rank, "LoRA rank")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--lora-alpha", o.actor.lora.config.alpha, "LoRA alpha")->capture_default_str();
  app.add_option("--update-interval", o.update_interval, "K: the learner's steps per update (0: never wait)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--adapter-wait-ms", o.adapter_wait_ms, "lockstep: longest wait for a due adapter")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--frame-size", o.frame_size, "expected camera frame WxH, or 'any'")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  install_shutdown_handlers();
  try {
    if (o.frame_size != "any" &&
        (std::sscanf(o.frame_size.c_str(), "%dx%d", &o.frame_w, &o.frame_h) != 2 || o.frame_w <= 0 || o.frame_h <= 0))
      throw std::invalid_argument("--frame-size '" + o.frame_size + "': expected WxH or 'any'");
    o.actor.lora.layers = policy::parse_layer_list(o.lora_layers);
    policy::Actor actor(policy::CompactVla::load(o.weights), o.actor);
    InferenceService(o, std::move(actor)).run();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  return 0;
}
