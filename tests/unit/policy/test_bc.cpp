// Behaviour cloning (BcTrainer): the loss falls, a resumed run equals the uninterrupted one, bad
// configurations are refused, and the gripper's open weight has the gradient and the effect it
// names. A tiny model and synthetic data keep it fast.
#include <gtest/gtest.h>

#include "../../support/scratch.h"
#include "../../support/small_vla.h"

#include <filesystem>

#include "ttvla/policy/bc.h"

using namespace ttvla;
using namespace ttvla::policy;

namespace {

// small_vla_config() at 32x24 with 8 channels throughout: room for the brightness signal.
CompactVlaConfig tiny_config() {
  CompactVlaConfig c = ttvla::testing::small_vla_config();
  c.image_w = 32, c.image_h = 24, c.channels = {8, 8, 8, 8}, c.hidden = 32, c.tokenizer.buckets = 64;
  return c;
}

// 6 episodes x 8 steps; the label's x follows the frame's brightness, so there is signal to learn.
BcData synthetic_data() {
  BcData d;
  d.frame_w = 32, d.frame_h = 24;
  d.instructions = {"put the carrot on the plate", "put the spoon in the bowl"};
  Rng rng(5);
  for (int e = 0; e < 6; ++e)
    for (int t = 0; t < 8; ++t) {
      const uint8_t level = static_cast<uint8_t>(30 * t);
      for (int i = 0; i < 32 * 24 * 3; ++i) d.frames.push_back(static_cast<uint8_t>(level + rng.below(20)));
      d.proprio.push_back({0.1f * t, 0, 0.2f, 1, 0, 0, 0, 0.04f});
      d.labels.push_back({0.002f * t - 0.007f, 0.001f * e, -0.004f, 0, 0, 0.01f * (t % 3), t < 4 ? 1.0f : -1.0f});
      d.instruction.push_back(e % 2);
      d.episode.push_back(e);
      d.object_offset_m.push_back({0.01f * t - 0.03f, 0.005f * (e % 2), -0.05f});  // follows the brightness
    }
  return d;
}

BcConfig small_bc() {
  BcConfig c;
  c.epochs = 12;
  c.batch = 8;
  c.lr = 3e-3f;
  c.warmup_steps = 2;
  c.val_fraction = 0.2;
  c.augmentation.max_shift_px = 1;
  return c;
}

CompactVla fresh_model(uint64_t seed) {
  CompactVla m(tiny_config());
  Rng rng(seed);
  m.init_base(rng);
  return m;
}

}  // namespace

TEST(BcTrainer, TrainingLossFallsAndValidationIsMeasured) {
  const BcData data = synthetic_data();
  CompactVla model = fresh_model(1);
  BcTrainer trainer(data, model, small_bc());
  EXPECT_EQ(trainer.val_samples(), 8u);  // one whole episode of 6 held out
  EXPECT_EQ(trainer.train_samples(), 40u);
  const double first = trainer.step().loss;
  double last = 0;
  while (trainer.step_index() < trainer.total_steps()) last = trainer.step().loss;
  EXPECT_LT(last, 0.6 * first);
  const BcMetrics val = trainer.validate();
  EXPECT_TRUE(std::isfinite(val.loss));
  EXPECT_GT(val.gripper_accuracy, 0.5);
}

// The localisation head learns the object's offset, which the synthetic frames encode.
TEST(BcTrainer, LocalisationLossLearnsTheObjectOffset) {
  const BcData data = synthetic_data();
  CompactVla model = fresh_model(1);
  BcConfig cfg = small_bc();
  cfg.aux_weight = 1.0f;
  BcTrainer trainer(data, model, cfg);
  const double first = trainer.step().object_offset_rmse_m;
  while (trainer.step_index() < trainer.total_steps()) trainer.step();
  const BcMetrics val = trainer.validate();
  EXPECT_GT(first, 0.0);
  EXPECT_LT(val.object_offset_rmse_m, 0.5 * first);
  // Without the loss it is not measured; with it, offsets must be there for every sample.
  CompactVla plain_model = fresh_model(1);
  EXPECT_EQ(BcTrainer(data, plain_model, small_bc()).validate().object_offset_rmse_m, 0.0);
  BcData no_offsets = data;
  no_offsets.object_offset_m.clear();
  CompactVla m = fresh_model(1);
  EXPECT_THROW(BcTrainer(no_offsets, m, cfg), std::invalid_argument);
}

