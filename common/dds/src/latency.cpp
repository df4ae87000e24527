// Observation ping-pong between two processes: the core of `ttvla-dds-latency` and
// `ttvla bench sim`.
#include "ttvla/dds/latency.h"

#include "ttvla/common/process.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/common/stats.h"
#include "ttvla/dds/endpoint.h"

#include <time.h>
#include <unistd.h>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <numeric>
#include <sstream>
#include <thread>

namespace ttvla::dds {

namespace {

constexpr const char* kPingTopic = kLatencyPingTopic;
constexpr const char* kPongTopic = kLatencyPongTopic;
constexpr uint32_t kDoneStep = 0xffffffffu;  // the ping side's "stop" marker

uint64_t monotonic_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<uint64_t>(ts.tv_sec) * 1000000000ull + static_cast<uint64_t>(ts.tv_nsec);
}

LatencyStats stats_of(std::vector<double> values) {
  LatencyStats s;
  if (values.empty()) return s;
  s.p50 = stats::percentile(values, 0.50);
  s.p90 = stats::percentile(values, 0.90);
  s.p99 = stats::percentile(values, 0.99);
  s.min = *std::min_element(values.begin(), values.end());
  s.max = *std::max_element(values.begin(), values.end());
  s.mean = std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(values.size());
  return s;
}

std::string json_stats(const LatencyStats& s) {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(1);
  out << "{\"p50\": " << s.p50 << ", \"p90\": " << s.p90 << ", \"p99\": " << s.p99 << ", \"min\": " << s.min
      << ", \"max\": " << s.max << ", \"mean\": " << s.mean << "}";
  return out.str();
}

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

LatencyOptions resolved(const LatencyOptions& options) {
  LatencyOptions r = options;
  if (!r.domain_id) r.domain_id = domain_id_from_env(0);
  if (r.partition.empty())
    r.partition = "ttvla-latency-" + std::to_string(::getpid()) + "-" + std::to_string(monotonic_ns() % 1000000007ull);
  return r;
}

ParticipantOptions participant_options(const LatencyOptions& o, const char* role) {
  ParticipantOptions p;
  p.name = std::string("ttvla-dds-latency-") + role;
  p.profile = o.participant_profile;
  p.domain_id = o.domain_id;
  p.partition = o.partition;
  return p;
}

EndpointOptions endpoint_options(const LatencyOptions& o, const char* topic) {
  EndpointOptions e;
  e.topic = topic;
  e.profile = o.profile;
  e.data_sharing = o.data_sharing;
  return e;
}

}  // namespace

std::string LatencyResult::to_json() const {
  std::ostringstream out;
  out << "{\"benchmark\": \"dds_observation_latency\", \"samples\": " << samples << ", \"lost\": " << lost
      << ", \"mismatched\": " << mismatched << ", \"pixel_bytes\": " << pixel_bytes << ", \"width\": " << options.width
      << ", \"height\": " << options.height << ", \"rate_hz\": " << options.rate_hz
      << ", \"profile\": " << json_string(options.profile)
      << ", \"participant_profile\": " << json_string(options.participant_profile)
      << ", \"data_sharing\": " << (data_sharing ? "true" : "false") << ", \"rtt_us\": " << json_stats(rtt_us)
      << ", \"one_way_us\": " << json_stats(one_way_us) << ", \"reply_one_way_us\": " << json_stats(reply_one_way_us)
      << "}";
  return out.str();
}

std::vector<std::string> latency_echo_arguments(const LatencyOptions& options) {
  const LatencyOptions o = resolved(options);
  std::vector<std::string> args{"--echo",
                                "--domain",
                                std::to_string(*o.domain_id),
                                "--partition",
                                o.partition,
                                "--profile",
                                o.profile,
                                "--participant-profile",
                                o.participant_profile};
  if (!o.data_sharing) args.push_back("--no-data-sharing");
  return args;
}

std::string find_latency_echo_executable() {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    for (const fs::path& candidate : {self.parent_path() / "ttvla-dds-latency",
                                      self.parent_path().parent_path() / "tools" / "ttvla-dds-latency"}) {
      if (fs::is_regular_file(candidate, ec) && ::access(candidate.c_str(), X_OK) == 0) return candidate.string();
    }
  }
  if (const char* path = std::getenv("PATH")) {
    std::istringstream dirs(path);
    std::string dir;
    while (std::getline(dirs, dir, ':')) {
      const fs::path candidate = fs::path(dir) / "ttvla-dds-latency";
      if (!dir.empty() && ::access(candidate.c_str(), X_OK) == 0) return candidate.string();
    }
  }
  return {};
}

