// CompactVla: the log-likelihood gradient with respect to every LoRA parameter (finite
// differences per entry and along random directions), B = 0 is the base model, merged equals
// unmerged, weights and adapters round-trip through safetensors with validation, and forward
// does not allocate in the steady state.
#include <gtest/gtest.h>

#include "../../support/small_vla.h"

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "fd_check.h"
#include "ttvla/policy/model.h"

#include <opencv2/imgproc.hpp>

#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define TTVLA_SANITIZER_ALLOCATOR 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define TTVLA_SANITIZER_ALLOCATOR 1
#endif

// Counting allocations for the steady-state test.
namespace {
std::atomic<bool> g_count_mallocs{false};
std::atomic<long> g_mallocs{0};
void count_malloc() {
  if (g_count_mallocs.load(std::memory_order_relaxed)) g_mallocs.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace
#ifdef TTVLA_SANITIZER_ALLOCATOR
// A sanitizer owns malloc and free: replacing malloc alone would pair glibc's malloc with the
// sanitizer's free (under ASan the binary died before main, in ASan's own start-up, freeing a
// dlerror string glibc had allocated). Its allocation hook counts instead.
#include <sanitizer/allocator_interface.h>
namespace {
[[maybe_unused]] const int g_malloc_hook = __sanitizer_install_malloc_and_free_hooks(
    [](const volatile void*, size_t) { count_malloc(); }, [](const volatile void*) {});
}  // namespace
#else
// glibc exports __libc_malloc; free stays glibc's.
extern "C" void* __libc_malloc(size_t size);
extern "C" void* malloc(size_t size) noexcept {
  count_malloc();
  return __libc_malloc(size);
}
#endif

namespace ttvla::policy {
namespace {

using test::fill_normal;

CompactVlaConfig small_config() { return ttvla::testing::small_vla_config(); }

struct Batch {
  std::vector<std::vector<uint8_t>> frames;
  std::vector<std::array<float, 8>> proprio;
  std::vector<std::vector<int32_t>> tokens;
  std::vector<VlaInput> inputs;
};

Batch make_batch(const CompactVla& model, int n, int width, int height, Rng& rng) {
  static const char* kTexts[] = {"put the red cube on the plate", "pick up the banana", "place the mug in the box"};
  Batch b;
  b.frames.resize(n);
  b.proprio.resize(n);
  b.tokens.resize(n);
  for (int i = 0; i < n; ++i) {
    b.frames[i].resize(static_cast<size_t>(width) * height * 3);
    for (auto& v : b.frames[i]) v = static_cast<uint8_t>(rng.below(256));
    for (auto& p : b.proprio[i]) p = static_cast<float>(rng.normal());
    b.tokens[i] = model.tokenizer.encode(kTexts[i % 3]);
  }
  for (int i = 0; i < n; ++i) b.inputs.push_back({b.frames[i].data(), width, height, b.proprio[i].data(), &b.tokens[i]});
  return b;
}

TokenMatrix random_tokens(int n, Rng& rng) {
  TokenMatrix t(n, ActionTokenizer::kDims);
  for (Eigen::Index i = 0; i < t.size(); ++i) t.data()[i] = static_cast<int32_t>(rng.below(ActionTokenizer::kBins));
  return t;
}

// A model with an adapter on every layer and B drawn as if trained (so that dA != 0), and
// non-zero FiLM base weights (so that the conditioning path matters).
CompactVla make_model(Rng& rng, const std::vector<std::string>& targets = CompactVla::layer_names()) {
  CompactVla model(small_config());
  model.init_base(rng);
  for (auto& f : model.film) fill_normal(f.linear.W, rng, 0.2);
  model.attach_lora({targets, LoraConfig{3, 6.0f}}, rng);
  for (const std::string& name : targets) fill_normal(model.layer(name)->B, rng, 0.2);
  return model;
}

TEST(CompactVla, LogProbGradientMatchesFiniteDifference) {
  Rng rng(21);
  CompactVla model = make_model(rng);
  Batch batch = make_batch(model, 3, 32, 24, rng);
  const TokenMatrix tokens = random_tokens(3, rng);
  Vector weight(3);
  weight << 1.3f, -0.6f, 0.8f;  // PPO-style signed per-sample weights
  VlaWorkspace ws;
  auto loss = [&] {
    model.forward(batch.inputs, ws);
    return test::weighted_log_prob(ws.log_probs, tokens, weight);
  };
  const double total = loss();
  Vector logp;
  model.log_prob(ws, tokens, logp);
  EXPECT_NEAR(weight.dot(logp), total, 1e-4 * std::abs(total));
  EXPECT_LT(logp.maxCoeff(), 0.0f);
  CompactVlaGrad grad;
  model.init_grad(grad);
  model.backward_log_prob(tokens, weight, ws, grad, /*train_base=*/false);
  std::vector<ParamRef> params = model.lora_params(grad);
  ASSERT_EQ(params.size(), 2 * CompactVla::layer_names().size());

  for (const ParamRef& p : params) {
    // Directional derivative along a random unit direction: robust to float noise, covers every entry.
    test::expect_directional_derivative(p.name, p.value, p.grad, test::random_direction(p.size, rng), loss);

    // The largest entries individually.
    std::vector<size_t> order(p.size);
    for (size_t j = 0; j < p.size; ++j) order[j] = j;
    std::partial_sort(order.begin(), order.begin() + std::min<size_t>(4, p.size), order.end(),
                      [&](size_t a, size_t b) { return std::abs(p.grad[a]) > std::abs(p.grad[b]); });
    for (size_t k = 0; k < std::min<size_t>(4, p.size); ++k) {
      const size_t j = order[k];
      test::expect_gradient_matches(p.name + " top", p.value + j, p.grad + j, 1, loss, rng, 1, 5e-3f, 3e-2, 2e-3);
    }
  }
}

TEST(CompactVla, EntropyGradientThroughTheModel) {
  Rng rng(30);
  CompactVla model = make_model(rng, {"film3", "fc2", "head"});
  Batch batch = make_batch(model, 2, 16, 12, rng);
  Vector weight(2);
  weight << 1.0f, 0.5f;
  VlaWorkspace ws;
  auto loss = [&] {
    model.forward(batch.inputs, ws);
    double s = 0.0;
    for (int i = 0; i < 2; ++i)
      for (Eigen::Index k = 0; k < ws.log_probs.cols(); ++k)
        s -= weight[i] * std::exp(double(ws.log_probs(i, k))) * double(ws.log_probs(i, k));
    return s;
  };
  loss();
  Matrix dlogits;
  entropy_backward(ws.log_probs, ActionTokenizer::kDims, weight, dlogits);
  CompactVlaGrad grad;
  model.init_grad(grad);
  model.backward_logits(dlogits, ws, grad, false);
  for (const ParamRef& p : model.lora_params(grad))
    test::expect_gradient_matches(p.name, p.value, p.grad, p.size, loss, rng, 6, 1e-2f, 3e-2, 2e-3);
}

// Every base weight's gradient of sum_i w_i logp_i against finite differences. With with_extra,
// the loss also has sum(G . h1) for a fixed random G: an auxiliary head's gradient on fc1's
// activations (behaviour cloning's localisation loss), passed to backward as extra_dh1; the
// layers above fc1 do not see it and are left out.
void expect_base_gradients_match(uint64_t seed, bool with_extra) {
  Rng rng(seed);
  CompactVla model = make_model(rng, {});
  Batch batch = make_batch(model, 2, 16, 12, rng);
  const TokenMatrix tokens = random_tokens(2, rng);
  Vector weight = Vector::Ones(2);
  VlaWorkspace ws;
  Matrix g;
  if (with_extra) {
    model.forward(batch.inputs, ws);
    g.resize(ws.h1.rows(), ws.h1.cols());
    fill_normal(g, rng, 0.3);
  }
  auto loss = [&] {
    model.forward(batch.inputs, ws);
    const double logp = test::weighted_log_prob(ws.log_probs, tokens, weight);
    return with_extra ? logp + double((g.array() * ws.h1.array()).sum()) : logp;
  };
  loss();
  CompactVlaGrad grad;
  model.init_grad(grad);
  model.backward_log_prob(tokens, weight, ws, grad, /*train_base=*/true, with_extra ? &g : nullptr);
  for (const ParamRef& p : model.base_params(grad)) {
    if (with_extra && (p.name.rfind("fc2", 0) == 0 || p.name.rfind("head", 0) == 0)) continue;
    test::expect_directional_derivative(p.name, p.value, p.grad, test::random_direction(p.size, rng), loss);
  }
}

TEST(CompactVla, BaseGradientMatchesFiniteDifference) { expect_base_gradients_match(22, false); }

TEST(CompactVla, ExtraGradientOnFc1ActivationsReachesEveryBaseWeight) { expect_base_gradients_match(24, true); }

TEST(CompactVla, DefaultTargetsStopAtTheFusionLayers) {
  Rng rng(23);
  CompactVla model(small_config());
  model.init_base(rng);
  model.attach_lora(LoraTargets{}, rng);
  EXPECT_EQ(model.lora_layers(), (std::vector<std::string>{"fc1", "fc2", "head"}));
  EXPECT_EQ(model.fc1.A.rows(), 32);
  Batch batch = make_batch(model, 2, 16, 12, rng);
  VlaWorkspace ws;
  model.forward(batch.inputs, ws);
  CompactVlaGrad grad;
  model.init_grad(grad);
  Vector weight = Vector::Ones(2);
  model.backward_log_prob(random_tokens(2, rng), weight, ws, grad, false);
  EXPECT_TRUE(grad.head.dA.isZero());  // B = 0: dA = 0, dB != 0
  EXPECT_FALSE(grad.head.dB.isZero());
  EXPECT_FALSE(grad.fc1.dB.isZero());
  EXPECT_TRUE(grad.conv[3].dW.isZero());  // frozen trunk untouched
  EXPECT_THROW(model.attach_lora({{"fc9"}, {}}, rng), std::invalid_argument);
}

TEST(CompactVla, FeaturesPathMatchesFullForward) {
  Rng rng(29);
  CompactVla model = make_model(rng, {"fc1", "fc2", "head"});
  EXPECT_TRUE(model.features_frozen());
  Batch batch = make_batch(model, 3, 32, 24, rng);
  const TokenMatrix tokens = random_tokens(3, rng);
  Vector weight(3);
  weight << 0.5f, -1.0f, 2.0f;
  VlaWorkspace full, cached;
  model.forward(batch.inputs, full);
  const Matrix features = full.fused;  // what a learner keeps per transition
  ASSERT_EQ(features.cols(), model.fusion_features());
  model.forward_features(features, cached);
  EXPECT_EQ(cached.logits, full.logits);
  CompactVlaGrad g_full, g_cached;
  model.init_grad(g_full);
  model.init_grad(g_cached);
  model.backward_log_prob(tokens, weight, full, g_full, false);
  model.backward_log_prob(tokens, weight, cached, g_cached, false);
  EXPECT_EQ(g_full.head.dB, g_cached.head.dB);
  EXPECT_EQ(g_full.fc1.dA, g_cached.fc1.dA);
  // Base training needs the trunk's activations.
  EXPECT_THROW(model.backward_log_prob(tokens, weight, cached, g_cached, true), std::logic_error);
  Rng r2(1);
  model.conv[3].linear.attach_lora(LoraConfig{2, 2.0f}, r2);
  EXPECT_FALSE(model.features_frozen());
}

TEST(CompactVla, DownscaleIsAnAreaAverage) {
  Rng rng(31);
  CompactVla model(small_config());  // 16 x 12
  model.init_base(rng);
  // Integer factor (80 x 60 -> 16 x 12): 5 x 5 box means, scaled to [-1, 1].
  Batch batch = make_batch(model, 2, 80, 60, rng);
  VlaWorkspace ws;
  model.forward(batch.inputs, ws);
  ASSERT_EQ(ws.image.rows(), 2 * 16 * 12);
  for (int s : {0, 1})
    for (int y : {0, 7, 11})
      for (int x : {0, 9, 15})
        for (int c = 0; c < 3; ++c) {
          double sum = 0.0;
          for (int dy = 0; dy < 5; ++dy)
            for (int dx = 0; dx < 5; ++dx) sum += batch.frames[s][((5 * y + dy) * 80 + 5 * x + dx) * 3 + c];
          EXPECT_NEAR(ws.image((s * 12 + y) * 16 + x, c), sum / 25.0 / 127.5 - 1.0, 1e-5);
        }
  // Non-integer factor: a constant frame stays constant (weights sum to 1).
  Batch odd = make_batch(model, 1, 37, 23, rng);
  std::fill(odd.frames[0].begin(), odd.frames[0].end(), uint8_t{200});
  model.forward(odd.inputs, ws);
  EXPECT_LT((ws.image.array() - (200.0f / 127.5f - 1.0f)).abs().maxCoeff(), 1e-5f);
}

TEST(CompactVla, AugmentationShiftsAndJittersDeterministically) {
  Rng rng(32);
  CompactVla model(small_config());
  model.init_base(rng);
  Batch batch = make_batch(model, 2, 32, 24, rng);
  VlaWorkspace plain, a, b;
  model.forward(batch.inputs, plain);
  Augmentation none;
  none.max_shift_px = 0;
  none.contrast = none.channel_gain = none.brightness = 0.0f;
  Rng r0(1);
  model.forward(batch.inputs, a, none, r0);
  EXPECT_EQ(a.image, plain.image);  // a null augmentation is the identity
  EXPECT_EQ(a.logits, plain.logits);
  Augmentation shift_only = none;
  shift_only.max_shift_px = 3;
  Rng r1(2), r2(2);
  model.forward(batch.inputs, a, shift_only, r1);
  model.forward(batch.inputs, b, shift_only, r2);
  EXPECT_EQ(a.image, b.image);  // seeded
  // A shift moves content: some row-major pixel block of the plain image reappears offset.
  bool found = false;
  for (int dy = -3; dy <= 3 && !found; ++dy)
    for (int dx = -3; dx <= 3 && !found; ++dx) {
      bool match = true;
      for (int y = 3; y < 9 && match; ++y)
        for (int x = 3; x < 13 && match; ++x)
          match = a.image.row(y * 16 + x) == plain.image.row((y + dy) * 16 + x + dx);
      found = match;
    }
  EXPECT_TRUE(found);
  Rng r3(3);
  model.forward(batch.inputs, a, Augmentation{}, r3);
  EXPECT_LE(a.image.cwiseAbs().maxCoeff(), 1.0f);
  EXPECT_GT((a.image - plain.image).cwiseAbs().maxCoeff(), 1e-3f);
}

TEST(CompactVla, GradientsOfSplitBatchesAddUp) {
  Rng rng(33);
  CompactVla model = make_model(rng, {"fc2", "head"});
  Batch batch = make_batch(model, 4, 16, 12, rng);
  const TokenMatrix tokens = random_tokens(4, rng);
  Vector weight = Vector::Ones(4);
  VlaWorkspace ws;
  CompactVlaGrad whole, first, second;
  for (auto* g : {&whole, &first, &second}) model.init_grad(*g);
  model.forward(batch.inputs, ws);
  model.backward_log_prob(tokens, weight, ws, whole, true);
  const std::vector<VlaInput> a(batch.inputs.begin(), batch.inputs.begin() + 2), b(batch.inputs.begin() + 2, batch.inputs.end());
  model.forward(a, ws);
  model.backward_log_prob(tokens.topRows(2), weight.head(2), ws, first, true);
  model.forward(b, ws);
  model.backward_log_prob(tokens.bottomRows(2), weight.tail(2), ws, second, true);
  first.add(second);
  EXPECT_TRUE(first.head.dB.isApprox(whole.head.dB, 1e-4f));
  EXPECT_TRUE(first.conv[0].dW.isApprox(whole.conv[0].dW, 1e-4f));
  EXPECT_TRUE(first.embedding.isApprox(whole.embedding, 1e-4f));
}

TEST(CompactVla, FitProprioStandardises) {
  CompactVla model(small_config());
  std::vector<std::vector<float>> rows;
  for (int i = 0; i < 100; ++i) rows.push_back({float(i), 2.0f, 0, 0, 0, 0, 0, float(i % 2)});
  model.fit_proprio(rows);
  EXPECT_NEAR(model.proprio_mean[0], 49.5f, 1e-4f);
  EXPECT_NEAR(model.proprio_std[0], std::sqrt((100.0f * 100.0f - 1.0f) / 12.0f), 1e-3f);
  EXPECT_FLOAT_EQ(model.proprio_std[1], 1e-4f);  // constant: floored
  EXPECT_NEAR(model.proprio_std[7], 0.5f, 1e-6f);
  EXPECT_THROW(model.fit_proprio({{1.0f, 2.0f}}), std::invalid_argument);
}

// The model's downscale is OpenCV's INTER_AREA (what `ttvla collect` stores) mapped to [-1, 1]:
// the integer-factor path (the camera's 640x480 and stored 128x96 frames) and the general one.
TEST(CompactVla, DownscaleMatchesOpenCvInterArea) {
  Rng rng(35);
  CompactVla model;  // 128x96 input
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{640, 480}, {128, 96}, {300, 200}}) {
    std::vector<uint8_t> rgb(static_cast<size_t>(w) * h * 3);
    for (auto& v : rgb) v = static_cast<uint8_t>(rng.below(256));
    const std::array<float, 8> proprio{};
    const std::vector<int32_t> tokens = {1};
    VlaWorkspace ws;
    model.forward({{rgb.data(), w, h, proprio.data(), &tokens}}, ws);
    cv::Mat resized;
    cv::resize(cv::Mat(h, w, CV_8UC3, rgb.data()), resized, cv::Size(128, 96), 0, 0, cv::INTER_AREA);
    // OpenCV rounds its area average to uint8; compare in those units.
    float worst = 0;
    for (int i = 0; i < 128 * 96 * 3; ++i)
      worst = std::max(worst, std::abs((ws.image.data()[i] + 1.0f) * 127.5f - resized.data[i]));
    EXPECT_LE(worst, 0.5f + 1e-3f) << w << "x" << h;
  }
}

TEST(CompactVla, CheckInputNamesTheProblem) {
  Rng rng(34);
  CompactVla model(small_config());
  Batch batch = make_batch(model, 1, 32, 24, rng);
  VlaInput in = batch.inputs[0];
  EXPECT_EQ(model.check_input(in), "");
  EXPECT_EQ(model.check_input(in, 32, 24), "");
  EXPECT_EQ(model.check_input(in, 640, 480), "frame is 32x24, expected 640x480");
  VlaInput small = in;
  small.width = 8;
  EXPECT_NE(model.check_input(small).find("smaller than"), std::string::npos);
  std::array<float, 8> bad = batch.proprio[0];
  bad[3] = std::nanf("");
  VlaInput nan = in;
  nan.proprio = bad.data();
  EXPECT_EQ(model.check_input(nan), "proprioception[3] is not finite");
  std::vector<int32_t> out_of_range = {1, 500};
  VlaInput tokens = in;
  tokens.instruction = &out_of_range;
  EXPECT_EQ(model.check_input(tokens), "instruction token 500 out of range");
  VlaInput none = in;
  none.rgb = nullptr;
  EXPECT_EQ(model.check_input(none), "no image");
}

// The learner's case at full size: default architecture, default targets (r = 32, alpha = 16),
// K = 8 transitions from 640x480 frames, signed weights; one directional check per LoRA tensor.
TEST(CompactVla, LogProbGradientAtFullSizeDefaults) {
  Rng rng(35);
  CompactVla model;
  model.init_base(rng);
  for (auto& f : model.film) fill_normal(f.linear.W, rng, 0.05);
  model.attach_lora(LoraTargets{}, rng);
  for (const std::string& name : model.lora_layers()) fill_normal(model.layer(name)->B, rng, 0.02);
  Batch batch = make_batch(model, 8, 640, 480, rng);
  const TokenMatrix tokens = random_tokens(8, rng);
  Vector weight(8);
  for (int i = 0; i < 8; ++i) weight[i] = static_cast<float>(rng.normal());
  VlaWorkspace ws;
  model.forward(batch.inputs, ws);
  const Matrix features = ws.fused;
  auto loss = [&] {
    model.forward_features(features, ws);  // exact: the adapter is above the features
    return test::weighted_log_prob(ws.log_probs, tokens, weight);
  };
  loss();
  CompactVlaGrad grad;
  model.init_grad(grad);
  model.backward_log_prob(tokens, weight, ws, grad, false);
  for (const ParamRef& p : model.lora_params(grad)) {
    // Direction: the gradient's own plus a random one (unit each), so the derivative along it is
    // large (~|g| / sqrt 2) and still tests the components orthogonal to g.
    std::vector<float> dir(p.size);
    double g_norm = 0.0, r_norm = 0.0;
    std::vector<double> r(p.size);
    for (size_t j = 0; j < p.size; ++j) {
      r[j] = rng.normal();
      r_norm += r[j] * r[j];
      g_norm += double(p.grad[j]) * p.grad[j];
    }
    g_norm = std::sqrt(g_norm);
    r_norm = std::sqrt(r_norm);
    ASSERT_GT(g_norm, 0.0) << p.name;
    for (size_t j = 0; j < p.size; ++j) dir[j] = static_cast<float>(p.grad[j] / g_norm + r[j] / r_norm);
    const double analytic = test::expect_directional_derivative(p.name, p.value, p.grad, dir, loss, 2e-3, 5e-3);
    EXPECT_GT(std::abs(analytic), 0.5 * g_norm) << p.name;
  }
}

TEST(CompactVla, BatchedForwardEqualsPerSample) {
  Rng rng(36);
  CompactVla model = make_model(rng);
  Batch batch = make_batch(model, 3, 40, 30, rng);
  VlaWorkspace all, one;
  model.forward(batch.inputs, all);
  for (int i = 0; i < 3; ++i) {
    model.forward({batch.inputs[i]}, one);
    EXPECT_LT((all.logits.row(i) - one.logits.row(0)).cwiseAbs().maxCoeff(), 1e-5f) << "sample " << i;
  }
  EXPECT_GT((all.logits.row(0) - all.logits.row(1)).cwiseAbs().maxCoeff(), 1e-4f);  // samples differ
}

TEST(CompactVla, ZeroBEqualsBase) {
  Rng rng(24);
  CompactVla model(small_config());
  model.init_base(rng);
  Batch batch = make_batch(model, 2, 40, 30, rng);
  VlaWorkspace ws;
  model.forward(batch.inputs, ws);
  const Matrix base = ws.logits;
  model.attach_lora({CompactVla::layer_names(), LoraConfig{}}, rng);
  model.forward(batch.inputs, ws);
  EXPECT_EQ(ws.logits, base);
}

TEST(CompactVla, MergedEqualsUnmergedAndResetReturnsToBase) {
  Rng rng(25);
  CompactVla model = make_model(rng);
  Batch batch = make_batch(model, 2, 32, 24, rng);
  VlaWorkspace ws;
  CompactVla base = model;
  for (const std::string& name : CompactVla::layer_names()) base.layer(name)->B.setZero();
  base.forward(batch.inputs, ws);
  const Matrix base_logits = ws.logits;
  model.forward(batch.inputs, ws);
  const Matrix adapted = ws.logits;
  EXPECT_GT((adapted - base_logits).cwiseAbs().maxCoeff(), 1e-3f);
  CompactVla merged = model;
  merged.merge_lora();
  EXPECT_FALSE(merged.has_lora());
  merged.forward(batch.inputs, ws);
  EXPECT_LT((ws.logits - adapted).cwiseAbs().maxCoeff(), 1e-4f * (1.0f + adapted.cwiseAbs().maxCoeff()));
  model.reset_lora(rng);
  model.forward(batch.inputs, ws);
  EXPECT_EQ(ws.logits, base_logits);
}

TEST(CompactVla, SaveLoadRoundTripWithMetadata) {
  Rng rng(26);
  CompactVla model = make_model(rng, {});
  model.tokenizer.add_known_words("put the red cube on the plate");
  ActionTokenizer::Action low, high;
  low.fill(-0.04f);
  high.fill(0.05f);
  model.actions = ActionTokenizer(low, high);
  model.proprio_mean.setConstant(0.3f);
  model.proprio_std.setConstant(2.0f);
  const std::string path = (std::filesystem::path(TTVLA_BINARY_DIR) / "test_model_roundtrip.safetensors").string();
  model.save(path);
  const CompactVla back = CompactVla::load(path);
  EXPECT_EQ(back.base_model_id(), model.base_model_id());
  EXPECT_EQ(back.base_model_id().rfind("fnv1a64:", 0), 0u);
  EXPECT_EQ(back.config().to_json(), model.config().to_json());
  EXPECT_EQ(back.actions.high(), model.actions.high());
  EXPECT_EQ(back.tokenizer.known_words(), model.tokenizer.known_words());
  Batch batch = make_batch(model, 2, 16, 12, rng);
  VlaWorkspace a, b;
  model.forward(batch.inputs, a);
  back.forward(batch.inputs, b);
  EXPECT_EQ(a.logits, b.logits);

  const Safetensors st = load_safetensors(path);
  for (const char* key : {"architecture", "action_normalization", "vocabulary", "base_model_id"})
    EXPECT_TRUE(st.metadata.count(key)) << key;
  Safetensors tampered = st;
  tampered.tensors["fc1.bias"].data[0] += 1.0f;
  EXPECT_THROW(CompactVla::from_safetensors(tampered, "tampered"), std::invalid_argument);  // hash mismatch
  Safetensors missing = st;
  missing.tensors.erase("head.weight");
  EXPECT_THROW(CompactVla::from_safetensors(missing, "missing"), std::invalid_argument);
  Safetensors reshaped = st;
  reshaped.tensors["fc2.bias"].shape = {4, 4};
  try {
    CompactVla::from_safetensors(reshaped, "reshaped.safetensors");
    ADD_FAILURE() << "accepted a reshaped tensor";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("reshaped.safetensors: tensor 'fc2.bias' has shape [4,4]"), std::string::npos)
        << e.what();
  }
  std::filesystem::remove(path);
}

TEST(CompactVla, AdapterExportImportAndValidation) {
  Rng rng(27);
  CompactVla model = make_model(rng, {"fc1", "head", "film2"});
  const Safetensors adapter = model.export_adapter();
  EXPECT_EQ(adapter.tensors.size(), 6u);
  EXPECT_EQ(adapter.metadata.at("base_model_id"), model.base_model_id());

  CompactVla other = make_model(rng, {});
  // Same base weights, no adapter yet: copy the base in.
  other = CompactVla::from_safetensors(model.to_safetensors(), "base");
  other.import_adapter(from_safetensors_bytes(to_safetensors_bytes(adapter)), "delta");
  EXPECT_EQ(other.lora_layers(), (std::vector<std::string>{"film2", "fc1", "head"}));
  Batch batch = make_batch(model, 1, 16, 12, rng);
  VlaWorkspace a, b;
  model.forward(batch.inputs, a);
  other.forward(batch.inputs, b);
  EXPECT_EQ(a.logits, b.logits);

  // Re-import with the same shapes keeps the buffers in place (optimiser ParamRefs stay valid).
  const float* head_a = other.head.A.data();
  other.import_adapter(adapter, "delta");
  EXPECT_EQ(other.head.A.data(), head_a);

  auto expect_rejected = [&](Safetensors bad, const std::string& fragment) {
    const Matrix before = other.head.B;
    try {
      other.import_adapter(bad, "bad_delta");
      ADD_FAILURE() << "accepted; expected " << fragment;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
    EXPECT_EQ(other.head.B, before);  // unchanged on error
  };
  Safetensors wrong_base = adapter;
  wrong_base.metadata["base_model_id"] = "fnv1a64:0000000000000000";
  expect_rejected(wrong_base, "adapter is for base model");
  Safetensors nan = adapter;
  nan.tensors["head.lora_B"].data[5] = std::nanf("");
  expect_rejected(nan, "'head.lora_B' has a non-finite value");
  Safetensors shape = adapter;
  shape.tensors["fc1.lora_A"].shape = {4, static_cast<int64_t>(shape.tensors["fc1.lora_A"].data.size() / 4)};
  expect_rejected(shape, "'fc1.lora_A' has shape");
  Safetensors extra = adapter;
  extra.tensors["conv1.lora_A"] = extra.tensors["fc1.lora_A"];
  expect_rejected(extra, "not listed");
}

TEST(CompactVla, ForwardDoesNotAllocateInSteadyState) {
  Rng rng(28);
  CompactVla model(CompactVlaConfig{});  // the full-size default architecture
  model.init_base(rng);
  model.attach_lora(LoraTargets{}, rng);
  Batch batch = make_batch(model, 1, 640, 480, rng);
  VlaWorkspace ws;
  model.forward(batch.inputs, ws);
  model.forward(batch.inputs, ws);
  // The counter counts (a broken one would pass below vacuously).
  g_mallocs = 0;
  g_count_mallocs = true;
  void* (*volatile allocate)(size_t) = std::malloc;
  std::free(allocate(64));
  g_count_mallocs = false;
  ASSERT_GE(g_mallocs.load(), 1);
  g_mallocs = 0;
  g_count_mallocs = true;
  model.forward(batch.inputs, ws);
  g_count_mallocs = false;
  EXPECT_EQ(g_mallocs.load(), 0);
  EXPECT_EQ(ws.logits.rows(), 1);
  EXPECT_EQ(ws.logits.cols(), 7 * 256);
}

}  // namespace
}  // namespace ttvla::policy