namespace {

void expect_resumed_run_equals_uninterrupted(const BcConfig& cfg, const std::string& name) {
  const BcData data = synthetic_data();
  CompactVla straight = fresh_model(1);
  BcTrainer a(data, straight, cfg);
  while (a.step_index() < a.total_steps()) a.step();

  const std::string ckpt = ttvla::test::scratch_path(name);
  {
    CompactVla first_half = fresh_model(1);
    BcTrainer b(data, first_half, cfg);
    for (int i = 0; i < a.total_steps() / 2; ++i) b.step();
    b.save_checkpoint(ckpt);
  }
  CompactVla resumed = fresh_model(99);  // other initial weights: the checkpoint must replace them
  BcTrainer c(data, resumed, cfg);
  c.resume(ckpt);
  EXPECT_EQ(c.step_index(), a.total_steps() / 2);
  while (c.step_index() < c.total_steps()) c.step();
  EXPECT_EQ(resumed.base_model_id(), straight.base_model_id());
  for (const char* suffix : {"", ".optim", ".aux"}) std::filesystem::remove(ckpt + suffix);
}

}  // namespace

TEST(BcTrainer, ResumedRunEqualsTheUninterruptedRun) {
  BcConfig cfg = small_bc();
  cfg.epochs = 2;
  expect_resumed_run_equals_uninterrupted(cfg, "bc_resume.safetensors");
  cfg.aux_weight = 1.0f;  // the localisation head is part of the training state
  expect_resumed_run_equals_uninterrupted(cfg, "bc_resume_aux.safetensors");
}

TEST(BcTrainer, ResumeRefusesACheckpointOfAnotherSchedule) {
  const BcData data = synthetic_data();
  const std::string ckpt = ttvla::test::scratch_path("bc_other.safetensors");
  CompactVla m = fresh_model(1);
  BcTrainer(data, m, small_bc()).save_checkpoint(ckpt);
  BcConfig other = small_bc();
  other.epochs = 3;
  CompactVla m2 = fresh_model(1);
  BcTrainer t(data, m2, other);
  EXPECT_THROW(t.resume(ckpt), std::invalid_argument);
  std::filesystem::remove(ckpt);
  std::filesystem::remove(ckpt + ".optim");
}

TEST(BcTrainer, RefusesEmptyDataAndBadConfigurations) {
  CompactVla m = fresh_model(1);
  EXPECT_THROW(BcTrainer(BcData{}, m, small_bc()), std::invalid_argument);
  const BcData data = synthetic_data();
  BcConfig bad = small_bc();
  bad.threads = 16;  // more threads than samples per batch
  EXPECT_THROW(BcTrainer(data, m, bad), std::invalid_argument);
  bad = small_bc();
  bad.val_fraction = 0.7;
  EXPECT_THROW(BcTrainer(data, m, bad), std::invalid_argument);
}

TEST(BcTrainer, FitsTheActionTokenizerOnTrainingLabels) {
  const BcData data = synthetic_data();
  CompactVla m = fresh_model(1);
  BcTrainer t(data, m, small_bc());
  // x labels span [-0.007, 0.007]: the 1st/99th percentiles sit just inside.
  EXPECT_LT(m.actions.low()[0], -0.006f);
  EXPECT_GT(m.actions.high()[0], 0.006f);
  EXPECT_TRUE(m.tokenizer.unknown_words("put the carrot on the plate").empty());
  EXPECT_FALSE(m.tokenizer.unknown_words("put the zucchini on the plate").empty());
}

