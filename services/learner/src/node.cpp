// LearnerNode: the learner's protocol on DDS (see node.h): the join of the three topics,
// episodes from their commands, updates published as adapters, per-update diagnostics.
#include "ttvla/learner_node/node.h"

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <map>
#include <string_view>

#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/waiter.h"

namespace ttvla::nodes {

struct LearnerNode::Impl {
  Impl(dds::Participant& participant, policy::CompactVla base, LearnerOptions o)
      : options_(std::move(o)),
        learner_(std::move(base), options_.learner),
        participant_(participant),
        observations_(participant_),
        actions_(participant_),
        progress_(participant_),
        commands_(participant_),
        deltas_(participant_) {
    observations_.attach(waiter_);
    actions_.attach(waiter_);
    progress_.attach(waiter_);
    commands_.attach(waiter_);
    deltas_.attach(waiter_);
    if (!options_.diagnostics.empty()) {
      diagnostics_.open(options_.diagnostics, std::ios::app);
      if (!diagnostics_)
        throw std::runtime_error("diagnostics file " + options_.diagnostics + ": cannot open for appending");
    }
  }

  void run() {
    // Ready once the whole loop is on the graph: a sim (observations), an inference service
    // (actions, and a reader of adapters) and a reward service (progress). An episode that
    // started earlier would have lost its first steps here. `ttvla eval` waits for this line.
    auto missing = [&] {  // what is not on the graph yet, in words
      std::string out;
      for (const auto& [matched, what] : {std::pair{observations_.matched(), "a sim (observations)"},
                                          {actions_.matched(), "an inference service (actions)"},
                                          {progress_.matched(), "a reward service (progress)"},
                                          {deltas_.matched(), "a reader of adapters"}})
        if (!matched) out += (out.empty() ? "" : ", ") + std::string(what);
      return out;
    };
    waiter_.wait_until([&] { return missing().empty() || stopping(); },
                       std::chrono::milliseconds(static_cast<int64_t>(options_.ready_wait_s * 1000)));
    if (const std::string absent = missing(); !absent.empty() && !stopping())
      spdlog::warn("not matched after {} s: {}; going on, episodes may lose their first steps", options_.ready_wait_s,
                   absent);
    const bool deploy = options_.learner.mode == learner::LearnerMode::deploy;
    std::string layers;
    for (const auto& l : options_.learner.lora.layers) layers += (layers.empty() ? "" : ",") + l;
    spdlog::info("ready on domain {}: mode {}, base model {}, K {}, lr {}, epochs {}, eps {}, {} {}, LoRA {} (r {}, alpha {})",
                 participant_.domain_id(), deploy ? "deploy" : "ttvla", learner_.base_model_id(),
                 options_.learner.buffer.batch_size, deploy ? options_.learner.deploy.lr : options_.learner.ppo.adam.lr,
                 options_.learner.ppo.epochs, options_.learner.ppo.clip_eps, deploy ? "credit" : "advantage",
                 deploy ? learner::credit_name(options_.learner.deploy.credit) : options_.advantage, layers,
                 options_.learner.lora.config.rank, options_.learner.lora.config.alpha);
    // Everything that has arrived is taken before each wait; the waiter wakes on the next sample
    // of any topic (and on match changes), so an update goes out as soon as its data is in.
    while (!stopping()) {
      const uint64_t seen = waiter_.count();
      msg::EpisodeCommand c;
      while (commands_.try_take(c))
        if (c.kind() == msg::START) commands_by_episode_[c.episode_id()] = c;
      while (observations_.try_take(obs_)) on_observation(obs_);
      msg::Action a;
      while (actions_.try_take(a)) on_action(a);
      msg::Progress p;
      while (progress_.try_take(p)) on_progress(p);
      publish_updates();
      waiter_.wait(seen, std::chrono::seconds(1));
    }
    if (learner_.episode()) finish_episode();
    spdlog::info("shutting down: {} adapters published in {} episodes; rejected: {}", published_.load(),
                 episodes_.load(), rejects_summary());
  }

  bool stopping() const { return stop_requested_.load(); }

