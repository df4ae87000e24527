// Env -> Observation / SimState.
#include "ttvla/bridge/sim_messages.h"

#include <ctime>

#include "ttvla/dds/pose_convert.h"

namespace ttvla::bridge {

uint64_t monotonic_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return uint64_t(ts.tv_sec) * 1000000000ull + uint64_t(ts.tv_nsec);
}

void fill_observation(const sim::Env& env, uint64_t episode_id, uint32_t step, uint64_t stamp_ns,
                      msg::Observation& o) {
  o.schema_version(msg::CURRENT_SCHEMA_VERSION);
  o.episode_id(episode_id);
  o.step(step);
  o.stamp_ns(stamp_ns);
  o.instruction(env.instruction().substr(0, msg::MAX_INSTRUCTION_CHARS - 1));
  o.width(env.width());
  o.height(env.height());
  o.pixels().assign(env.rgb().begin(), env.rgb().end());
  o.proprio() = env.proprio();
}

void fill_sim_state(const sim::Env& env, uint64_t episode_id, uint32_t step, uint64_t stamp_ns,
                    msg::SimState& s) {
  const sim::PhysicsWorld& physics = env.physics();
  s.schema_version(msg::CURRENT_SCHEMA_VERSION);
  s.episode_id(episode_id);
  s.step(step);
  s.stamp_ns(stamp_ns);
  s.ee_pose(dds::to_msg(physics.ee_pose()));
  s.ee_target_pose(dds::to_msg(physics.ee_target()));
  s.gripper_opening_m(physics.gripper_opening_m());
  s.gripper_closed(physics.gripper_close_commanded());
  s.object_grasped(physics.object_grasped(0));
  s.staged_progress(static_cast<float>(env.staged_progress()));
  s.objects().resize(physics.object_count());
  for (int i = 0; i < physics.object_count(); ++i) {
    msg::BodyState& b = s.objects()[i];
    b.id(physics.object_spec(i).id);
    b.pose(dds::to_msg(physics.object_pose(i)));
    b.is_target(i == 0);
  }
  s.receptacles().resize(physics.receptacle_count());
  for (int i = 0; i < physics.receptacle_count(); ++i) {
    msg::BodyState& b = s.receptacles()[i];
    b.id(physics.receptacle_spec(i).id);
    b.pose(dds::to_msg(physics.receptacle_pose(i)));
    b.is_target(i == 0);
  }
}

}  // namespace ttvla::bridge