// The weighted loss's gradient, against central differences of the loss it names.
TEST(BcLoss, GripperOpenWeightGradientMatchesFiniteDifferences) {
  constexpr int kBins = ActionTokenizer::kBins, kCols = ActionTokenizer::kDims * kBins;
  Rng rng(3);
  Matrix logits(2, kCols);
  for (Eigen::Index i = 0; i < logits.size(); ++i) logits.data()[i] = static_cast<float>(rng.normal());
  TokenMatrix tokens(2, ActionTokenizer::kDims);
  for (int d = 0; d < ActionTokenizer::kDims; ++d) tokens(0, d) = 7 * d + 3, tokens(1, d) = 200 - d;
  tokens(0, ActionTokenizer::kGripperDim) = kBins - 1;  // open: weighted
  tokens(1, ActionTokenizer::kGripperDim) = 0;          // close: weight 1
  const float scale = 0.5f, weight = 3.0f;
  auto loss = [&](const Matrix& z) {
    Matrix lp;
    grouped_log_softmax(z, ActionTokenizer::kDims, lp);
    double l = 0;
    for (int i = 0; i < 2; ++i)
      for (int d = 0; d < ActionTokenizer::kDims; ++d) {
        const double w = d == ActionTokenizer::kGripperDim && tokens(i, d) == kBins - 1 ? weight : 1.0;
        l -= scale * w * lp(i, d * kBins + tokens(i, d));
      }
    return l;
  };
  Matrix log_probs, dlogits;
  grouped_log_softmax(logits, ActionTokenizer::kDims, log_probs);
  log_prob_backward(log_probs, tokens, Vector::Constant(2, -scale), dlogits);  // of scale * -logp
  weight_open_gripper(tokens, weight, dlogits);
  const int g = ActionTokenizer::kGripperDim * kBins;
  for (const auto& [i, c] : std::vector<std::pair<int, int>>{{0, g + kBins - 1}, {0, g + 5}, {1, g}, {1, g + 9},
                                                              {0, 3}, {1, 200}, {1, kBins + 17}}) {
    const float eps = 1e-2f;
    Matrix plus = logits, minus = logits;
    plus(i, c) += eps, minus(i, c) -= eps;
    const double numeric = (loss(plus) - loss(minus)) / (2 * eps);
    EXPECT_NEAR(dlogits(i, c), numeric, 2e-3 + 1e-2 * std::abs(numeric)) << "sample " << i << " column " << c;
  }
}

// Where the demonstrations cannot tell open from close (a coin decides), plain cloning learns
// p(close) ~ 0.5 and an open weight of 3 about 0.25: weighted cross-entropy's optimum is
// p = q / (q + w (1 - q)).
TEST(BcTrainer, GripperOpenWeightLowersTheProbabilityOfClosingWhereUnsure) {
  BcData data = synthetic_data();
  Rng coin(11);
  for (auto& label : data.labels) label[ActionTokenizer::kGripperDim] = coin.uniform() < 0.5 ? 1.0f : -1.0f;
  auto mean_p_close = [&](float weight) {
    CompactVla model = fresh_model(1);
    BcConfig config = small_bc();
    config.epochs = 30;
    config.gripper_open_weight = weight;
    BcTrainer trainer(data, model, config);
    while (trainer.step_index() < trainer.total_steps()) trainer.step();
    std::vector<std::vector<int32_t>> texts;
    for (const auto& t : data.instructions) texts.push_back(model.tokenizer.encode(t));
    std::vector<VlaInput> batch;
    for (size_t i = 0; i < data.size(); ++i)
      batch.push_back({data.frame(i), data.frame_w, data.frame_h, data.proprio[i].data(), &texts[data.instruction[i]]});
    VlaWorkspace ws;
    model.forward(batch, ws);
    const int g = ActionTokenizer::kGripperDim * ActionTokenizer::kBins;
    double p = 0;
    for (Eigen::Index i = 0; i < ws.log_probs.rows(); ++i)
      for (int k = 0; k < ActionTokenizer::kBins / 2; ++k) p += std::exp(ws.log_probs(i, g + k));
    return p / static_cast<double>(data.size());
  };
  const double plain = mean_p_close(1.0f), weighted = mean_p_close(3.0f);
  EXPECT_NEAR(plain, 0.5, 0.15);
  EXPECT_NEAR(weighted, 0.25, 0.1);
}
