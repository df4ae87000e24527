// The evaluator's side of the episode protocol: see episode_client.h.
#include "ttvla/orchestrator/episode_client.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <stdexcept>

#include "ttvla/common/shutdown.h"

namespace ttvla::orchestrator {

namespace {
using Clock = std::chrono::steady_clock;
}  // namespace

EpisodeClient::EpisodeClient(uint32_t domain)
    : participant_({.name = "ttvla-eval", .domain_id = domain}),
      commands_(participant_),
      statuses_(participant_),
      progress_(participant_),
      actions_(participant_),
      // Episode ids are unique per run (a time-based prefix), so a sim never mistakes a new run's
      // episode for one it already ran.
      next_id_((static_cast<uint64_t>(std::time(nullptr)) << 20) + 1) {}

std::set<dds::GuidPrefix> EpisodeClient::peers() const {
  std::set<dds::GuidPrefix> out;
  for (const auto& list : {commands_.matched_participants(), statuses_.matched_participants(),
                           progress_.matched_participants(), actions_.matched_participants()})
    out.insert(list.begin(), list.end());
  return out;
}

EpisodeOutcome EpisodeClient::run(const EpisodeSpec& spec, const std::function<std::string()>& check_services) {
  EpisodeOutcome out;
  EpisodeRecord& rec = out.record;
  rec.task = spec.task;
  rec.arm = spec.arm;
  rec.policy = spec.policy;
  rec.seed = spec.seed;
  rec.episode_id = next_id_++;
  msg::EpisodeCommand c = dds::make_sample<msg::EpisodeCommand>();
  c.episode_id(rec.episode_id);
  c.suite(spec.suite.substr(0, 31));
  c.task(spec.task);
  c.seed(spec.seed);
  c.mode(spec.realtime ? msg::REALTIME : msg::LOCKSTEP);
  c.horizon_steps(static_cast<uint32_t>(spec.horizon_steps));
  c.continual(spec.continual);
  c.kind(msg::START);
  const auto started = Clock::now();
  msg::Progress drained;
  msg::Action action;
  while (progress_.try_take(drained) || actions_.try_take(action)) {  // leftovers of earlier episodes
  }
  auto keep_progress = [&rec](const msg::Progress& p) {
    if (p.episode_id() != rec.episode_id) return;
    if (rec.progress.size() <= p.step()) rec.progress.resize(p.step() + 1, -1.0f);
    rec.progress[p.step()] = p.estimate();
  };
  auto take_actions = [&] {
    while (actions_.try_take(action)) {
      if (action.episode_id() != rec.episode_id || dds::is_policy_failure(action)) continue;
      ++out.actions.count;
      out.actions.newest_adapter = std::max(out.actions.newest_adapter, action.adapter_version());
      out.actions.last_step = std::max<int64_t>(out.actions.last_step, action.step());
    }
  };
  // Who is there as it begins. One that leaves is not looked for: a service that died and was
  // not replaced shows as the sim's wait for an action or as a shortfall of the next warm-up.
  const std::set<dds::GuidPrefix> peers_at_start = peers();
  auto joined = [&]() -> std::string {
    size_t n = 0;
    for (const auto& p : peers())
      n += !peers_at_start.count(p);
    return n == 0 ? "" : std::to_string(n) + " participant" + (n > 1 ? "s" : "") + " joined the loop (a service restarted?)";
  };
  if (!commands_.write(c)) throw std::runtime_error("could not publish the episode command");
  msg::EpisodeStatus s;
  bool done = false;
  auto next_peer_check = started;
  while (!done) {
    std::string disrupted;
    if (const std::string restarted = check_services(); !restarted.empty()) disrupted = restarted + " died";
    if (disrupted.empty() && Clock::now() >= next_peer_check) {
      disrupted = joined();
      next_peer_check = Clock::now() + std::chrono::milliseconds(200);
    }
    if (!disrupted.empty()) {
      out.disruption = disrupted + " during the episode";
      c.kind(msg::STOP);  // the sim ends it between two steps
      if (!commands_.write(c)) std::fprintf(stderr, "could not publish the STOP of the disrupted episode\n");
      rec.reason = out.disruption;
      break;
    }
    if (shutdown_requested())
      throw std::runtime_error("interrupted during an episode; the finished ones are on record (--resume continues)");
    if (Clock::now() - started > std::chrono::duration<double>(spec.timeout_s)) {
      rec.reason = "no final status within " + std::to_string(spec.timeout_s) + " s";
      break;
    }
    while (progress_.try_take(drained)) keep_progress(drained);
    take_actions();
    if (!statuses_.take(s, std::chrono::milliseconds(20))) continue;
    if (s.episode_id() != rec.episode_id) continue;
    if (s.state() == msg::FINISHED || s.state() == msg::FAILED) {
      rec.finished = s.state() == msg::FINISHED;
      rec.success = rec.finished && s.success();
      rec.reason = s.reason().to_string();
      done = true;
      // External services: a policy that died (and was restarted by whoever runs it) shows as
      // the sim's timeout waiting for an action.
      if (rec.reason.rfind("no action for step", 0) == 0) out.disruption = rec.reason;
    }
  }
  rec.wall_s = std::chrono::duration<double>(Clock::now() - started).count();
  // The final status can overtake the last progress (of the final observation) and the last
  // action, which come from other writers: wait for them, bounded, when a reward service is
  // scoring this episode and, in lockstep (where every step had its action), when this client
  // hears its actions at all.
  const auto late_deadline = Clock::now() + std::chrono::seconds(2);
  auto progress_due = [&] { return !rec.progress.empty() && static_cast<int>(rec.progress.size()) <= spec.horizon_steps; };
  auto action_due = [&] {
    return done && !spec.realtime && out.actions.count > 0 &&
           out.actions.last_step + 1 < static_cast<int64_t>(s.step());
  };
  while ((progress_due() || action_due()) && Clock::now() < late_deadline) {
    if (progress_.take(drained, std::chrono::milliseconds(5))) keep_progress(drained);
    take_actions();
  }
  take_actions();
  return out;
}

}  // namespace ttvla::orchestrator
