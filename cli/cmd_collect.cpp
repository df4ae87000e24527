// `ttvla collect`: episodes of a suite into a dataset folder (dataset.h), each step labelled with
// the scripted expert's action and the staged progress. The executed action is the expert's,
// optionally perturbed DART-style so that the data shows recoveries (Perturbation below), or
// the compact VLA's (--policy vla): DAgger-style rollouts, with the states the policy itself
// reaches, its failures included, labelled by the expert (replanning from each state; a rollout
// ends early when the object falls off the table or out of reach). Both feed behaviour cloning
// and the learned progress estimator.
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <stdexcept>

#include "commands.h"
#include "demo_data.h"
#include "ttvla/common/rng.h"
#include "ttvla/policy/actor.h"
#include "ttvla/sim/dataset.h"
#include "ttvla/sim/env.h"

namespace ttvla::cli {
namespace {

struct PerturbationOptions {
  double action_noise_m = 0.0;  // Gaussian, per step and axis, on the executed translation
  double yaw_noise_rad = 0.0;
  double gripper_flip_prob = 0.0;
  double push_prob = 0.0;
  double push_m = 0.015;
  double wander_prob = 0.0;
  int wander_max_steps = 12;
};

// Perturbs the executed action of one episode, from the episode's own stream. Each kind draws
// only when it is on, so a set made without it replays exactly.
class Perturbation {
 public:
  Perturbation(const PerturbationOptions& o, uint64_t episode_seed) : o_(o), rng_(Rng(episode_seed).fork(7)) {
    // A wander: the episode starts by driving the gripper for 4..wander_max_steps steps toward
    // a random point of the workspace, low ones included. A policy that drifts ends up in such
    // states (low, far from the object); demonstrations alone never show them, so a low
    // gripper would always mean "at the object".
    if (o_.wander_prob > 0 && rng_.uniform() < o_.wander_prob) {
      wander_steps_left_ = 4 + static_cast<int>(rng_.below(static_cast<uint32_t>(o_.wander_max_steps - 3)));
      wander_target_m_ = {rng_.uniform(-0.15, 0.15), rng_.uniform(-0.18, 0.18), rng_.uniform(0.03, 0.12)};
    }
  }

  void apply(const sim::Proprio& proprio, sim::Action& a) {
    if (wander_steps_left_ > 0) {
      for (int d = 0; d < 3; ++d) a.values[d] = std::clamp(wander_target_m_[d] - proprio[d], -kWanderStepM, kWanderStepM);
      a.values[5] = 0.0;
      --wander_steps_left_;
    }
    for (int d = 0; d < 3; ++d) a.values[d] += rng_.normal(0.0, o_.action_noise_m);
    if (o_.yaw_noise_rad > 0) a.values[5] += rng_.normal(0.0, o_.yaw_noise_rad);
    // A push: the same offset for 2-4 steps, centimetres off course (white noise averages out
    // within millimetres), so the data shows the expert returning from where a policy drifts.
    if (push_steps_left_ == 0 && o_.push_prob > 0 && rng_.uniform() < o_.push_prob) {
      push_steps_left_ = 2 + static_cast<int>(rng_.below(3));
      const double angle = rng_.uniform(0.0, 2.0 * 3.14159265358979);
      push_m_ = {o_.push_m * std::cos(angle), o_.push_m * std::sin(angle), rng_.uniform(-0.5, 0.5) * o_.push_m};
    }
    if (push_steps_left_ > 0) {
      for (int d = 0; d < 3; ++d) a.values[d] += push_m_[d];
      --push_steps_left_;
    }
    // A flipped gripper command for 1-3 steps: a spurious close (or open) to recover from.
    if (flipped_steps_left_ == 0 && o_.gripper_flip_prob > 0 && rng_.uniform() < o_.gripper_flip_prob)
      flipped_steps_left_ = 1 + static_cast<int>(rng_.below(3));
    if (flipped_steps_left_ > 0) {
      a.values[6] = -a.values[6];
      --flipped_steps_left_;
    }
  }

