// `ttvla bench sim`: the cell's speed figures, all measured in one run, printed and written as
// JSON, with the machine's floor (memcpy of one frame) next to them so figures read as ratios.
//   physics_substeps_per_s  ODE substeps per second during expert episodes (no rendering)
//   render_ms_p50           one 640x480 frame, both passes (colour + segmentation), readback included
//   env_step_ms_p50         physics + render + publishing Observation and SimState, per control step
//   obs_latency_us_p50      one Observation from this process to another (one-way, ping-pong / 2)
//   frame_memcpy_us         memcpy of one 921,600-byte frame (the floor)
//   eigen_sgemm_256_gflops  Eigen SGEMM at the SIMD level of this build (the numeric floor)
#include <nlohmann/json.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <fstream>
#include <memory>
#include <thread>

#include <unistd.h>

#include "commands.h"
#include "process.h"
#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/domain_lease.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/latency.h"
#include "ttvla/dds/participant.h"
#include "ttvla/policy/actor.h"
#include "ttvla/sim/env.h"

namespace ttvla::cli {

namespace {

using Clock = std::chrono::steady_clock;


struct BenchOptions {
  CellFiles files;
  std::string what;
  std::string json_path;
  int episodes = 3;
  int iterations = 200;
  int rounds = 10;
  int rate = 10000;
  std::string weights = policy::default_model_path();
  std::string progress_weights = policy::default_model_path("progress.safetensors");
  bool secure = false;
};

double measure_frame_memcpy_us() {
  std::vector<uint8_t> src(640 * 480 * 3, 7), dst(src.size());
  std::vector<double> us;
  for (int i = 0; i < 400; ++i) {
    src[i] = static_cast<uint8_t>(i);
    const auto t0 = Clock::now();
    std::memcpy(dst.data(), src.data(), src.size());
    us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    if (dst[i] != src[i]) std::abort();  // keeps the copy observable
  }
  return percentile(us, 0.5);
}

// SGEMM 256x256x256 in Eigen as built here: the machine's numeric floor at this SIMD level.
double measure_sgemm_gflops() {
  using M = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic>;
  const int n = 256;
  M a = M::Random(n, n), b = M::Random(n, n), c(n, n);
  std::vector<double> gflops;
  for (int i = 0; i < 30; ++i) {
    const auto t0 = Clock::now();
    c.noalias() = a * b;
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    gflops.push_back(2.0 * n * n * n / s / 1e9);
    a(0, 0) += c(1, 1) * 1e-9f;  // keeps every product observable
  }
  return percentile(gflops, 0.5);
}

void run_bench_sim(const BenchOptions& o) {
  dds::DomainLease lease;  // the benchmark's DDS peers meet on a domain of its own
  const uint32_t domain = dds::domain_from_env_or_lease(lease);
  const sim::Catalog catalog = sim::load_catalog(o.files.catalog);
  const sim::TaskSuite suite = sim::TaskSuite::load(o.files.tasks);
  nlohmann::json j;
  j["bench"] = "sim";
  j["frame_memcpy_us"] = measure_frame_memcpy_us();
  j["eigen_sgemm_256_gflops"] = measure_sgemm_gflops();
  j["simd"] = TTVLA_SIMD_LEVEL;

  // Physics alone: expert episodes without rendering.
  {
    sim::EnvOptions options;
    options.render = false;
    sim::Env env(catalog, suite, options);
    std::vector<double> physics_ms;
    for (int e = 0; e < o.episodes; ++e) {
      env.reset("training", 1000 + e);
      sim::ScriptedExpert expert;
      while (!env.done()) {
        env.step(expert.act(env.expert_input()));
        physics_ms.push_back(env.last_timing().physics_ms);
      }
    }
    j["physics_ms_per_control_step_p50"] = percentile(physics_ms, 0.5);
    j["physics_substeps_per_s"] = sim::kSubstepsPerControl / (percentile(physics_ms, 0.5) / 1000.0);
  }

  // The full control step, publishing every frame to a subscriber in another process (the
  // latency echo, which reads the ping topic).
  const std::string echo = dds::find_latency_echo_executable();
  if (echo.empty()) throw std::runtime_error("ttvla-dds-latency not found next to ttvla (build it)");
  {
    dds::LatencyOptions peer_options;
    peer_options.domain_id = domain;
    peer_options.partition = "ttvla-bench-" + std::to_string(getpid());
    const std::string log = "/tmp/ttvla-bench-peer-" + std::to_string(getpid()) + ".log";
    const auto peer = start_service(echo, dds::latency_echo_arguments(peer_options), log);
    sim::Env env(catalog, suite);
    dds::ParticipantOptions participant_options;
    participant_options.name = "ttvla-bench";
    participant_options.domain_id = peer_options.domain_id;
    participant_options.partition = peer_options.partition;
    dds::Participant participant(participant_options);
    dds::EndpointOptions ping;
    ping.topic = "ttvla/bench/observation_ping";
    dds::Writer<msg::Observation> observations(participant, ping);
    dds::Writer<msg::SimState> states(participant);
    if (!observations.wait_for_matched(1, std::chrono::seconds(20)))
      throw std::runtime_error("the subscriber process did not match (log: " + log + ")");
    std::vector<double> render_ms, step_ms, overlay_ms;
    for (int e = 0; e < o.episodes; ++e) {
      env.reset(e % 2 ? "dist_recep" : "training", 2000 + e);
      sim::ScriptedExpert expert;
      while (!env.done()) {
        const auto t0 = Clock::now();
        env.step(expert.act(env.expert_input()));
        const uint64_t stamp_ns = bridge::monotonic_ns();
        msg::Observation& obs = observations.sample();
        bridge::fill_observation(env, 1, env.step_index(), stamp_ns, obs);
        if (!observations.write(obs)) throw std::runtime_error("observation write failed");
        msg::SimState& state = states.sample();
        bridge::fill_sim_state(env, 1, env.step_index(), stamp_ns, state);
        if (!states.write(state)) throw std::runtime_error("sim state write failed");
        step_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        render_ms.push_back(env.last_timing().render_ms);
      }
    }
    // The task overlay (our own per-pixel code, where the SIMD level shows).
    env.reset("texture_s", 3000);
    for (int t = 0; t < 40; ++t) {
      env.step(sim::Action{});
      overlay_ms.push_back(env.last_timing().overlay_ms);
    }
    j["overlay_ms_p50"] = percentile(overlay_ms, 0.5);
    j["render_ms_p50"] = percentile(render_ms, 0.5);
    j["render_ms_p99"] = percentile(render_ms, 0.99);
    j["env_step_ms_p50"] = percentile(step_ms, 0.5);
    j["env_step_ms_p99"] = percentile(step_ms, 0.99);
  }
  {
    dds::LatencyOptions latency_options;
    latency_options.samples = 500;
    latency_options.echo_executable = echo;
    latency_options.domain_id = domain;
    const dds::LatencyResult latency = dds::measure_observation_latency(latency_options);
    j["obs_latency_us_p50"] = latency.one_way_us.p50;
    j["obs_latency_us_p99"] = latency.one_way_us.p99;
    j["obs_latency_data_sharing"] = latency.data_sharing;
  }
  j["render_ms_per_frame_memcpy"] = j["render_ms_p50"].get<double>() * 1000.0 / j["frame_memcpy_us"].get<double>();
  j["obs_latency_per_frame_memcpy"] = j["obs_latency_us_p50"].get<double>() / j["frame_memcpy_us"].get<double>();
  j["targets"] = {{"env_step_ms_p50", 10.0}, {"obs_latency_us_p50", 1000.0}};
  std::printf("%s\n", j.dump(2).c_str());
  if (!o.json_path.empty()) std::ofstream(o.json_path) << j.dump(2) << "\n";
}

}  // namespace

void add_bench_command(CLI::App& app) {
  auto opts = std::make_shared<BenchOptions>();
  CLI::App* cmd = app.add_subcommand("bench", "measure speed figures (sim, policy, loop, record, bridge, flood)");
  opts->files.add_options(cmd);
  cmd->add_option("what", opts->what, "what to measure")->required()->check(CLI::IsMember({"sim", "policy", "loop", "record", "bridge", "flood"}));
  cmd->add_option("--json", opts->json_path, "also write the figures to this JSON file");
  cmd->add_option("--episodes", opts->episodes, "expert episodes per measurement")->capture_default_str();
  cmd->add_option("--weights", opts->weights, "loop, record, flood: the policy's weights")->capture_default_str();
  cmd->add_option("--progress-weights", opts->progress_weights, "loop: the learned progress estimator's weights")
      ->capture_default_str();
  cmd->add_flag("--secure", opts->secure, "loop: also run the distributed loop with DDS Security");
  cmd->add_option("--iterations", opts->iterations, "policy, bridge: timed iterations per figure")->capture_default_str();
  cmd->add_option("--rate", opts->rate, "flood: samples per second the flooding participant publishes")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  cmd->add_option("--rounds", opts->rounds, "record: rounds of the loop without and with the recorder")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  cmd->callback([opts] {
    if (opts->what == "policy")
      run_bench_policy(opts->json_path, opts->iterations);
    else if (opts->what == "loop")
      run_bench_loop(opts->files, opts->json_path, opts->episodes, opts->weights, opts->progress_weights, opts->secure);
    else if (opts->what == "record")
      run_bench_record(opts->files, opts->json_path, opts->episodes, opts->rounds, opts->weights);
    else if (opts->what == "bridge")
      run_bench_bridge(opts->files, opts->json_path, opts->iterations);
    else if (opts->what == "flood")
      run_bench_flood(opts->json_path, opts->episodes, opts->rate, opts->weights);
    else
      run_bench_sim(*opts);
  });
}

}  // namespace ttvla::cli
