// `ttvla bench bridge`: what ttvla-policy-bridge adds to a step on one host, beyond the policy
// server's own time. The server is openpi::CannedServer (the protocol, a fixed reply, no model
// time), so everything measured is the bridge's side and the loopback websocket:
//   request_ms        resize 640x480 -> 224x224 with padding, state, msgpack encode
//   round_trip_ms     send the request, receive the reply (loopback websocket, canned server)
//   reply_ms          decode the reply, queue its chunk, map the first row to the cell's action
//   call_step_ms      the three together: a step that asks the server (target p50 < 1 ms)
//   queued_step_us    a step answered from the queue (mapping one row)
//   step_ms_amortized one call per replan_steps steps
// Frames are rendered by the cell (expert episodes of the training task), not noise.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/topics.h"
#include "ttvla/openpi/canned_server.h"
#include "ttvla/openpi/client.h"
#include "ttvla/openpi/codec.h"
#include "ttvla/openpi/mapping.h"
#include "ttvla/sim/env.h"

namespace ttvla::cli {

void run_bench_bridge(const CellFiles& files, const std::string& json_path, int iterations) {
  using Clock = std::chrono::steady_clock;
  auto ms = [](Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
  // Frames of the cell.
  const sim::Catalog catalog = sim::load_catalog(files.catalog);
  const sim::TaskSuite suite = sim::TaskSuite::load(files.tasks);
  sim::Env env(catalog, suite);
  sim::ScriptedExpert expert;
  std::vector<msg::Observation> frames;
  env.reset("training", 0);
  for (uint32_t step = 0; step < 20; ++step) {
    frames.push_back(dds::make_sample<msg::Observation>());
    bridge::fill_observation(env, 1, step, bridge::monotonic_ns(), frames.back());
    env.step(expert.act(env.expert_input()));
  }
  // A pi0-sized reply: a (10, 7) float64 chunk.
  const openpi::Mapping mapping;
  openpi::Request canned;
  canned.add("actions", openpi::Array{"<f8", {10, 7}, std::vector<uint8_t>(10 * 7 * 8, 0)});
  std::vector<uint8_t> reply_bytes;
  openpi::encode(canned, reply_bytes);
  openpi::CannedServer server({0x80}, reply_bytes);
  openpi::PolicyClient client({.uri = "ws://127.0.0.1:" + std::to_string(server.port())});
  client.connect();

  std::vector<uint8_t> scratch, request_bytes;
  openpi::Request request;
  openpi::ActionQueue queue(mapping.replan_steps);
  std::vector<double> request_ms, round_trip_ms, reply_ms, call_step_ms, queued_us;
  volatile float sink = 0;
  for (int i = -20; i < iterations; ++i) {  // the first 20 warm up
    const msg::Observation& o = frames[static_cast<size_t>(i + 20) % frames.size()];
    const auto t0 = Clock::now();
    openpi::make_request(mapping,
                         {o.pixels().data(), static_cast<int>(o.width()), static_cast<int>(o.height()), o.proprio().data(),
                          o.instruction().to_string(), o.episode_id(), o.step()},
                         nullptr, nullptr, scratch, request);
    openpi::encode(request, request_bytes);
    const auto t1 = Clock::now();
    const auto& reply = client.call(request_bytes);
    const auto t2 = Clock::now();
    queue.reset();
    queue.push_chunk(openpi::decode_reply(reply.data(), reply.size()));
    sink = sink + openpi::control_of(mapping, queue.pop().data())[0];
    const auto t3 = Clock::now();
    const auto q0 = Clock::now();
    sink = sink + openpi::control_of(mapping, queue.pop().data())[0];
    const auto q1 = Clock::now();
    if (i < 0) continue;
    request_ms.push_back(ms(t0, t1));
    round_trip_ms.push_back(ms(t1, t2));
    reply_ms.push_back(ms(t2, t3));
    call_step_ms.push_back(ms(t0, t3));
    queued_us.push_back(ms(q0, q1) * 1000.0);
  }
  nlohmann::json j;
  j["iterations"] = iterations;
  j["frame"] = std::to_string(frames[0].width()) + "x" + std::to_string(frames[0].height());
  j["request_bytes"] = request_bytes.size();
  j["reply_bytes"] = reply_bytes.size();
  j["replan_steps"] = mapping.replan_steps;
  j["request_ms_p50"] = percentile(request_ms, 0.5);
  j["round_trip_ms_p50"] = percentile(round_trip_ms, 0.5);
  j["reply_ms_p50"] = percentile(reply_ms, 0.5);
  j["call_step_ms_p50"] = percentile(call_step_ms, 0.5);
  j["call_step_ms_p99"] = percentile(call_step_ms, 0.99);
  j["queued_step_us_p50"] = percentile(queued_us, 0.5);
  j["step_ms_amortized"] = (j["call_step_ms_p50"].get<double>() +
                            (mapping.replan_steps - 1) * j["queued_step_us_p50"].get<double>() / 1000.0) /
                           mapping.replan_steps;
  j["server_requests"] = server.requests();
  j["targets"] = {{"call_step_ms_p50", 1.0}};
  std::printf("%s\n", j.dump(2).c_str());
  if (!json_path.empty()) std::ofstream(json_path) << j.dump(2) << "\n";
}

}  // namespace ttvla::cli
