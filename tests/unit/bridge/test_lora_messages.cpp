// LoRA adapters as LoraDelta messages: the round trip keeps every value, the message passes the
// transport validation (sealed), and inconsistent messages are refused.
#include <gtest/gtest.h>

#include "../../support/small_vla.h"

#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/topics.h"
#include "ttvla/dds/validate.h"
#include "ttvla/policy/model.h"

using namespace ttvla;

namespace {

policy::CompactVla small_model() {
  policy::CompactVla m = ttvla::testing::small_vla(1);
  Rng rng(1);
  policy::LoraTargets targets;
  targets.config.rank = 4;
  m.attach_lora(targets, rng);
  for (const auto& name : m.lora_layers()) m.layer(name)->B.setConstant(0.25f);
  return m;
}

}  // namespace

TEST(LoraMessages, RoundTripKeepsTheAdapterAndIsSealed) {
  policy::CompactVla model = small_model();
  const policy::Safetensors adapter = model.export_adapter();
  msg::LoraDelta d = dds::make_sample<msg::LoraDelta>();
  bridge::fill_lora_delta(adapter, 3, 42, 23, d);
  EXPECT_FALSE(dds::validate(d).has_value());
  EXPECT_EQ(d.version(), 3u);
  EXPECT_EQ(d.episode_id(), 42u);
  EXPECT_EQ(d.after_step(), 23u);
  ASSERT_EQ(d.tensors().size(), 3u);
  EXPECT_EQ(d.tensors()[0].name(), "fc1");
  EXPECT_EQ(d.tensors()[0].rank(), 4u);
  EXPECT_FLOAT_EQ(d.tensors()[0].alpha(), 16.0f);

  const policy::Safetensors back = bridge::adapter_from_lora_delta(d);
  ASSERT_EQ(back.tensors.size(), adapter.tensors.size());
  for (const auto& [name, t] : adapter.tensors) {
    EXPECT_EQ(back.tensors.at(name).shape, t.shape) << name;
    EXPECT_EQ(back.tensors.at(name).data, t.data) << name;
  }
  policy::CompactVla other = small_model();
  for (const auto& name : other.lora_layers()) other.layer(name)->B.setZero();
  other.import_adapter(back, "round trip");
  EXPECT_EQ(other.export_adapter().tensors.at("head.lora_B").data, adapter.tensors.at("head.lora_B").data);
}

TEST(LoraMessages, EmptyAdapterIsThePretrainedPolicy) {
  policy::CompactVla model = small_model();
  policy::Safetensors none;
  none.metadata = {{"format", "ttvla.lora.v1"}, {"base_model_id", model.base_model_id()}, {"layers", ""}};
  msg::LoraDelta d = dds::make_sample<msg::LoraDelta>();
  bridge::fill_lora_delta(none, 0, 1, 0, d);
  EXPECT_TRUE(d.tensors().empty());
  EXPECT_FALSE(dds::validate(d).has_value());
}

TEST(LoraMessages, MixedRanksOrRepeatedLayersAreRefused) {
  policy::CompactVla model = small_model();
  msg::LoraDelta d = dds::make_sample<msg::LoraDelta>();
  bridge::fill_lora_delta(model.export_adapter(), 1, 1, 7, d);
  msg::LoraDelta mixed = d;
  mixed.tensors()[1].alpha(8.0f);
  EXPECT_THROW(bridge::adapter_from_lora_delta(mixed), std::invalid_argument);
  msg::LoraDelta repeated = d;
  repeated.tensors()[1] = repeated.tensors()[0];
  EXPECT_THROW(bridge::adapter_from_lora_delta(repeated), std::invalid_argument);
}
