// ttvla-reward: the progress service. For every observation step of an episode it publishes one
// Progress (p_t in [0, 1], the estimator's name, latency) on ttvla/progress; the learner turns
// them into rewards r_t = p_(t+1) - p_t. Any other process that publishes ttvla/progress with the
// same contract can replace this one (see docs/PROGRESS.md).
//
// Estimators:
//   learned  progress/ProgressNet on the observation's pixels and instruction only, frozen;
//            one trunk pass per new frame (the episode's first frame is kept). Says "learned".
//   oracle   the simulator's staged progress (sim/progress.h) from SimState: privileged ground
//            truth, an upper bound for tests and ablations; every message says "oracle".
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>

#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/policy/actor.h"
#include "ttvla/progress/progress_net.h"

namespace {

using namespace ttvla;
using Clock = std::chrono::steady_clock;

uint32_t micros_since(Clock::time_point t) {
  return static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t).count());
}

int run_oracle() {
  dds::Participant participant({.name = "ttvla-reward"});
  dds::Reader<msg::SimState> states(participant);
  dds::Writer<msg::Progress> progress(participant);
  spdlog::info("ready on domain {}: estimator oracle (privileged simulator state)", participant.domain_id());
  msg::SimState s;
  uint64_t published = 0;
  while (!shutdown_requested()) {
    if (!states.take(s, std::chrono::milliseconds(200))) continue;
    const auto received = Clock::now();
    msg::Progress& p = progress.sample();
    p.episode_id(s.episode_id());
    p.step(s.step());
    p.estimate(s.staged_progress());
    p.estimator("oracle");
    p.latency_us(micros_since(received));
    if (progress.write(p)) ++published;
  }
  spdlog::info("shutting down: {} progress messages; {} sim states rejected", published, states.reject_count());
  return 0;
}

// One episode at a time: a new episode id resets the estimator, and the first observation that
// arrives for it is its o_0 (in lockstep that is step 0). Observations of an episode that ended,
// repeated or older steps are rejected with a reason and counted: memory stays one episode.
int run_learned(const std::string& weights) {
  const progress::ProgressNet net = progress::ProgressNet::load(weights);
  progress::ProgressEstimator estimator(net);
  dds::Participant participant({.name = "ttvla-reward"});
  dds::Reader<msg::Observation> observations(participant);
  dds::Writer<msg::Progress> progress(participant);
  spdlog::info("ready on domain {}: estimator learned ({}, model_id {})", participant.domain_id(), weights,
               net.model_id());
  msg::Observation o;
  uint64_t published = 0, episode = 0;
  dds::RejectStats rejected("observation");  // this service's own checks, by reason
  int64_t last_step = -1;
  bool in_episode = false;
  constexpr size_t kRememberedEpisodes = 64;
  std::vector<uint64_t> finished;  // recent episode ids (bounded), to reject their late samples
  finished.reserve(kRememberedEpisodes + 1);
  auto reject = [&](const char* reason, const std::string& why) {
    rejected.count({reason, "episode " + std::to_string(o.episode_id()) + ", step " + std::to_string(o.step()) + ": " + why});
  };
  while (!shutdown_requested()) {
    if (!observations.take(o, std::chrono::milliseconds(200))) continue;
    const auto received = Clock::now();
    if (!in_episode || o.episode_id() != episode) {
      if (std::find(finished.begin(), finished.end(), o.episode_id()) != finished.end()) {
        reject("ended_episode", "its episode has ended");
        continue;
      }
      if (in_episode) {
        finished.push_back(episode);
        if (finished.size() > kRememberedEpisodes) finished.erase(finished.begin());
      }
      try {
        estimator.reset(o.instruction().to_string());
      } catch (const std::exception& e) {
        reject("bad_instruction", e.what());
        in_episode = false;
        continue;
      }
      if (o.step() != 0) spdlog::warn("episode {}: first observation is step {}; taking it as o_0", o.episode_id(), o.step());
      episode = o.episode_id(), in_episode = true, last_step = -1;
    }
    if (static_cast<int64_t>(o.step()) <= last_step) {
      reject("stale_step", "after step " + std::to_string(last_step) + " (duplicate or late)");
      continue;
    }
    float p = 0;
    try {
      p = estimator.score(o.pixels().data(), static_cast<int>(o.width()), static_cast<int>(o.height()));
    } catch (const std::exception& e) {
      reject("bad_frame", e.what());
      continue;
    }
    last_step = o.step();
    msg::Progress& out = progress.sample();
    out.episode_id(o.episode_id());
    out.step(o.step());
    out.estimate(p);
    out.estimator("learned");
    out.latency_us(micros_since(received));
    if (progress.write(out)) ++published;
  }
  spdlog::info("shutting down: {} progress messages; observations rejected here: {}; by the reader: {}", published,
               rejected.summary(), observations.reject_count());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  init_logging("ttvla-reward");
  std::string estimator = "learned", weights = policy::default_model_path("progress.safetensors");
  CLI::App app{"ttvla-reward: task progress of each observation, for the learner's rewards"};
  app.add_option("--estimator", estimator, "progress estimator: learned (pixels + instruction) or oracle (sim state)")
      ->capture_default_str()
      ->check(CLI::IsMember({"learned", "oracle"}));
  app.add_option("--weights", weights, "--estimator learned: weights (.safetensors)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  install_shutdown_handlers();
  try {
    return estimator == "learned" ? run_learned(weights) : run_oracle();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
}
