// ttvla-dds-latency: one-way latency (RTT/2, p50/p99) of a 640x480 RGB Observation between two
// processes over the project's DDS set-up; prints one JSON object on stdout. By default it starts
// a copy of itself as the echo; `--echo` runs that side (used by the spawning copy).
//
//   ttvla-dds-latency                          # 1000 round trips, lockstep QoS, SHM + data sharing
//   ttvla-dds-latency --no-data-sharing        # the SHM transport path
//   ttvla-dds-latency --participant-profile ttvla_participant_udp --no-data-sharing
#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/dds/latency.h"
#include "ttvla/dds/participant.h"
#include "ttvla/dds/shm.h"

#include <CLI/CLI.hpp>

#include <fstream>
#include <iostream>

int main(int argc, char** argv) {
  ttvla::dds::LatencyOptions options;
  bool echo = false;
  bool no_data_sharing = false;
  bool external_echo = false;
  uint32_t domain = 0;
  uint32_t target_p50_us = 1000;
  int64_t idle_timeout_ms = 30000;
  int64_t sample_timeout_ms = 1000;
  std::string json_file;

  CLI::App app{"Observation latency between two processes over ttvla's DDS set-up (JSON on stdout)"};
  app.add_option("--samples", options.samples, "measured round trips")->capture_default_str();
  app.add_option("--warmup", options.warmup, "round trips before measuring")->capture_default_str();
  app.add_option("--width", options.width, "frame width (pixels)")->capture_default_str();
  app.add_option("--height", options.height, "frame height (pixels)")->capture_default_str();
  app.add_option("--rate", options.rate_hz, "pings per second (0 = back to back)")->capture_default_str();
  app.add_option("--profile", options.profile, "endpoint QoS profile")->capture_default_str();
  app.add_option("--participant-profile", options.participant_profile, "participant (transport) profile")
      ->capture_default_str();
  app.add_flag("--no-data-sharing", no_data_sharing, "turn data sharing off (measure the transport)");
  auto* domain_option = app.add_option("--domain", domain, "DDS domain id (default $TTVLA_DOMAIN or 0)");
  app.add_option("--partition", options.partition, "DDS partition (default: unique to this run)");
  app.add_option("--sample-timeout-ms", sample_timeout_ms, "a ping without pong after this is lost")
      ->capture_default_str();
  app.add_option("--target-p50-us", target_p50_us, "exit 1 when one-way p50 exceeds this")->capture_default_str();
  app.add_option("--json", json_file, "also write the JSON to this file");
  app.add_flag("--external-echo", external_echo, "do not start the echo (one runs already)");
  app.add_flag("--echo", echo, "run the echo side");
  app.add_option("--idle-timeout-ms", idle_timeout_ms, "echo: stop after this long without pings")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  ttvla::init_logging(echo ? "ttvla-dds-latency-echo" : "ttvla-dds-latency");
  ttvla::install_shutdown_handlers();
  options.data_sharing = !no_data_sharing;
  options.sample_timeout = std::chrono::milliseconds(sample_timeout_ms);
  if (*domain_option) options.domain_id = domain;

  try {
    if (echo) {
      ttvla::dds::run_latency_echo(options, std::chrono::milliseconds(idle_timeout_ms));
      return ttvla::exit_status();  // 0, or a fault only a new process mends (common/shutdown.h)
    }
    ttvla::dds::clean_shared_memory();
    if (!external_echo) {
      options.echo_executable = "/proc/self/exe";
    }
    const auto result = ttvla::dds::measure_observation_latency(options);
    if (ttvla::exit_status() != 0) return ttvla::exit_status();
    const std::string json = result.to_json();
    std::cout << json << std::endl;
    if (!json_file.empty()) std::ofstream(json_file) << json << "\n";
    if (result.samples == 0 || result.mismatched > 0) return 2;
    return result.one_way_us.p50 <= target_p50_us ? 0 : 1;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 3;
  }
}
