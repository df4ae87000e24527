// ttvla-expert: the scripted expert as a policy participant. It answers each SimState (the
// privileged state the sim publishes with every observation) with an Action for the same
// (episode, step), so `ttvla eval --policy expert` runs the whole protocol through DDS with the
// same timing as a learned policy. It reads poses, never pixels.
#include <CLI/CLI.hpp>

#include <chrono>
#include <ctime>

#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/pose_convert.h"
#include "ttvla/sim/catalog.h"
#include "ttvla/sim/expert.h"

namespace {

using namespace ttvla;

const msg::BodyState* target_of(const msg::SimState& s, bool objects) {
  const auto& bodies = objects ? s.objects() : s.receptacles();
  for (const auto& b : bodies)
    if (b.is_target()) return &b;
  return nullptr;
}

}  // namespace

int main(int argc, char** argv) {
  init_logging("ttvla-expert");
  std::string catalog_path = sim::default_catalog_path();
  CLI::App app{"ttvla-expert: the scripted expert policy as a DDS participant"};
  app.add_option("--catalog", catalog_path, "asset catalog (YAML)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  install_shutdown_handlers();
  try {
    const sim::Catalog catalog = sim::load_catalog(catalog_path);
    dds::Participant participant({.name = "ttvla-expert"});
    dds::Reader<msg::SimState> states(participant);
    dds::AnswerWriter<msg::Action> actions(participant);  // opens once the sim's states match
    spdlog::info("ready on domain {}", participant.domain_id());

    sim::ScriptedExpert expert;
    uint64_t episode = ~0ull;
    uint64_t answered = 0, refused = 0;
    msg::SimState s;
    dds::SampleMeta meta;
    while (!shutdown_requested()) {
      actions.open_once_matched(states);
      if (!states.take(s, std::chrono::milliseconds(200), &meta)) continue;
      const auto received = std::chrono::steady_clock::now();
      if (s.episode_id() != episode) {
        episode = s.episode_id();
        expert.reset();
      }
      const msg::BodyState* object = target_of(s, true);
      const msg::BodyState* receptacle = target_of(s, false);
      sim::ExpertInput in;
      try {
        if (!object || !receptacle) throw std::runtime_error("no target object or receptacle in the sim state");
        in.object_shape = catalog.object(object->id().to_string()).shape;
        in.receptacle_shape = catalog.receptacle(receptacle->id().to_string()).shape;
        in.obstacles.clear();
        for (const auto& b : s.objects())
          if (!b.is_target()) in.obstacles.push_back({dds::from_msg(b.pose()), catalog.object(b.id().to_string()).shape});
        for (const auto& b : s.receptacles())
          if (!b.is_target())
            in.obstacles.push_back({dds::from_msg(b.pose()), catalog.receptacle(b.id().to_string()).shape});
      } catch (const std::exception& e) {
        if (refused++ < 5) spdlog::warn("episode {} step {}: cannot act: {}", s.episode_id(), s.step(), e.what());
        continue;
      }
      in.ee_pose = dds::from_msg(s.ee_pose());
      in.ee_target = dds::from_msg(s.ee_target_pose());
      in.gripper_opening_m = s.gripper_opening_m();
      in.object_grasped = s.object_grasped();
      in.object_pose = dds::from_msg(object->pose());
      in.receptacle_pose = dds::from_msg(receptacle->pose());
      const sim::Action a = expert.act(in);

      dds::Writer<msg::Action>& writer = actions.ready(meta.writer_participant, std::chrono::seconds(5));
      msg::Action& out = writer.sample();
      out.episode_id(s.episode_id());
      out.step(s.step());
      for (int d = 0; d < sim::kActionDims; ++d) out.control()[d] = static_cast<float>(a.values[d]);
      out.logp(0.0f);  // deterministic policy: the chosen action has probability 1
      out.adapter_version(0);
      out.latency_us(static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                               std::chrono::steady_clock::now() - received).count()));
      if (writer.write(out)) ++answered;
    }
    spdlog::info("shutting down: {} actions, {} states refused, {} rejected", answered, refused, states.reject_count());
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  return 0;
}