  // Begins `episode` if it is new here (its command gives horizon and continual); false if old.
  bool ensure_episode(uint64_t episode) {
    if (learner_.episode() == episode) return true;
    if (learner_.is_old_episode(episode)) return false;
    if (learner_.episode()) finish_episode();
    uint32_t horizon = 0;
    bool continual = false;
    uint64_t seed = episode;  // without its command, the id stands in for the seed
    // The command comes from the evaluator, the first data of its episode from other participants:
    // those can arrive first. Without the command a continual episode would reset the adapter and
    // count its versions from 0, which the inference service would wait for in vain; so wait for
    // it, bounded, as the inference service does.
    waiter_.wait_until(
        [&] {
          msg::EpisodeCommand c;
          while (commands_.try_take(c))
            if (c.kind() == msg::START) commands_by_episode_[c.episode_id()] = c;
          return commands_by_episode_.count(episode) > 0 || stopping();
        },
        std::chrono::milliseconds(options_.command_wait_ms));
    auto it = commands_by_episode_.find(episode);
    if (it == commands_by_episode_.end())
      spdlog::warn("episode {}: no EpisodeCommand within {} ms; starting it as a new, non-continual episode", episode,
                   options_.command_wait_ms);
    if (it != commands_by_episode_.end())
      horizon = it->second.horizon_steps(), continual = it->second.continual(), seed = it->second.seed();
    commands_by_episode_.erase(commands_by_episode_.begin(), commands_by_episode_.upper_bound(episode));
    learner_.begin_episode(episode, horizon, continual, seed);
    ++episodes_;
    advantages_ = 0, updates_ = 0, undone_at_start_ = learner_.updates_undone();
    return true;
  }

  void finish_episode() {
    const auto& st = learner_.buffer_stats();
    spdlog::info("episode {}: {} updates (undone {}), sum of advantages {:.3f}; joined {} transitions, gaps {}",
                 *learner_.episode(), updates_, learner_.updates_undone() - undone_at_start_, advantages_,
                 st.transitions_joined, st.gaps);
    learner_.end_episode();
    if (options_.learner.mode == learner::LearnerMode::deploy) {
      const auto& g = learner_.guard();
      spdlog::info("deploy: {} episodes in the replay; the base policy's mean progress return {:.3f}, the last "
                   "window's {:.3f}, {} rollbacks", learner_.replay().episodes().size(), g.base_mean(), g.window_mean(),
                   g.rollbacks());
    }
  }

  // Counts (and logs the first few of) what the join did not use, by part and verdict.
  static void count(learner::Verdict v, dds::RejectStats& part, uint64_t episode, uint32_t step) {
    if (v == learner::Verdict::accepted) return;
    part.count({learner::verdict_name(v), "episode " + std::to_string(episode) + ", step " + std::to_string(step)});
  }

  void on_observation(const msg::Observation& o) {
    const std::vector<int32_t>& tokens = instruction_tokens(o.instruction().c_str());
    const policy::VlaInput in = bridge::to_vla_input(o, &tokens);
    const std::string why = learner_.check_observation(in);
    if (!why.empty())
      return bad_observations_.count({"bad_input", "episode " + std::to_string(o.episode_id()) + ", step " +
                                                       std::to_string(o.step()) + ": " + why});
    if (!ensure_episode(o.episode_id())) return count(learner::Verdict::old_episode, bad_observations_, o.episode_id(), o.step());
    count(learner_.add_observation(o.episode_id(), o.step(), in), bad_observations_, o.episode_id(), o.step());
  }

  void on_action(const msg::Action& a) {
    // A policy's failure is no action: nothing was done at that step (the episode ends there).
    if (dds::is_policy_failure(a))
      return bad_actions_.count({"policy_failure", "episode " + std::to_string(a.episode_id()) + ", step " +
                                                       std::to_string(a.step())});
    if (!ensure_episode(a.episode_id())) return count(learner::Verdict::old_episode, bad_actions_, a.episode_id(), a.step());
    count(learner_.add_action(bridge::to_action_part(a)), bad_actions_, a.episode_id(), a.step());
  }

  void on_progress(const msg::Progress& p) {
    if (!ensure_episode(p.episode_id())) return count(learner::Verdict::old_episode, bad_progress_, p.episode_id(), p.step());
    count(learner_.add_progress(bridge::to_progress_part(p)), bad_progress_, p.episode_id(), p.step());
  }

  void publish_updates() {
    updates_out_.clear();
    learner_.update(updates_out_);
    for (const learner::AdapterUpdate& u : updates_out_) {
      ++updates_;
      advantages_ += u.stats.advantage.sum();
      // Held updates (the deploy learner's warm-up, its guard's rollbacks: logged below) were not undone.
      if (!u.stats.applied && !u.held && learner_.updates_undone() <= 5)
        spdlog::warn("episode {}: update {} undone ({}); republishing the previous adapter", u.episode_id, u.version,
                     u.stats.skipped);
      if (!u.guard.empty()) spdlog::info("episode {}: guard: {}", u.episode_id, u.guard);
      if (diagnostics_.is_open()) write_diagnostics(u);
      msg::LoraDelta& d = delta_;
      bridge::fill_lora_delta(u.adapter, u.version, u.episode_id, u.after_step, d);
      if (deltas_.write(d)) ++published_;
    }
  }

