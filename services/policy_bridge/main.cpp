// ttvla-policy-bridge: any openpi-protocol policy server acts in the cell. A policy participant
// (docs/POLICY.md) that answers each observation from an action chunk the server returned:
// it executes the first `replan_steps` actions of each chunk and then asks again, and starts a
// fresh queue each episode. Requests and actions are mapped as the mapping file says
// (openpi/include/ttvla/openpi/mapping.h, deploy/openpi/libero.yaml). A server that is dead,
// slow or answers garbage makes the bridge answer with Action.failure, so the sim ends that
// episode with the reason; the bridge reconnects with back-off and goes on serving.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <map>
#include <thread>

#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/common/stats.h"
#include "ttvla/common/text.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/openpi/client.h"
#include "ttvla/openpi/codec.h"
#include "ttvla/openpi/mapping.h"

namespace {

using namespace ttvla;
using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

// The connection to the server. A request that finds it down reconnects, retrying with back-off
// (0.25 s doubling to 2 s), each try bounded by the connect timeout, all within
// `reconnect_budget`, so a server that restarts costs no episode; past that the request fails
// with the last reason. A request therefore takes at most the budget plus the call timeout.
class Server {
 public:
  Server(openpi::PolicyClient::Options o, std::chrono::milliseconds reconnect_budget)
      : client_(o), reconnect_budget_(reconnect_budget), connect_timeout_(o.connect_timeout) {}

  // The reply to `request`; throws openpi::ServerError with the reason.
  const std::vector<uint8_t>& call(const std::vector<uint8_t>& request) {
    if (!client_.connected()) connect();
    try {
      return client_.call(request);
    } catch (const std::exception& e) {
      fail(e.what());
    }
  }
  void connect() {
    const auto deadline = Clock::now() + reconnect_budget_;
    for (auto backoff = std::chrono::milliseconds(250);; backoff = std::min(backoff * 2, std::chrono::milliseconds(2000))) {
      try {
        client_.connect();
        spdlog::info("connected to {}: metadata {}", client_.options().uri,
                     openpi::decode_metadata(client_.metadata().data(), client_.metadata().size()));
        return;
      } catch (const std::exception& e) {
        // Another try only if it can run its whole connect timeout inside the budget.
        if (Clock::now() + backoff + connect_timeout_ > deadline || shutdown_requested()) fail(e.what());
      }
      std::this_thread::sleep_for(backoff);
    }
  }
  // Drops the connection (after a reply that did not decode, the next cannot be trusted either).
  [[noreturn]] void fail(const std::string& why) {
    client_.disconnect();
    throw openpi::ServerError(why);
  }
  const std::string& uri() const { return client_.options().uri; }

 private:
  openpi::PolicyClient client_;
  std::chrono::milliseconds reconnect_budget_, connect_timeout_;
};

}  // namespace

