// `ttvla bench loop`: the TT-VLA loop's speed, in one run.
//   learner_update_ms_p50         one PPO update on the LoRA adapter (K = 8 transitions)
//   deploy_update_ms_p50          one update of the deployment learner (--mode deploy: a minibatch
//                                 of 64 replayed transitions with the KL penalty), fed the same
//                                 episodes beside TT-VLA's learner (it does not act)
//   reward_ms_p50                 the progress estimator per 640x480 frame (learned: resize, trunk
//                                 and head; oracle_reward_ms_p50: staged progress from sim state)
//   loop_steps_per_s_inprocess    Env + Actor + estimator + TestTimeLearner in this process, no DDS
//   loop_steps_per_s_distributed  the same components as four processes in lockstep through DDS
//                                 (`ttvla eval --arms ttvla`), from each episode's wall time
//   estimator_calls_per_episode   frames scored per episode (TT-VLA's reference code re-scores
//                                 the prefix: ~1,680 for 160 steps)
//   loop_steps_per_s_secure       with --secure: the distributed loop with DDS Security
//                                 (deploy/security/make-security.sh); secure_per_plain its ratio
// Both loops run the same episodes (task training, seeds 0.., horizon 160) with the shipped weights.
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

#include <unistd.h>

#include "commands.h"
#include "process.h"
#include "ttvla/learner/test_time_learner.h"
#include "ttvla/policy/actor.h"
#include "ttvla/progress/progress_net.h"
#include "ttvla/sim/env.h"

