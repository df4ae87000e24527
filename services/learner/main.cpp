// ttvla-learner: TT-VLA's learner as a DDS participant. It joins Observation, Action and Progress
// by (episode, step) in learner::TestTimeLearner, runs one value-free PPO update on the LoRA
// adapter per K transitions, and publishes each adapter on ttvla/lora_delta (sealed; version v
// after v updates of the episode, after_step = the last step learned from). Episodes begin with
// their first message and reset the adapter unless the EpisodeCommand says continual; an episode
// ends when the next one begins (not at the sim's final status, which can overtake the last
// action and progress on their topics). Invalid or misplaced messages are counted by reason.
// --mode deploy: the deployment-time learner (docs/ADAPTATION.md), same topics and cadence.
// --diagnostics FILE: one JSON line per update (how far it moved the policy), which `ttvla eval`
// attaches to its episodes.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <chrono>
#include <fstream>
#include <map>
#include <string_view>
#include <thread>

#include "ttvla/bridge/lora_messages.h"
#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/learner/test_time_learner.h"
#include "ttvla/policy/actor.h"

namespace {

using namespace ttvla;

struct Options {
  std::string weights = policy::default_model_path();
  learner::TestTimeLearnerConfig learner;
  std::string lora_layers = "fc1,fc2,head";
  std::string advantage = "progress";
  std::string mode = "ttvla";
  std::string credit = learner::credit_name(learner::DeployConfig{}.credit);
  std::string diagnostics;  // JSON lines file, one per update; empty: none
  int command_wait_ms = 2000;  // longest wait for a new episode's command
};

class LearnerService {
 public:
  LearnerService(const Options& o, policy::CompactVla base)
      : options_(o),
        learner_(std::move(base), o.learner),
        participant_({.name = "ttvla-learner"}),
        observations_(participant_),
        actions_(participant_),
        progress_(participant_),
        commands_(participant_),
        deltas_(participant_) {
    if (!o.diagnostics.empty()) {
      diagnostics_.open(o.diagnostics, std::ios::app);
      if (!diagnostics_) throw std::runtime_error("--diagnostics " + o.diagnostics + ": cannot open for appending");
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
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (!shutdown_requested() && std::chrono::steady_clock::now() < deadline && !missing().empty())
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (const std::string absent = missing(); !absent.empty() && !shutdown_requested())
      spdlog::warn("not matched after 60 s: {}; going on, episodes may lose their first steps", absent);
    spdlog::info("ready on domain {}: mode {}, base model {}, K {}, lr {}, epochs {}, eps {}, {} {}, LoRA {} (r {}, alpha {})",
                 participant_.domain_id(), options_.mode, learner_.base_model_id(), options_.learner.buffer.batch_size,
                 options_.mode == "deploy" ? options_.learner.deploy.lr : options_.learner.ppo.adam.lr,
                 options_.learner.ppo.epochs, options_.learner.ppo.clip_eps,
                 options_.mode == "deploy" ? "credit" : "advantage",
                 options_.mode == "deploy" ? options_.credit : options_.advantage, options_.lora_layers,
                 options_.learner.lora.config.rank, options_.learner.lora.config.alpha);
    while (!shutdown_requested()) {
      bool busy = false;
      msg::EpisodeCommand c;
      while (commands_.try_take(c))
        if (c.kind() == msg::START) commands_by_episode_[c.episode_id()] = c;
      while (observations_.try_take(obs_)) busy = true, on_observation(obs_);
      msg::Action a;
      while (actions_.try_take(a)) busy = true, on_action(a);
      msg::Progress p;
      while (progress_.try_take(p)) busy = true, on_progress(p);
      publish_updates();
      // Nothing came: wait a little for the next frame (the other topics are polled at least
      // every millisecond, which bounds the added latency of an update).
      if (!busy && observations_.take(obs_, std::chrono::milliseconds(1))) on_observation(obs_);
    }
    if (learner_.episode()) finish_episode();
    spdlog::info("shutting down: {} adapters published in {} episodes; rejected: {}", published_, episodes_,
                 rejects_summary());
  }

 private:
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
    auto it = commands_by_episode_.find(episode);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(options_.command_wait_ms);
    while (it == commands_by_episode_.end() && std::chrono::steady_clock::now() < deadline && !shutdown_requested()) {
      msg::EpisodeCommand c;
      if (commands_.take(c, std::chrono::milliseconds(20)) && c.kind() == msg::START) commands_by_episode_[c.episode_id()] = c;
      it = commands_by_episode_.find(episode);
    }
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
    const policy::VlaInput in{o.pixels().data(), static_cast<int>(o.width()), static_cast<int>(o.height()),
                              o.proprio().data(), &tokens};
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
    learner::ActionPart part{a.episode_id(), a.step(), std::vector<uint8_t>(a.tokens().begin(), a.tokens().end()),
                             a.logp(), a.adapter_version()};
    count(learner_.add_action(part), bad_actions_, a.episode_id(), a.step());
  }

