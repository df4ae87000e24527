// Message <-> core conversions: see conversions.h.
#include "ttvla/bridge/conversions.h"

#include <nlohmann/json.hpp>

#include <ctime>

#include <stdexcept>

#include "ttvla/dds/pose_convert.h"
#include "ttvla/dds/validate.h"
#include "ttvla/policy/model.h"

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

policy::VlaInput to_vla_input(const msg::Observation& obs, const std::vector<int32_t>* tokens) {
  return {obs.pixels().data(), static_cast<int>(obs.width()), static_cast<int>(obs.height()), obs.proprio().data(),
          tokens};
}

namespace {

const msg::BodyState* target_of(const std::vector<msg::BodyState>& bodies) {
  for (const auto& b : bodies)
    if (b.is_target()) return &b;
  return nullptr;
}

}  // namespace

sim::ExpertInput to_expert_input(const msg::SimState& s, const sim::Catalog& catalog) {
  const msg::BodyState* object = target_of(s.objects());
  const msg::BodyState* receptacle = target_of(s.receptacles());
  if (!object || !receptacle) throw std::runtime_error("no target object or receptacle in the sim state");
  sim::ExpertInput in;
  in.object_shape = catalog.object(object->id().to_string()).shape;
  in.receptacle_shape = catalog.receptacle(receptacle->id().to_string()).shape;
  for (const auto& b : s.objects())
    if (!b.is_target()) in.obstacles.push_back({dds::from_msg(b.pose()), catalog.object(b.id().to_string()).shape});
  for (const auto& b : s.receptacles())
    if (!b.is_target()) in.obstacles.push_back({dds::from_msg(b.pose()), catalog.receptacle(b.id().to_string()).shape});
  in.ee_pose = dds::from_msg(s.ee_pose());
  in.ee_target = dds::from_msg(s.ee_target_pose());
  in.gripper_opening_m = s.gripper_opening_m();
  in.object_grasped = s.object_grasped();
  in.object_pose = dds::from_msg(object->pose());
  in.receptacle_pose = dds::from_msg(receptacle->pose());
  return in;
}

void fill_action(const policy::ActResult& r, uint64_t episode_id, uint32_t step, uint32_t adapter_version,
                 uint32_t latency_us, msg::Action& a) {
  a.schema_version(msg::CURRENT_SCHEMA_VERSION);
  a.episode_id(episode_id);
  a.step(step);
  for (int d = 0; d < policy::ActionTokenizer::kDims; ++d) {
    a.tokens()[d] = static_cast<uint8_t>(r.tokens[d]);
    a.control()[d] = r.action[d];
  }
  a.logp(r.logp);
  a.adapter_version(adapter_version);
  a.latency_us(latency_us);
  a.failure("");
}

void fill_action(const sim::Action& action, uint64_t episode_id, uint32_t step, uint32_t latency_us, msg::Action& a) {
  a.schema_version(msg::CURRENT_SCHEMA_VERSION);
  a.episode_id(episode_id);
  a.step(step);
  for (int d = 0; d < sim::kActionDims; ++d) a.control()[d] = static_cast<float>(action.values[d]);
  a.logp(0.0f);  // deterministic policy: the chosen action has probability 1
  a.adapter_version(0);
  a.latency_us(latency_us);
  a.failure("");
}

sim::Action to_sim_action(const msg::Action& a) {
  sim::Action out;
  for (int d = 0; d < sim::kActionDims; ++d) out.values[d] = a.control()[d];
  return out;
}

learner::ActionPart to_action_part(const msg::Action& a) {
  return {a.episode_id(), a.step(), std::vector<uint8_t>(a.tokens().begin(), a.tokens().end()), a.logp(),
          a.adapter_version()};
}

void fill_progress(uint64_t episode_id, uint32_t step, float estimate, const char* estimator, uint32_t latency_us,
                   msg::Progress& p) {
  p.schema_version(msg::CURRENT_SCHEMA_VERSION);
  p.episode_id(episode_id);
  p.step(step);
  p.estimate(estimate);
  p.estimator(estimator);
  p.latency_us(latency_us);
}

learner::ProgressPart to_progress_part(const msg::Progress& p) { return {p.episode_id(), p.step(), p.estimate()}; }


void fill_lora_delta(const policy::Safetensors& adapter, uint32_t version, uint64_t episode_id, uint32_t after_step,
                     msg::LoraDelta& out) {
  out.schema_version(msg::CURRENT_SCHEMA_VERSION);
  out.base_model_id(adapter.metadata.at("base_model_id"));
  out.version(version);
  out.episode_id(episode_id);
  out.after_step(after_step);
  const std::vector<std::string> layers = policy::parse_layer_list(adapter.metadata.at("layers"));
  const float alpha = layers.empty() ? 0.0f : std::stof(adapter.metadata.at("lora_alpha"));
  out.tensors().clear();
  for (const std::string& name : layers) {
    const policy::Tensor& a = adapter.tensors.at(name + ".lora_A");
    const policy::Tensor& b = adapter.tensors.at(name + ".lora_B");
    msg::LoraTensor t;
    t.name(name);
    t.rank(static_cast<uint32_t>(a.shape.at(0)));
    t.cols(static_cast<uint32_t>(a.shape.at(1)));
    t.rows(static_cast<uint32_t>(b.shape.at(0)));
    t.alpha(alpha);
    t.A(a.data);
    t.B(b.data);
    out.tensors().push_back(std::move(t));
  }
  dds::seal(out);
}

policy::Safetensors adapter_from_lora_delta(const msg::LoraDelta& delta) {
  policy::Safetensors st;
  st.metadata["format"] = "ttvla.lora.v1";
  st.metadata["base_model_id"] = delta.base_model_id();
  std::string layers;
  for (const msg::LoraTensor& t : delta.tensors()) {
    const msg::LoraTensor& first = delta.tensors().front();
    if (t.rank() != first.rank() || t.alpha() != first.alpha())
      throw std::invalid_argument("LoraDelta version " + std::to_string(delta.version()) + ": tensor '" + t.name() +
                                  "' has rank/alpha " + std::to_string(t.rank()) + "/" + std::to_string(t.alpha()) +
                                  ", the first has " + std::to_string(first.rank()) + "/" +
                                  std::to_string(first.alpha()));
    if (st.tensors.count(t.name() + ".lora_A"))
      throw std::invalid_argument("LoraDelta version " + std::to_string(delta.version()) + ": tensor '" + t.name() +
                                  "' appears twice");
    st.tensors[t.name() + ".lora_A"] = {{t.rank(), t.cols()}, t.A()};
    st.tensors[t.name() + ".lora_B"] = {{t.rows(), t.rank()}, t.B()};
    layers += (layers.empty() ? "" : ",") + t.name();
  }
  st.metadata["layers"] = layers;
  if (!delta.tensors().empty()) {
    st.metadata["lora_rank"] = std::to_string(delta.tensors().front().rank());
    st.metadata["lora_alpha"] = nlohmann::json(delta.tensors().front().alpha()).dump();
  }
  return st;
}

}  // namespace ttvla::bridge