LatencyResult measure_observation_latency(const LatencyOptions& options_in) {
  const LatencyOptions o = resolved(options_in);
  if (o.width == 0 || o.height == 0 || o.width > msg::MAX_IMAGE_WIDTH || o.height > msg::MAX_IMAGE_HEIGHT)
    throw DdsError("latency: frame size " + std::to_string(o.width) + "x" + std::to_string(o.height) + " out of bounds");
  Participant participant(participant_options(o, "ping"));
  Writer<msg::Observation> ping(participant, endpoint_options(o, kPingTopic));
  Reader<msg::Observation> pong(participant, endpoint_options(o, kPongTopic));

  // The echo peer; stopped (SIGTERM, then SIGKILL) on the way out if it still runs.
  std::optional<ChildProcess> child;
  if (!o.echo_executable.empty()) child.emplace(o.echo_executable, latency_echo_arguments(o));

  const auto match_deadline = std::chrono::steady_clock::now() + o.match_timeout;
  while (ping.matched() < 1 || pong.matched() < 1) {
    if (child && !child->running())
      throw DdsError("latency: the echo process " + child->exit_description() + " before matching");
    if (std::chrono::steady_clock::now() > match_deadline)
      throw DdsError("latency: no echo matched within " + std::to_string(o.match_timeout.count()) +
                     " ms (domain " + std::to_string(*o.domain_id) + ", partition '" + o.partition + "')");
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }

  msg::Observation& frame = ping.sample();
  frame.width(o.width);
  frame.height(o.height);
  frame.instruction("ttvla-dds-latency");
  frame.pixels().resize(size_t{o.width} * o.height * 3);
  // A position-dependent pattern, so that a reordered or shifted byte is caught by the comparison.
  uint32_t x = 0x9e3779b9u;
  for (auto& byte : frame.pixels()) {
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    byte = static_cast<uint8_t>(x);
  }

  LatencyResult result;
  result.options = o;
  result.pixel_bytes = frame.pixels().size();
  result.data_sharing = ping.data_sharing();
  std::vector<double> rtt;
  std::vector<double> reply;
  rtt.reserve(o.samples);
  reply.reserve(o.samples);
  msg::Observation echo;
  echo.pixels().reserve(msg::MAX_PIXEL_BYTES);
  const auto period = o.rate_hz > 0 ? std::chrono::nanoseconds(static_cast<int64_t>(1e9 / o.rate_hz))
                                    : std::chrono::nanoseconds::zero();
  auto next = std::chrono::steady_clock::now();
  const uint32_t total = o.warmup + o.samples;
  for (uint32_t i = 0; i < total; ++i) {
    if (shutdown_requested()) break;
    std::memcpy(frame.pixels().data(), &i, sizeof i);  // each frame differs
    frame.step(i);
    const uint64_t sent = monotonic_ns();
    frame.stamp_ns(sent);
    if (!ping.write(frame)) {
      if (i >= o.warmup) ++result.lost;
      continue;
    }
    bool got = false;
    // Warm-up pings may go out before the echo's reader has matched our writer: wait less.
    const auto timeout = i < o.warmup ? std::min(o.sample_timeout, std::chrono::milliseconds(200)) : o.sample_timeout;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (!got) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() < 0 || !pong.take(echo, std::max(left, std::chrono::milliseconds(0)))) break;
      got = echo.step() == i;  // older pongs (after a timeout) are dropped
    }
    const uint64_t received = monotonic_ns();
    if (i < o.warmup) continue;
    if (!got) {
      ++result.lost;
      continue;
    }
    if (echo.pixels().size() != frame.pixels().size() ||
        std::memcmp(echo.pixels().data(), frame.pixels().data(), frame.pixels().size()) != 0)
      ++result.mismatched;
    rtt.push_back(static_cast<double>(received - sent) / 1000.0);
    reply.push_back(static_cast<double>(received - echo.stamp_ns()) / 1000.0);
    if (period.count() > 0) {
      next += period;
      std::this_thread::sleep_until(next);
    }
  }

  // Tell the echo to stop (reliable in lockstep; repeated for best effort).
  frame.step(kDoneStep);
  for (int k = 0; k < 3; ++k) {
    (void)ping.write(frame);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (child) child->wait_exit(std::chrono::seconds(5));

  result.samples = static_cast<uint32_t>(rtt.size());
  result.rtt_us = stats_of(rtt);
  std::vector<double> half(rtt);
  for (double& v : half) v /= 2.0;
  result.one_way_us = stats_of(half);
  result.reply_one_way_us = stats_of(reply);
  return result;
}

uint64_t run_latency_echo(const LatencyOptions& options_in, std::chrono::milliseconds idle_timeout) {
  const LatencyOptions o = resolved(options_in);
  Participant participant(participant_options(o, "echo"));
  Reader<msg::Observation> ping(participant, endpoint_options(o, kPingTopic));
  Writer<msg::Observation> pong(participant, endpoint_options(o, kPongTopic));
  // The writer's reusable sample is the take target: take() swaps buffers, so both keep their
  // capacity and the echo allocates nothing per frame.
  msg::Observation& frame = pong.sample();
  uint64_t echoed = 0;
  auto last = std::chrono::steady_clock::now();
  while (!shutdown_requested()) {
    if (!ping.take(frame, std::chrono::milliseconds(200))) {
      if (std::chrono::steady_clock::now() - last > idle_timeout) {
        spdlog::warn("latency echo: nothing for {} ms, stopping", idle_timeout.count());
        break;
      }
      continue;
    }
    last = std::chrono::steady_clock::now();
    if (frame.step() == kDoneStep) break;
    frame.stamp_ns(monotonic_ns());
    if (pong.write(frame)) ++echoed;
  }
  // Let the last pong reach the ping side before the participant goes.
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  return echoed;
}

}  // namespace ttvla::dds