 private:
  static constexpr double kWanderStepM = 0.04;  // per axis and step: the cell's translation limit
  const PerturbationOptions& o_;
  Rng rng_;
  int wander_steps_left_ = 0, push_steps_left_ = 0, flipped_steps_left_ = 0;
  Eigen::Vector3d wander_target_m_ = Eigen::Vector3d::Zero(), push_m_ = Eigen::Vector3d::Zero();
};

struct CollectOptions {
  CellFiles files;
  std::string suite = "training";
  int episodes = 10;
  uint64_t seed = 0;
  std::string out;
  std::string frame_size = "128x96";  // the compact VLA's input size (640x480 / 5)
  PerturbationOptions perturb;
  std::string policy = "expert";  // who acts: expert or vla (labels are always the expert's)
  std::string weights = policy::default_model_path();
  float temperature = 1.0f;
  double expert_mix = 0.0;  // --policy vla: per-step probability that the expert's action runs (DAgger's beta)
  double approach_gain = 1.0;  // the expert's (sim::ExpertParams::approach_gain), acting or labelling
};

// Past these the target object has fallen off the table or been knocked out of the workspace
// (objects start within 8 cm of the table centre): nothing the arm does matters any more, so a
// rollout ends there rather than teach labels from an unreachable state.
constexpr double kOffTableZM = -0.02;
constexpr double kWorkspaceRadiusM = 0.3;

bool object_out_of_reach(const Eigen::Vector3d& p) {
  return p.z() < kOffTableZM || p.head<2>().norm() > kWorkspaceRadiusM;
}

void run_collect(const CollectOptions& o) {
  int fw = 0, fh = 0;
  if (std::sscanf(o.frame_size.c_str(), "%dx%d", &fw, &fh) != 2 || fw <= 0 || fh <= 0 || fw > 640 || fh > 480)
    throw std::invalid_argument("--frame-size '" + o.frame_size + "': expected WxH with 1..640 x 1..480");
  if (o.episodes <= 0) throw std::invalid_argument("--episodes must be > 0");
  if (o.perturb.action_noise_m < 0 || o.perturb.action_noise_m > 0.05) throw std::invalid_argument("--action-noise must be in [0, 0.05] m");
  if (o.perturb.yaw_noise_rad < 0 || o.perturb.yaw_noise_rad > 0.5) throw std::invalid_argument("--yaw-noise must be in [0, 0.5] rad");
  if (o.perturb.gripper_flip_prob < 0 || o.perturb.gripper_flip_prob > 0.5) throw std::invalid_argument("--gripper-flip must be in [0, 0.5]");
  if (o.perturb.push_prob < 0 || o.perturb.push_prob > 0.5) throw std::invalid_argument("--push must be in [0, 0.5]");
  if (o.perturb.push_m < 0 || o.perturb.push_m > 0.04) throw std::invalid_argument("--push-size must be in [0, 0.04] m");
  if (o.perturb.wander_prob < 0 || o.perturb.wander_prob > 1) throw std::invalid_argument("--wander must be in [0, 1]");
  if (o.perturb.wander_max_steps < 4 || o.perturb.wander_max_steps > 80) throw std::invalid_argument("--wander-steps must be in [4, 80]");
  if (!(o.approach_gain >= 0.1 && o.approach_gain <= 1)) throw std::invalid_argument("--approach-gain must be in [0.1, 1]");
  if (o.expert_mix < 0 || o.expert_mix > 1) throw std::invalid_argument("--expert-mix must be in [0, 1]");
  if (o.expert_mix > 0 && o.policy != "vla") throw std::invalid_argument("--expert-mix needs --policy vla");
  const sim::Catalog catalog = sim::load_catalog(o.files.catalog);
  const sim::TaskSuite suite = sim::TaskSuite::load(o.files.tasks);
  const std::vector<std::string> tasks = suite.resolve_suite(o.suite);
  std::filesystem::create_directories(o.out);

  std::unique_ptr<policy::Actor> actor;
  if (o.policy == "vla") {
    policy::ActorConfig config;
    config.temperature = o.temperature;
    config.sampling_seed = o.seed;
    actor = std::make_unique<policy::Actor>(policy::CompactVla::load(o.weights), config);
  }

  sim::Env env(catalog, suite);
  cv::Mat small(fh, fw, CV_8UC3);
  std::vector<sim::DemoEpisodeInfo> infos;
  ProgressBar bar("episodes", o.episodes);
  int successes = 0;
  for (int i = 0; i < o.episodes; ++i) {
    const std::string& task = tasks[i % tasks.size()];
    const uint64_t seed = o.seed + static_cast<uint64_t>(i);
    env.reset(task, seed);
    Perturbation perturbation(o.perturb, seed);
    if (actor) actor->start_episode(seed);
    Rng mix_rng = Rng(seed).fork(11);
    // Labelling another policy's states, the expert re-derives its phase from them and asks for
    // the precision of a grasp, not of its own approach (expert.h).
    sim::ExpertParams expert_params = actor ? sim::labelling_expert_params() : sim::ExpertParams{};
    expert_params.approach_gain = o.approach_gain;
    sim::ScriptedExpert expert(expert_params);
    sim::DemoEpisode ep;
    ep.frame_width = fw;
    ep.frame_height = fh;
    ep.instruction = env.instruction();
    while (!env.done()) {
      if (actor && object_out_of_reach(env.physics().object_pose(0).translation())) break;
      sim::DemoStep s;
      cv::Mat full(env.height(), env.width(), CV_8UC3, const_cast<uint8_t*>(env.rgb().data()));
      cv::resize(full, small, small.size(), 0, 0, cv::INTER_AREA);
      s.rgb.assign(small.data, small.data + small.total() * 3);
      s.proprio = env.proprio();
      const Eigen::Vector3d object = env.physics().object_pose(0).translation();
      s.object_position_m = {float(object.x()), float(object.y()), float(object.z())};
      const sim::SuccessCheck check = env.check_success();
      const bool grasped = env.physics().object_grasped(0);
      s.stage = check.success ? 3 : (grasped && check.xy_distance_m <= check.xy_limit_m) ? 2 : grasped ? 1 : 0;
      const sim::Action label = expert.act(env.expert_input());
      s.expert_phase = expert_phase_index(expert.phase());
      s.progress = static_cast<float>(env.staged_progress());
      sim::Action executed = label;
      if (actor && !(o.expert_mix > 0 && mix_rng.uniform() < o.expert_mix)) {
        const policy::ActResult a = actor->act(full.data, env.width(), env.height(), s.proprio.data(),
                                               env.instruction(), static_cast<uint32_t>(ep.steps.size()));
        for (int d = 0; d < sim::kActionDims; ++d) executed.values[d] = a.action[d];
      }
      perturbation.apply(s.proprio, executed);
      for (int d = 0; d < 7; ++d) {
        s.expert_action[d] = static_cast<float>(label.values[d]);
        s.action[d] = static_cast<float>(executed.values[d]);
      }
      ep.steps.push_back(std::move(s));
      env.step(executed);
    }
    const sim::SuccessCheck final_check = env.check_success();
    successes += final_check.success;
    char name[64];
    std::snprintf(name, sizeof(name), "episode_%06d.ttvd.zst", i);
    sim::write_demo_episode(o.out + "/" + name, ep);
    infos.push_back({name, task, env.instruction(), env.setup().objects[0].id, env.setup().receptacles[0].id, seed,
                     static_cast<int>(ep.steps.size()), final_check.success});
    // The manifest is rewritten after each episode so a stopped run keeps what it collected.
    sim::write_demo_manifest(o.out, fw, fh, infos);
    bar.update(i + 1, "success " + std::to_string(100 * successes / (i + 1)) + "%");
  }
  std::printf("collected %d episodes (%d successful) into %s\n", o.episodes, successes, o.out.c_str());
}

}  // namespace

void add_collect_command(CLI::App& app) {
  auto opts = std::make_shared<CollectOptions>();
  CLI::App* cmd = app.add_subcommand("collect", "collect expert-labelled episodes (expert or VLA acting) into a dataset");
  opts->files.add_options(cmd);
  cmd->add_option("--suite", opts->suite, "suite or task id")->capture_default_str();
  cmd->add_option("--episodes", opts->episodes, "number of episodes")->capture_default_str();
  cmd->add_option("--seed", opts->seed, "seed of the first episode (episode i uses seed + i)")->capture_default_str();
  cmd->add_option("--out", opts->out, "dataset folder")->required();
  cmd->add_option("--frame-size", opts->frame_size, "stored frame size WxH (resized from 640x480)")->capture_default_str();
  cmd->add_option("--action-noise", opts->perturb.action_noise_m, "DART noise std on executed translation (m)")->capture_default_str();
  cmd->add_option("--yaw-noise", opts->perturb.yaw_noise_rad, "DART noise std on executed yaw (rad)")->capture_default_str();
  cmd->add_option("--gripper-flip", opts->perturb.gripper_flip_prob,
                  "probability per step of flipping the executed gripper command for 1-3 steps")
      ->capture_default_str();
  cmd->add_option("--push", opts->perturb.push_prob, "probability per step of a push: one offset for 2-4 steps")
      ->capture_default_str();
  cmd->add_option("--push-size", opts->perturb.push_m, "push offset per step (m, horizontal; vertical up to half)")
      ->capture_default_str();
  cmd->add_option("--wander", opts->perturb.wander_prob,
                  "probability that an episode starts by driving to a random point (low ones included)")
      ->capture_default_str();
  cmd->add_option("--wander-steps", opts->perturb.wander_max_steps, "longest wander (steps)")->capture_default_str();
  cmd->add_option("--policy", opts->policy, "who acts: the expert, or the compact VLA (labels stay the expert's)")
      ->check(CLI::IsMember({"expert", "vla"}))
      ->capture_default_str();
  cmd->add_option("--weights", opts->weights, "--policy vla: base weights")->capture_default_str();
  cmd->add_option("--temperature", opts->temperature, "--policy vla: sampling temperature")->capture_default_str();
  cmd->add_option("--expert-mix", opts->expert_mix,
                  "--policy vla: probability per step that the expert's action runs instead (DAgger's beta)")
      ->capture_default_str();
  cmd->add_option("--approach-gain", opts->approach_gain,
                  "share of the remaining xy error the expert's approach closes per step (1: at once; 0.5: "
                  "slowing near the object, more frames of fine alignment)")
      ->capture_default_str();
  cmd->callback([opts] { run_collect(*opts); });
}

}  // namespace ttvla::cli
