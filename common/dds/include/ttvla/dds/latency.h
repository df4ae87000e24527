// Inter-process latency of a full camera frame (Observation, 640x480 RGB = 921,600 pixel bytes)
// with the project's transports and QoS: a ping-pong between this process and an echo process.
// Used by `ttvla-dds-latency` (tools/dds_latency.cpp) and `ttvla bench sim`.
//
//   ttvla::dds::LatencyOptions options;
//   options.echo_executable = ttvla::dds::find_latency_echo_executable();  // spawns the echo
//   auto result = ttvla::dds::measure_observation_latency(options);
//   std::cout << result.to_json() << "\n";   // one_way_us.p50 = RTT/2 median
#pragma once

#include <ttvla/dds/topics.h>

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace ttvla::dds {

// The benchmark's own topics (Observation type), so that it never mixes with a running system.
inline constexpr const char* kLatencyPingTopic = "ttvla/bench/observation_ping";  // ping -> echo
inline constexpr const char* kLatencyPongTopic = "ttvla/bench/observation_pong";  // echo -> ping

struct LatencyOptions {
  uint32_t samples = 1000;              // measured round trips
  uint32_t warmup = 50;                 // round trips before measuring (discovery, caches)
  uint32_t width = msg::MAX_IMAGE_WIDTH;
  uint32_t height = msg::MAX_IMAGE_HEIGHT;
  double rate_hz = 0.0;                 // pings per second; 0 = next ping as soon as the pong is in
  std::string profile = profile::kObservationLockstep;           // endpoint QoS, both directions
  std::string participant_profile = profile::kParticipant;       // transports
  bool data_sharing = true;             // false: force the transport path
  std::optional<uint32_t> domain_id;    // default: $TTVLA_DOMAIN or 0
  std::string partition;                // default: a name unique to this run
  // The echo side: if set, this executable is started with latency_echo_arguments() and waited
  // for; if empty, an echo must already run with the same domain/partition/profiles.
  std::string echo_executable;
  std::chrono::milliseconds sample_timeout{1000};   // a ping without a pong in this time is lost
  std::chrono::milliseconds match_timeout{15000};
};

struct LatencyStats {
  double p50 = 0, p90 = 0, p99 = 0, min = 0, max = 0, mean = 0;  // microseconds
};

struct LatencyResult {
  uint32_t samples = 0;       // round trips measured
  uint32_t lost = 0;          // pings without a pong within sample_timeout
  uint32_t mismatched = 0;    // pongs whose pixels differ from the ping's (must be 0)
  uint64_t pixel_bytes = 0;
  bool data_sharing = false;  // whether the endpoints were set up for data sharing
  LatencyOptions options;
  LatencyStats rtt_us;             // round trip
  LatencyStats one_way_us;         // RTT / 2 (the figure the project target refers to)
  LatencyStats reply_one_way_us;   // echo -> here, measured with the shared CLOCK_MONOTONIC
  std::string to_json() const;
};

// Runs the ping side (and the echo, see echo_executable). Throws DdsError when the echo never
// matches or dies, or the profiles cannot be loaded.
LatencyResult measure_observation_latency(const LatencyOptions& options);

// Runs the echo side until the ping side says it is done, shutdown is requested or nothing
// arrives for `idle_timeout`. Returns the number of frames echoed.
uint64_t run_latency_echo(const LatencyOptions& options, std::chrono::milliseconds idle_timeout);

// The command-line arguments (after argv[0]) that make `ttvla-dds-latency` run the echo side of
// `options` (with the partition and domain the ping side resolved).
std::vector<std::string> latency_echo_arguments(const LatencyOptions& options);

// Path of the `ttvla-dds-latency` executable: next to this executable, in ../tools/ (build tree),
// or on PATH; empty when not found.
std::string find_latency_echo_executable();

}  // namespace ttvla::dds