  // One JSON line per update: the update's statistics and how far it moved the policy.
  void write_diagnostics(const learner::AdapterUpdate& u) {
    const auto& st = u.stats;
    nlohmann::json j = {{"episode_id", u.episode_id}, {"version", u.version},
                        {"after_step", u.after_step}, {"applied", st.applied},
                        {"grad_norm", st.grad_norm}, {"clipped_fraction", st.clipped_fraction},
                        {"approx_kl", st.approx_kl}, {"shift", learner::to_json(u.shift)}};
    if (!st.skipped.empty()) j["skipped"] = st.skipped;
    if (!u.guard.empty()) j["guard"] = u.guard;
    diagnostics_ << j.dump() << "\n" << std::flush;
  }

  const std::vector<int32_t>& instruction_tokens(std::string_view text) {
    if (text != cached_text_ || cached_tokens_.empty()) {
      cached_text_ = text;
      learner_.model().tokenizer.encode(cached_text_, cached_tokens_);
    }
    return cached_tokens_;
  }

  std::string rejects_summary() const {
    std::string s;
    const std::pair<const char*, const dds::RejectStats*> parts[] = {
        {"observation", &bad_observations_}, {"action", &bad_actions_}, {"progress", &bad_progress_}};
    for (const auto& [name, part] : parts)
      for (const auto& [reason, n] : part->by_reason())
        s += (s.empty() ? "" : ", ") + std::string(name) + ":" + reason + " " + std::to_string(n);
    s += (s.empty() ? "" : ", ") + std::string("transport ") +
         std::to_string(observations_.reject_count() + actions_.reject_count() + progress_.reject_count());
    return s;
  }

  LearnerOptions options_;
  learner::TestTimeLearner learner_;
  dds::Participant& participant_;
  dds::Waiter waiter_;  // before the endpoints: they notify it until they are gone
  dds::Reader<msg::Observation> observations_;
  dds::Reader<msg::Action> actions_;
  dds::Reader<msg::Progress> progress_;
  dds::Reader<msg::EpisodeCommand> commands_;
  dds::Writer<msg::LoraDelta> deltas_;
  msg::Observation obs_;
  msg::LoraDelta delta_;
  std::vector<learner::AdapterUpdate> updates_out_;
  std::map<uint64_t, msg::EpisodeCommand> commands_by_episode_;
  std::ofstream diagnostics_;
  dds::RejectStats bad_observations_{"observation"}, bad_actions_{"action"}, bad_progress_{"progress"};
  std::string cached_text_;
  std::vector<int32_t> cached_tokens_;
  std::atomic<uint64_t> published_{0}, episodes_{0};
  uint64_t updates_ = 0, undone_at_start_ = 0;
  std::atomic<bool> stop_requested_{false};
  double advantages_ = 0;
};


LearnerNode::LearnerNode(dds::Participant& participant, policy::CompactVla base, LearnerOptions options)
    : impl_(std::make_unique<Impl>(participant, std::move(base), std::move(options))) {}

LearnerNode::~LearnerNode() = default;

void LearnerNode::run() { impl_->run(); }

void LearnerNode::stop() {
  impl_->stop_requested_.store(true);
  impl_->waiter_.notify();
}

LearnerCounts LearnerNode::counts() const {
  LearnerCounts c{impl_->published_.load(), impl_->episodes_.load(), {}};
  const std::pair<const char*, const dds::RejectStats*> parts[] = {
      {"observation", &impl_->bad_observations_}, {"action", &impl_->bad_actions_}, {"progress", &impl_->bad_progress_}};
  for (const auto& [name, part] : parts)
    for (const auto& [reason, n] : part->by_reason()) c.rejected[std::string(name) + ":" + reason] += n;
  for (const auto& by_reason : {impl_->observations_.rejects_by_reason(), impl_->actions_.rejects_by_reason(),
                                impl_->progress_.rejects_by_reason()})
    for (const auto& [reason, n] : by_reason) c.rejected["transport:" + reason] += n;
  return c;
}

}  // namespace ttvla::nodes