int main(int argc, char** argv) {
  init_logging("ttvla-policy-bridge");
  std::string uri, mapping_path;
  int timeout_ms = 5000, connect_timeout_ms = 2000, reconnect_ms = 3000;
  bool warmup = true, forward_progress = false;
  CLI::App app{"ttvla-policy-bridge: an openpi-protocol policy server as the cell's policy (docs/POLICY.md)"};
  app.add_option("--server", uri, "the policy server, ws://HOST:PORT")->required();
  app.add_option("--mapping", mapping_path, "mapping file (default: openpi's LIBERO example keys, deploy/openpi/libero.yaml)");
  app.add_option("--timeout-ms", timeout_ms, "per-call reply timeout")->check(CLI::Range(1, 600000))->capture_default_str();
  app.add_option("--connect-timeout-ms", connect_timeout_ms, "connect and metadata timeout")
      ->check(CLI::Range(1, 600000))->capture_default_str();
  app.add_option("--reconnect-ms", reconnect_ms, "how long a request that finds the server down keeps reconnecting")
      ->check(CLI::Range(0, 600000))->capture_default_str();
  app.add_flag("!--no-warmup", warmup, "skip the warm-up call before the first episode");
  app.add_flag("--forward-progress", forward_progress,
               "send each request the progress and rewards since the last (the ttvla/* fields, docs/POLICY.md), "
               "whatever the mapping says");
  CLI11_PARSE(app, argc, argv);
  if (uri.rfind("ws://", 0) != 0) {
    spdlog::error("--server '{}': expected ws://HOST:PORT", uri);
    return 2;
  }
  install_shutdown_handlers();
  try {
    openpi::Mapping mapping = mapping_path.empty() ? openpi::Mapping{} : openpi::Mapping::load(mapping_path);
    if (forward_progress) mapping.forward_progress = true;
    Server server({.uri = uri, .connect_timeout = std::chrono::milliseconds(connect_timeout_ms),
                   .call_timeout = std::chrono::milliseconds(timeout_ms)},
                  std::chrono::milliseconds(reconnect_ms));
    std::vector<uint8_t> scratch, request_bytes;
    openpi::Request request;

    // One call before the first episode: a server's first inference can take far longer than
    // the next ones (compilation), and the sim would not wait that long for step 0.
    if (warmup) {
      const std::vector<uint8_t> black(static_cast<size_t>(mapping.image_width) * mapping.image_height * 3, 0);
      const float proprio[8] = {0, 0, 0, 1, 0, 0, 0, 0};
      openpi::make_request(mapping, {black.data(), mapping.image_width, mapping.image_height, proprio, "warm up", 0, 0},
                           nullptr, nullptr, scratch, request);
      openpi::encode(request, request_bytes);
      const auto t0 = Clock::now();
      try {
        const auto& reply = server.call(request_bytes);
        openpi::decode_reply(reply.data(), reply.size());
        spdlog::info("warm-up call took {:.0f} ms", ms_since(t0));
      } catch (const std::exception& e) {
        spdlog::warn("warm-up call failed: {}", e.what());
      }
    }

    dds::Participant participant({.name = "ttvla-policy-bridge"});
    dds::Waiter waiter;  // before the endpoints: they notify it until they are gone
    dds::Reader<msg::Observation> observations(participant);
    dds::Reader<msg::EpisodeCommand> commands(participant);
    std::optional<dds::Reader<msg::Progress>> progress;
    if (mapping.forward_progress) progress.emplace(participant);
    dds::AnswerWriter<msg::Action> actions(participant);
    observations.attach(waiter);
    commands.attach(waiter);
    if (progress) progress->attach(waiter);
    actions.attach(waiter);
    // Wakes the loop below on shutdown, which otherwise waits for the next sample.
    ShutdownWatch watch([&] { waiter.notify(); });
    spdlog::info("ready on domain {}: server {}, image {}x{}, state {} values, replan every {} steps{}",
                 participant.domain_id(), uri, mapping.image_width, mapping.image_height, mapping.state_size(),
                 mapping.replan_steps, mapping.forward_progress ? ", forwarding progress" : "");

    openpi::ActionQueue queue(mapping.replan_steps);
    openpi::ProgressLog progress_log;
    std::map<uint64_t, msg::EpisodeCommand> command_of;  // the STARTs: the horizon needs no action; continual
    uint64_t episode = ~0ull;
    int64_t adapter_version = 0;
    uint64_t answered = 0, failed = 0, calls = 0;
    // Per step: the server call's round trip, the server's own inference time (as it reports it),
    // and the bridge's own time (resize, encode, decode, answer) on steps that called the server
    // and on steps answered from the queue. The latest kKept of each: a bridge runs for days.
    constexpr size_t kKept = 20000;
    std::vector<double> call_ms, server_ms, own_ms_calling, own_ms_queued;
    auto keep = [](std::vector<double>& v, double x) {
      if (v.size() >= kKept) v.erase(v.begin(), v.begin() + kKept / 2);
      v.push_back(x);
    };
    msg::Observation o;
    msg::EpisodeCommand c;
    msg::Progress p;
    dds::SampleMeta meta;
    while (!shutdown_requested()) {
      const uint64_t seen = waiter.count();
      actions.open_once_matched(observations);
      while (commands.try_take(c))
        if (c.kind() == msg::START) command_of[c.episode_id()] = c;
      if (progress)
        while (progress->try_take(p)) progress_log.add(p.episode_id(), p.step(), p.estimate());
      if (!observations.try_take(o, &meta)) {
        waiter.wait(seen, std::chrono::seconds(1));
        continue;
      }
      const auto received = Clock::now();
      if (o.episode_id() != episode) {
        episode = o.episode_id();
        queue.reset();
        while (command_of.size() > 64) command_of.erase(command_of.begin());
      }
      const auto command = command_of.find(o.episode_id());
      if (command != command_of.end() && o.step() >= command->second.horizon_steps()) continue;

      std::string failure;
      double call_time_ms = 0;
      const bool calling = queue.empty();
      if (calling) {
        try {
          // Progress goes to the server while a progress publisher is on the graph (a learning
          // arm's reward service; none in a baseline arm).
          const bool forwarding = progress && progress->matched() > 0;
          const openpi::ProgressSince current = forwarding ? progress_log.take_unsent(o.episode_id()) : openpi::ProgressSince{};
          const openpi::ProgressSince previous =
              forwarding ? progress_log.take_unsent_before(o.episode_id()) : openpi::ProgressSince{};
          openpi::make_request(mapping,
                               {o.pixels().data(), static_cast<int>(o.width()), static_cast<int>(o.height()),
                                o.proprio().data(), o.instruction().to_string(), o.episode_id(), o.step(),
                                command != command_of.end() && command->second.continual()},
                               forwarding ? &current : nullptr, forwarding ? &previous : nullptr, scratch, request);
          openpi::encode(request, request_bytes);
          const auto t0 = Clock::now();
          const auto& reply_bytes = server.call(request_bytes);
          call_time_ms = ms_since(t0);
          ++calls;
          openpi::Reply reply;
          try {
            reply = openpi::decode_reply(reply_bytes.data(), reply_bytes.size());
            queue.push_chunk(reply);
          } catch (const openpi::ProtocolError& e) {
            server.fail("policy server " + server.uri() + " answered a malformed reply: " + e.what());
          }
          if (reply.adapter_version) adapter_version = *reply.adapter_version;
          keep(call_ms, call_time_ms);
          if (reply.server_infer_ms) keep(server_ms, *reply.server_infer_ms);
        } catch (const std::exception& e) {
          failure = e.what();
          queue.reset();
        }
      }
      dds::Writer<msg::Action>& writer = actions.ready(meta.writer_participant, std::chrono::seconds(5));
      msg::Action& out = writer.sample();
      out.episode_id(o.episode_id());
      out.step(o.step());
      out.tokens().fill(0);  // not a tokenised policy (docs/POLICY.md)
      out.logp(0.0f);
      out.adapter_version(static_cast<uint32_t>(std::clamp<int64_t>(adapter_version, 0, UINT32_MAX)));
      out.failure(printable_text(failure, 256));
      if (failure.empty()) {
        const auto row = queue.pop();
        out.control() = openpi::control_of(mapping, row.data());
      } else {
        out.control().fill(0.0f);
        if (failed++ < 20) spdlog::warn("episode {} step {}: {}", o.episode_id(), o.step(), failure);
      }
      const double total_ms = ms_since(received);
      if (failure.empty()) keep(calling ? own_ms_calling : own_ms_queued, total_ms - call_time_ms);
      out.latency_us(static_cast<uint32_t>(total_ms * 1000.0));
      if (writer.write(out)) ++answered;
    }
    auto median = [](const std::vector<double>& v) { return v.empty() ? 0.0 : stats::percentile(v, 0.5); };
    spdlog::info("shutting down: {} actions ({} failures), {} server calls: round trip median {:.2f} ms (the "
                 "server's own {:.2f} ms); the bridge's own time median {:.3f} ms on a step that called, {:.3f} ms "
                 "on one answered from the queue; observations rejected {}",
                 answered, failed, calls, median(call_ms), median(server_ms), median(own_ms_calling),
                 median(own_ms_queued), observations.reject_count());
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  return ttvla::exit_status();  // 0, or a fault only a new process mends (common/shutdown.h)
}
