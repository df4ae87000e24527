// ExpertNode: the scripted expert's answers on DDS (see node.h).
#include "ttvla/expert/node.h"

#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>

#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/waiter.h"
#include "ttvla/sim/expert.h"

namespace ttvla::nodes {

struct ExpertNode::Impl {
  Impl(dds::Participant& participant, const sim::Catalog& catalog)
      : participant(participant), catalog(catalog), states(participant), actions(participant) {
    states.attach(waiter);
    actions.attach(waiter);
  }

  void run() {
    spdlog::info("ready on domain {}", participant.domain_id());
    msg::SimState s;
    dds::SampleMeta meta;
    while (!stop_requested.load()) {
      const uint64_t seen = waiter.count();
      actions.open_once_matched(states);
      if (states.try_take(s, &meta))
        answer(s, meta.writer_participant);
      else
        waiter.wait(seen, std::chrono::seconds(1));
    }
    spdlog::info("shutting down: {} actions, {} states refused, {} rejected", answered.load(), refused.load(),
                 states.reject_count());
  }

  void answer(const msg::SimState& s, const dds::GuidPrefix& sim) {
    const auto received = std::chrono::steady_clock::now();
    if (s.episode_id() != episode) {
      episode = s.episode_id();
      expert.reset();
    }
    sim::ExpertInput in;
    try {
      in = bridge::to_expert_input(s, catalog);
    } catch (const std::exception& e) {
      if (refused++ < 5) spdlog::warn("episode {} step {}: cannot act: {}", s.episode_id(), s.step(), e.what());
      return;
    }
    const sim::Action a = expert.act(in);
    dds::Writer<msg::Action>& writer = actions.ready(sim, std::chrono::seconds(5));
    msg::Action& out = writer.sample();
    bridge::fill_action(a, s.episode_id(), s.step(),
                        static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                                  std::chrono::steady_clock::now() - received).count()),
                        out);
    if (writer.write(out)) ++answered;
  }

  dds::Participant& participant;
  const sim::Catalog& catalog;
  dds::Waiter waiter;  // before the endpoints: they notify it until they are gone
  dds::Reader<msg::SimState> states;
  dds::AnswerWriter<msg::Action> actions;  // opens once the sim's states match
  sim::ScriptedExpert expert;
  uint64_t episode = ~0ull;
  std::atomic<uint64_t> answered{0}, refused{0};
  std::atomic<bool> stop_requested{false};
};

ExpertNode::ExpertNode(dds::Participant& participant, const sim::Catalog& catalog)
    : impl_(std::make_unique<Impl>(participant, catalog)) {}

ExpertNode::~ExpertNode() = default;

void ExpertNode::run() { impl_->run(); }

void ExpertNode::stop() {
  impl_->stop_requested.store(true);
  impl_->waiter.notify();
}

ExpertCounts ExpertNode::counts() const { return {impl_->answered.load(), impl_->refused.load()}; }

}  // namespace ttvla::nodes
