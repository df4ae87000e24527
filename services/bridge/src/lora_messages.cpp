// LoRA adapters as topic messages: see lora_messages.h.
#include "ttvla/bridge/lora_messages.h"

#include <nlohmann/json.hpp>

#include <stdexcept>

#include "ttvla/dds/validate.h"
#include "ttvla/policy/model.h"

namespace ttvla::bridge {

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