namespace ttvla::cli {
namespace {

using Clock = std::chrono::steady_clock;
double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

}  // namespace

void run_bench_loop(const CellFiles& files, const std::string& json_path, int episodes, const std::string& weights,
                    const std::string& progress_weights, bool secure) {
  const sim::Catalog catalog = sim::load_catalog(files.catalog);
  const sim::TaskSuite suite = sim::TaskSuite::load(files.tasks);
  const policy::CompactVla base = policy::CompactVla::load(weights);
  policy::Actor actor(base, {});
  learner::TestTimeLearner learner(base, {});
  learner::TestTimeLearnerConfig deploy_config;
  deploy_config.mode = learner::LearnerMode::deploy;
  deploy_config.deploy.warmup_episodes = 0;  // learning from the second episode on
  learner::TestTimeLearner deploy(base, deploy_config);
  const progress::ProgressNet progress_net = progress::ProgressNet::load(progress_weights);
  progress::ProgressEstimator estimator(progress_net);
  sim::Env env(catalog, suite);
  const int horizon = sim::kDefaultHorizonSteps;

  std::vector<double> update_ms, deploy_ms, reward_ms, oracle_ms, episode_s;
  int calls = 0;
  std::vector<learner::AdapterUpdate> updates;
  for (int e = 0; e < episodes; ++e) {
    const auto t0 = Clock::now();
    double beside_ms = 0;  // spent in the deploy learner
    env.reset("training", static_cast<uint64_t>(e));
    actor.start_episode(static_cast<uint64_t>(e));
    learner.begin_episode(static_cast<uint64_t>(e) + 1, horizon, false);
    deploy.begin_episode(static_cast<uint64_t>(e) + 1, horizon, /*continual=*/e > 0);
    const std::vector<int32_t> instruction = base.tokenizer.encode(env.instruction());
    estimator.reset(env.instruction());
    calls = 0;
    for (int t = 0; t <= horizon; ++t) {
      const sim::Proprio proprio = env.proprio();
      const policy::VlaInput in{env.rgb().data(), env.width(), env.height(), proprio.data(), &instruction};
      const auto r0 = Clock::now();
      const double p = estimator.score(env.rgb().data(), env.width(), env.height());
      const auto r1 = Clock::now();
      (void)env.staged_progress();
      reward_ms.push_back(ms_between(r0, r1));
      oracle_ms.push_back(ms_between(r1, Clock::now()));
      ++calls;
      learner.add_observation(e + 1, t, in);
      learner.add_progress({static_cast<uint64_t>(e) + 1, static_cast<uint32_t>(t), p});
      const auto side0 = Clock::now();
      deploy.add_observation(e + 1, t, in);
      deploy.add_progress({static_cast<uint64_t>(e) + 1, static_cast<uint32_t>(t), p});
      beside_ms += ms_between(side0, Clock::now());
      const auto u0 = Clock::now();
      updates.clear();
      learner.update(updates);
      if (!updates.empty()) {
        update_ms.push_back(ms_between(u0, Clock::now()));
        actor.set_adapter(updates.back().adapter, "in-process update");
      }
      const auto d0 = Clock::now();
      updates.clear();
      deploy.update(updates);
      const double d_ms = ms_between(d0, Clock::now());
      beside_ms += d_ms;
      if (!updates.empty() && updates.back().stats.applied) deploy_ms.push_back(d_ms);
      if (t == horizon) break;
      const policy::ActResult a = actor.act(env.rgb().data(), env.width(), env.height(), proprio.data(),
                                            env.instruction(), t);
      learner.add_action({static_cast<uint64_t>(e) + 1, static_cast<uint32_t>(t),
                          std::vector<uint8_t>(a.tokens.begin(), a.tokens.end()), a.logp, learner.version()});
      const auto side1 = Clock::now();
      deploy.add_action({static_cast<uint64_t>(e) + 1, static_cast<uint32_t>(t),
                         std::vector<uint8_t>(a.tokens.begin(), a.tokens.end()), a.logp, learner.version()});
      beside_ms += ms_between(side1, Clock::now());
      sim::Action action;
      for (int d = 0; d < sim::kActionDims; ++d) action.values[d] = a.action[d];
      env.step(action);
    }
    // The loop's own time: the deploy learner beside it is not part of TT-VLA's loop.
    episode_s.push_back((ms_between(t0, Clock::now()) - beside_ms) / 1000.0);
  }

  nlohmann::json j;
  j["episodes"] = episodes;
  j["horizon_steps"] = horizon;
  j["estimator"] = "learned";
  j["progress_model_id"] = progress_net.model_id();
  j["learner_update_ms_p50"] = percentile(update_ms, 0.5);
  j["learner_update_ms_p90"] = percentile(update_ms, 0.9);
  if (!deploy_ms.empty()) {  // none with a single episode: its first has nothing to replay
    j["deploy_update_ms_p50"] = percentile(deploy_ms, 0.5);
    j["deploy_update_ms_p90"] = percentile(deploy_ms, 0.9);
    j["deploy_per_ttvla_update"] = j["deploy_update_ms_p50"].get<double>() / j["learner_update_ms_p50"].get<double>();
  }
  j["reward_ms_p50"] = percentile(reward_ms, 0.5);
  j["reward_ms_p90"] = percentile(reward_ms, 0.9);
  j["oracle_reward_ms_p50"] = percentile(oracle_ms, 0.5);
  j["estimator_calls_per_episode"] = calls;
  j["loop_steps_per_s_inprocess"] = horizon / percentile(episode_s, 0.5);

  // Distributed: the same episodes through `ttvla eval` (sim, inference, reward, learner); with
  // `secure`, once more with DDS Security (authentication, access control, encryption).
  const std::string out = (std::filesystem::temp_directory_path() / ("ttvla-bench-loop-" + std::to_string(getpid()))).string();
  auto distributed_steps_per_s = [&](const std::string& security_dir) {
    std::filesystem::remove_all(out);
    if (!security_dir.empty()) setenv("TTVLA_SECURITY_DIR", security_dir.c_str(), 1);
    {
      const auto eval = start_service(executable_dir() + "/ttvla",
                                      {"eval", "--policy", "vla", "--weights", weights, "--arms", "ttvla", "--estimator",
                                       "learned", "--progress-weights", progress_weights, "--suite", "training",
                                       "--trials", std::to_string(episodes), "--seed", "0", "--out", out},
                                      out + ".log");
      while (eval->running()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
      unsetenv("TTVLA_SECURITY_DIR");
      if (eval->exit_code() != 0)
        throw std::runtime_error("the distributed loop failed: " + eval->exit_description() + " (log: " + out + ".log)");
    }
    std::vector<double> wall_s;
    std::ifstream records(out + "/episodes.jsonl");
    for (std::string line; std::getline(records, line);) wall_s.push_back(nlohmann::json::parse(line)["wall_s"].get<double>());
    if (wall_s.empty()) throw std::runtime_error("the distributed loop wrote no episodes (" + out + ")");
    std::filesystem::remove_all(out);
    return horizon / percentile(wall_s, 0.5);
  };
  j["loop_steps_per_s_distributed"] = distributed_steps_per_s("");
  j["distributed_per_inprocess"] = j["loop_steps_per_s_distributed"].get<double>() / j["loop_steps_per_s_inprocess"].get<double>();
  if (secure) {
    const std::string security_dir = out + "-security";
    const std::string make = std::string(TTVLA_SOURCE_DIR) + "/deploy/security/make-security.sh " + security_dir + " >/dev/null";
    if (std::system(make.c_str()) != 0) throw std::runtime_error("could not make the security files: " + make);
    j["loop_steps_per_s_secure"] = distributed_steps_per_s(security_dir);
    j["secure_per_plain"] = j["loop_steps_per_s_secure"].get<double>() / j["loop_steps_per_s_distributed"].get<double>();
    std::filesystem::remove_all(security_dir);
  }
  j["targets"] = {{"learner_update_ms_p50", 10.0}, {"deploy_update_ms_p50", 10.0}, {"reward_ms_p50", 10.0}, {"loop_steps_per_s_distributed", 50.0},
                  {"distributed_per_inprocess", 0.8}, {"estimator_calls_per_episode", horizon}};
  std::printf("%s\n", j.dump(2).c_str());
  if (!json_path.empty()) std::ofstream(json_path) << j.dump(2) << "\n";
}

}  // namespace ttvla::cli
