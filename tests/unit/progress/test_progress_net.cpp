// The learned progress estimator: exact gradients, incremental scoring equal to batch scoring,
// weights round trip and validation, bad frames, and training that learns a progress signal.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "../policy/fd_check.h"
#include "ttvla/progress/progress_net.h"
#include "ttvla/progress/trainer.h"

namespace ttvla::progress {
namespace {

ProgressNetConfig small_config() {
  ProgressNetConfig c;
  c.image_w = 32;
  c.image_h = 24;
  c.channels = {4, 6, 5};
  c.embed_dim = 6;
  c.hidden = 12;
  c.tokenizer.buckets = 97;
  return c;
}

ProgressNet make_net(Rng& rng) {
  ProgressNet net(small_config());
  net.init_base(rng);
  // Non-zero FiLM so that its gradients (and the embedding's through it) are exercised.
  for (auto& f : net.film) policy::test::fill_normal(f.linear.W, rng, 0.3);
  return net;
}

std::vector<uint8_t> random_frame(int w, int h, Rng& rng) {
  std::vector<uint8_t> px(static_cast<size_t>(w) * h * 3);
  for (auto& p : px) p = static_cast<uint8_t>(rng.below(256));
  return px;
}

TEST(ProgressNet, GradientMatchesFiniteDifference) {
  Rng rng(7);
  ProgressNet net = make_net(rng);
  const std::vector<int32_t> tokens = net.tokenizer.encode("put the carrot on the plate");
  std::vector<std::vector<uint8_t>> px;
  for (int i = 0; i < 4; ++i) px.push_back(random_frame(32, 24, rng));
  const std::vector<FrameInput> current = {{px[0].data(), 32, 24, &tokens}, {px[1].data(), 32, 24, &tokens}};
  const std::vector<FrameInput> first = {{px[2].data(), 32, 24, &tokens}, {px[3].data(), 32, 24, &tokens}};
  Vector weight(2);
  weight << 0.7f, -1.2f;
  TrunkWorkspace ws, first_ws;
  HeadWorkspace hs;
  // The trainer's loss shape: first frames are inputs, the gradient flows through the current ones.
  Matrix first_features;
  net.trunk(first, first_ws);
  first_features = first_ws.features;
  auto loss = [&] {
    net.trunk(current, ws);
    net.head(ws.features, first_features, ws.embedding, hs);
    return double(weight.dot(hs.logit.col(0)));
  };
  loss();
  ProgressNetGrad grad;
  net.init_grad(grad);
  net.backward(weight, hs, ws, grad);
  std::vector<ParamRef> params = net.params(grad);
  ASSERT_EQ(params.size(), 2u * 7 + 1);
  for (const ParamRef& p : params) {
    if (p.name == "embedding.weight") {
      // Only the rows of the instruction's tokens move.
      for (int32_t t : tokens)
        policy::test::expect_gradient_matches(p.name, p.value + t * 6, p.grad + t * 6, 6, loss, rng, 6, 5e-3f, 3e-2, 2e-3);
      continue;
    }
    policy::test::expect_directional_derivative(p.name, p.value, p.grad, policy::test::random_direction(p.size, rng), loss);
  }
}

TEST(ProgressEstimator, IncrementalScoringEqualsBatchScoring) {
  Rng rng(8);
  ProgressNet net = make_net(rng);
  const std::string instruction = "put the spoon in the basket";
  const std::vector<int32_t> tokens = net.tokenizer.encode(instruction);
  std::vector<std::vector<uint8_t>> frames;
  for (int t = 0; t < 5; ++t) frames.push_back(random_frame(64, 48, rng));  // resized to 32x24 inside

  std::vector<FrameInput> all, first;
  for (auto& f : frames) all.push_back({f.data(), 64, 48, &tokens});
  TrunkWorkspace ws, ws0;
  HeadWorkspace hs;
  first.push_back(all[0]);
  net.trunk(first, ws0);
  net.trunk(all, ws);
  net.head(ws.features, ws0.features.row(0).replicate(5, 1), ws.embedding, hs);

  ProgressEstimator estimator(net);
  for (int episode = 0; episode < 2; ++episode) {  // a second episode starts afresh
    estimator.reset(instruction);
    for (int t = 0; t < 5; ++t) {
      const float p = estimator.score(frames[t].data(), 64, 48);
      EXPECT_FLOAT_EQ(p, sigmoid(hs.logit(t, 0))) << "episode " << episode << " frame " << t;
      EXPECT_GE(p, 0.0f);
      EXPECT_LE(p, 1.0f);
    }
    EXPECT_EQ(estimator.frames_scored(), 5);
  }
}

TEST(ProgressEstimator, RejectsBadFramesAndKeepsItsEpisode) {
  Rng rng(9);
  ProgressNet net = make_net(rng);
  ProgressEstimator estimator(net);
  EXPECT_THROW(estimator.reset(""), std::invalid_argument);
  estimator.reset("open the drawer");
  const auto frame = random_frame(32, 24, rng);
  const float p0 = estimator.score(frame.data(), 32, 24);
  const float again = [&] {  // the same frame as the second of the episode, for comparison below
    ProgressEstimator other(net);
    other.reset("open the drawer");
    other.score(frame.data(), 32, 24);
    return other.score(frame.data(), 32, 24);
  }();
  try {
    estimator.score(frame.data(), 16, 12);
    FAIL() << "a 16x12 frame was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("16x12 is smaller"), std::string::npos) << e.what();
  }
  EXPECT_THROW(estimator.score(nullptr, 32, 24), std::invalid_argument);
  EXPECT_EQ(estimator.frames_scored(), 1);  // the rejected frames did not count
  EXPECT_FLOAT_EQ(estimator.score(frame.data(), 32, 24), again) << "the episode's first frame was kept";
  EXPECT_GE(p0, 0.0f);
}

// Training's augmentation is the policy's (policy::augment_image): each sample of a batch in
// turn, with its draws from the one rng, on the frame scaled to [-1, 1].
TEST(ProgressNet, TheTrunkAugmentsEachSampleAsThePolicyDoes) {
  Rng rng(13);
  ProgressNet net = make_net(rng);
  const std::vector<int32_t> tokens = net.tokenizer.encode("stack the cups");
  const auto a = random_frame(32, 24, rng), b = random_frame(32, 24, rng);
  const std::vector<FrameInput> batch = {{a.data(), 32, 24, &tokens}, {b.data(), 32, 24, &tokens}};
  TrunkWorkspace plain, augmented;
  net.trunk(batch, plain);
  const ProgressAugmentation aug;  // the defaults: shift and every jitter
  Rng train_rng(21), expected_rng(21);
  net.trunk(batch, augmented, &aug, &train_rng);
  Matrix expected = plain.image;
  std::vector<float> scratch;
  const size_t plane = 32 * 24 * 3;
  for (size_t s = 0; s < batch.size(); ++s)
    policy::augment_image(expected.data() + s * plane, 32, 24, aug, expected_rng, scratch);
  EXPECT_EQ(augmented.image, expected);
  EXPECT_NE(augmented.image, plain.image);
  EXPECT_EQ(train_rng.next_u32(), expected_rng.next_u32()) << "the same draws";
}

TEST(ProgressNet, WeightsRoundTripAndAreValidated) {
  Rng rng(10);
  ProgressNet net = make_net(rng);
  net.tokenizer.add_known_words("put the carrot on the plate");
  net.training_summary = R"({"epochs":1})";
  const std::string path = (std::filesystem::temp_directory_path() / "ttvla-progress-roundtrip.safetensors").string();
  net.save(path);
  const ProgressNet back = ProgressNet::load(path);
  EXPECT_EQ(back.model_id(), net.model_id());
  EXPECT_EQ(back.training_summary, net.training_summary);
  EXPECT_EQ(back.tokenizer.known_words(), net.tokenizer.known_words());
  EXPECT_EQ(back.fc1.W, net.fc1.W);

  policy::Safetensors st = net.to_safetensors();
  st.tensors.at("fc2.weight").data[0] += 1.0f;  // tampered: the id no longer matches
  EXPECT_THROW(ProgressNet::from_safetensors(st, "tampered"), std::invalid_argument);
  st = net.to_safetensors();
  st.tensors.at("conv1.bias").data[0] = std::nanf("");
  EXPECT_THROW(ProgressNet::from_safetensors(st, "nan"), std::invalid_argument);
  st = net.to_safetensors();
  st.metadata["format"] = "ttvla.compact_vla.v1";
  try {
    ProgressNet::from_safetensors(st, "policy.safetensors");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("policy.safetensors: format"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}

// Synthetic episodes: a bright square crosses a dark frame left to right; progress is its
// position. Two instructions, one of which runs the other way, so the instruction matters.
ProgressData synthetic_data(int episodes, uint64_t seed) {
  ProgressData d;
  d.frame_w = 32;
  d.frame_h = 24;
  d.instructions = {"move right", "move left"};
  Rng rng(seed);
  for (int e = 0; e < episodes; ++e) {
    const int which = e % 2, steps = 12 + static_cast<int>(rng.below(8));
    const int y0 = 4 + static_cast<int>(rng.below(12));
    d.episode_first.push_back(d.size());
    d.instruction.push_back(which);
    for (int t = 0; t < steps; ++t) {
      const float y = float(t) / float(steps - 1);
      const int x0 = static_cast<int>(std::lround((which == 0 ? y : 1.0f - y) * 24));
      std::vector<uint8_t> px(32 * 24 * 3, 20);
      for (int yy = y0; yy < y0 + 6; ++yy)
        for (int xx = x0; xx < x0 + 6 && xx < 32; ++xx)
          for (int c = 0; c < 3; ++c) px[(yy * 32 + xx) * 3 + c] = 230;
      d.frames.insert(d.frames.end(), px.begin(), px.end());
      d.labels.push_back(y);
      d.episode.push_back(e);
    }
  }
  return d;
}

TEST(ProgressTrainer, LearnsAProgressSignalFromPixelsAndInstruction) {
  const ProgressData data = synthetic_data(40, 3);
  Rng rng(11);
  ProgressNet net(small_config());
  net.init_base(rng);
  ProgressTrainConfig config;
  config.epochs = 30;
  config.batch = 32;
  config.lr = 3e-3f;
  config.warmup_steps = 20;
  config.val_fraction = 0.2;
  config.augmentation.max_shift_px = 1;
  ProgressTrainer trainer(data, net, config);
  EXPECT_EQ(trainer.val_episodes(), 8u);
  const ProgressMetrics before = trainer.validate();
  while (trainer.step_index() < trainer.total_steps()) trainer.step();
  const ProgressMetrics after = trainer.validate();
  EXPECT_LT(after.mae, 0.06) << "before " << before.mae;
  EXPECT_LT(after.loss, before.loss);
  EXPECT_GT(after.interval_diff_correlation, 0.7) << "mae " << after.mae << " step corr " << after.step_diff_correlation;
}

TEST(ProgressTrainer, ASeedFixesTheRun) {
  const ProgressData data = synthetic_data(10, 4);
  auto run = [&] {
    Rng rng(12);
    ProgressNet net(small_config());
    net.init_base(rng);
    ProgressTrainConfig config;
    config.epochs = 2;
    config.batch = 16;
    ProgressTrainer trainer(data, net, config);
    while (trainer.step_index() < trainer.total_steps()) trainer.step();
    return net.model_id();
  };
  EXPECT_EQ(run(), run());
}

TEST(ProgressTrainer, RejectsLabelsOutsideTheUnitInterval) {
  ProgressData data = synthetic_data(4, 5);
  data.labels[3] = 1.5f;
  ProgressNet net(small_config());
  EXPECT_THROW(ProgressTrainer(data, net, {}), std::invalid_argument);
}

}  // namespace
}  // namespace ttvla::progress