  void on_progress(const msg::Progress& p) {
    if (!ensure_episode(p.episode_id())) return count(learner::Verdict::old_episode, bad_progress_, p.episode_id(), p.step());
    count(learner_.add_progress({p.episode_id(), p.step(), p.estimate()}), bad_progress_, p.episode_id(), p.step());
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

  Options options_;
  learner::TestTimeLearner learner_;
  dds::Participant participant_;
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
  uint64_t published_ = 0, episodes_ = 0, updates_ = 0, undone_at_start_ = 0;
  double advantages_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  init_logging("ttvla-learner");
  Options o;
  auto& L = o.learner;
  int k = 8;
  CLI::App app{"ttvla-learner: test-time PPO on the policy's LoRA adapter, as a DDS participant"};
  app.add_option("--weights", o.weights, "base weights (.safetensors), the inference service's")->capture_default_str();
  app.add_option("--update-interval", k, "K: transitions per update")->capture_default_str()->check(CLI::Range(1, 1024));
  float lr = 0;
  app.add_option("--lr", lr, "AdamW learning rate (default 1e-4; --mode deploy: 3e-4)")->check(CLI::PositiveNumber);
  app.add_option("--clip-eps", L.ppo.clip_eps, "PPO ratio clip")->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--epochs", L.ppo.epochs, "gradient steps per update")->capture_default_str()->check(CLI::Range(1, 64));
  app.add_option("--max-grad-norm", L.ppo.max_grad_norm, "global-norm gradient clip (<= 0: none)")->capture_default_str();
  app.add_option("--advantage", o.advantage,
                  "progress (adv = r_t), centered (r_t minus the update's mean), gae, random-sign (+-r_t: a "
                  "control), ttrl (the TTRL baseline: majority-vote pseudo-labels, no progress), or entropy (the Tent-style "
                  "baseline: minimise the action distributions' entropy, no progress)")
      ->capture_default_str()
      ->check(CLI::IsMember(learner::advantage_option_names()));
  int ttrl_candidates = 8;
  app.add_option("--ttrl-candidates", ttrl_candidates, "--advantage ttrl: actions sampled per step for the vote")
      ->capture_default_str()
      ->check(CLI::Range(2, 64));
  app.add_option("--gamma", L.ppo.gae.gamma, "GAE discount")->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--lambda", L.ppo.gae.lambda, "GAE lambda")->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--gae-horizon", L.ppo.gae.horizon, "GAE truncation (steps)")->capture_default_str();
  app.add_option("--mode", o.mode, "ttvla: the paper's per-episode learner; deploy: the deployment-time learner "
                                  "(replay of the task's finished episodes, group baseline, KL penalty, guard)")
      ->capture_default_str()
      ->check(CLI::IsMember({"ttvla", "deploy"}));
  auto& D = L.deploy;
  app.add_option("--credit", o.credit, "deploy: advantage of a step, to-go (progress still to come), episode (the episode's return) "
                                      "or step (r_t), each against the replay's mean at that step")
      ->capture_default_str()
      ->check(CLI::IsMember(learner::credit_names()));
  app.add_option("--replay-episodes", D.replay_episodes, "deploy: finished episodes kept")->capture_default_str()->check(CLI::Range(1, 1000));
  app.add_option("--minibatch", D.minibatch, "deploy: transitions per gradient step")->capture_default_str()->check(CLI::Range(1, 4096));
  app.add_option("--kl-coef", D.kl_coef, "deploy: beta of the KL(adapted || base) penalty")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--kl-max", D.kl_max, "deploy: a step that takes KL to the base beyond this (nats) is undone")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--warmup-episodes", D.warmup_episodes, "deploy: episodes with the base policy that measure its return")->capture_default_str()->check(CLI::Range(0, 1000));
  app.add_option("--guard-window", D.guard_window, "deploy: episodes in the guard's rolling window")->capture_default_str()->check(CLI::Range(1, 1000));
  app.add_option("--guard-z", D.guard_z, "deploy: the rollback margin in standard errors of the difference of the two means, where larger than --guard-margin")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--guard-margin", D.guard_margin, "deploy: roll back when the window's mean progress return is this far below the base's")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--command-wait-ms", o.command_wait_ms, "longest wait for a new episode's EpisodeCommand")
      ->capture_default_str()
      ->check(CLI::Range(0, 60000));
  app.add_option("--diagnostics", o.diagnostics, "append one JSON line per update (statistics, KL to the base, entropy) to this file");
  app.add_option("--lora-layers", o.lora_layers, "adapted layers (must match the inference service)")->capture_default_str();
  app.add_option("--lora-rank", L.lora.config.rank, "LoRA rank")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--lora-alpha", L.lora.config.alpha, "LoRA alpha")->capture_default_str();
  app.add_option("--lora-seed", L.lora_seed, "seed of the initial A")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  install_shutdown_handlers();
  try {
    L.buffer.batch_size = static_cast<size_t>(k);
    L.buffer.max_lag = std::max<uint32_t>(16, 2 * k);
    // TTRL keeps the plain reward advantage: its pseudo-labels are the reward.
    if (o.advantage == "ttrl")
      L.ttrl_candidates = ttrl_candidates;
    else if (o.advantage == "entropy")
      L.entropy_minimisation = true;
    else
      L.ppo.advantage = learner::advantage_mode_from_name(o.advantage);
    L.lora.layers = policy::parse_layer_list(o.lora_layers);
    L.mode = learner::learner_mode_from_name(o.mode);
    if (lr > 0) (L.mode == learner::LearnerMode::deploy ? L.deploy.lr : L.ppo.adam.lr) = lr;
    D.credit = learner::credit_from_name(o.credit);
    LearnerService(o, policy::CompactVla::load(o.weights)).run();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  return 0;
}
