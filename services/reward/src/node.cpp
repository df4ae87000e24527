// RewardNode: progress per observation step on DDS (see node.h), from the oracle's SimState or
// the learned estimator's Observation.
#include "ttvla/reward/node.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <optional>
#include <vector>

#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/waiter.h"

namespace ttvla::nodes {

namespace {

using Clock = std::chrono::steady_clock;

uint32_t micros_since(Clock::time_point t) {
  return static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t).count());
}

}  // namespace

struct RewardNode::Impl {
  explicit Impl(dds::Participant& participant) : participant(participant), progress(participant) {}

  bool stopping() const { return stop_requested.load(); }

  // Serves until stop: `take_one` takes and handles one sample, false when none is there.
  template <typename TakeOne>
  void serve(TakeOne take_one) {
    while (!stopping()) {
      const uint64_t seen = waiter.count();
      if (!take_one()) waiter.wait(seen, std::chrono::seconds(1));
    }
  }

  void publish(uint64_t episode_id, uint32_t step, float estimate, const char* estimator, Clock::time_point received) {
    msg::Progress& p = progress.sample();
    bridge::fill_progress(episode_id, step, estimate, estimator, micros_since(received), p);
    if (progress.write(p)) ++published;
  }

  void run_oracle() {
    spdlog::info("ready on domain {}: estimator oracle (privileged simulator state)", participant.domain_id());
    msg::SimState s;
    serve([&] {
      if (!states->try_take(s)) return false;
      publish(s.episode_id(), s.step(), s.staged_progress(), "oracle", Clock::now());
      return true;
    });
    spdlog::info("shutting down: {} progress messages; {} sim states rejected", published.load(), states->reject_count());
  }

  void reject(const msg::Observation& o, const char* reason, const std::string& why) {
    rejected.count({reason, "episode " + std::to_string(o.episode_id()) + ", step " + std::to_string(o.step()) + ": " + why});
  }

  // One learned score, or a counted reject.
  void score(const msg::Observation& o) {
    const auto received = Clock::now();
    if (!in_episode || o.episode_id() != episode) {
      if (std::find(finished.begin(), finished.end(), o.episode_id()) != finished.end())
        return reject(o, "ended_episode", "its episode has ended");
      if (in_episode) {
        finished.push_back(episode);
        if (finished.size() > kRememberedEpisodes) finished.erase(finished.begin());
      }
      try {
        estimator->reset(o.instruction().to_string());
      } catch (const std::exception& e) {
        in_episode = false;
        return reject(o, "bad_instruction", e.what());
      }
      if (o.step() != 0) spdlog::warn("episode {}: first observation is step {}; taking it as o_0", o.episode_id(), o.step());
      episode = o.episode_id(), in_episode = true, last_step = -1;
    }
    if (static_cast<int64_t>(o.step()) <= last_step)
      return reject(o, "stale_step", "after step " + std::to_string(last_step) + " (duplicate or late)");
    float p = 0;
    try {
      p = estimator->score(o.pixels().data(), static_cast<int>(o.width()), static_cast<int>(o.height()));
    } catch (const std::exception& e) {
      return reject(o, "bad_frame", e.what());
    }
    last_step = o.step();
    publish(o.episode_id(), o.step(), p, "learned", received);
  }

  void run_learned() {
    spdlog::info("ready on domain {}: estimator learned (model_id {})", participant.domain_id(), net->model_id());
    msg::Observation o;
    serve([&] {
      if (!observations->try_take(o)) return false;
      score(o);
      return true;
    });
    spdlog::info("shutting down: {} progress messages; observations rejected here: {}; by the reader: {}",
                 published.load(), rejected.summary(), observations->reject_count());
  }

  dds::Participant& participant;
  dds::Waiter waiter;  // before the endpoints: they notify it until they are gone
  dds::Writer<msg::Progress> progress;
  std::unique_ptr<dds::Reader<msg::SimState>> states;            // the oracle's input
  std::unique_ptr<dds::Reader<msg::Observation>> observations;   // the learned estimator's
  std::optional<progress::ProgressNet> net;
  std::optional<progress::ProgressEstimator> estimator;
  dds::RejectStats rejected{"observation"};  // the node's own checks, by reason
  // The learned estimator's episode.
  static constexpr size_t kRememberedEpisodes = 64;
  std::vector<uint64_t> finished;  // recent episode ids (bounded), to reject their late samples
  uint64_t episode = 0;
  int64_t last_step = -1;
  bool in_episode = false;
  std::atomic<uint64_t> published{0};
  std::atomic<bool> stop_requested{false};
};

RewardNode::RewardNode(dds::Participant& participant) : impl_(std::make_unique<Impl>(participant)) {
  impl_->states = std::make_unique<dds::Reader<msg::SimState>>(participant);
  impl_->states->attach(impl_->waiter);
  impl_->progress.attach(impl_->waiter);
}

RewardNode::RewardNode(dds::Participant& participant, progress::ProgressNet net)
    : impl_(std::make_unique<Impl>(participant)) {
  impl_->net.emplace(std::move(net));
  impl_->estimator.emplace(*impl_->net);
  impl_->finished.reserve(Impl::kRememberedEpisodes + 1);
  impl_->observations = std::make_unique<dds::Reader<msg::Observation>>(participant);
  impl_->observations->attach(impl_->waiter);
  impl_->progress.attach(impl_->waiter);
}

RewardNode::~RewardNode() = default;

void RewardNode::run() { impl_->net ? impl_->run_learned() : impl_->run_oracle(); }

void RewardNode::stop() {
  impl_->stop_requested.store(true);
  impl_->waiter.notify();
}

RewardCounts RewardNode::counts() const {
  RewardCounts c{impl_->published.load(), impl_->rejected.by_reason()};
  const auto transport = impl_->net ? impl_->observations->rejects_by_reason() : impl_->states->rejects_by_reason();
  for (const auto& [reason, n] : transport) c.rejected["transport:" + reason] += n;
  return c;
}

}  // namespace ttvla::nodes
