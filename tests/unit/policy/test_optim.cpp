// AdamW against the torch.optim.AdamW formulas evaluated by hand, and clip_grad_norm.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "ttvla/policy/optim.h"
#include "ttvla/policy/safetensors.h"

namespace ttvla::policy {
namespace {

TEST(AdamW, MatchesHandComputedSteps) {
  std::vector<float> p = {0.5f, -1.0f, 2.0f};
  std::vector<float> g(3);
  AdamWConfig cfg;
  cfg.lr = 0.1f;
  cfg.weight_decay = 0.01f;
  AdamW opt(cfg, {{"p", p.data(), g.data(), 3}});

  // Reference in double, straight from the torch algorithm (decoupled decay first).
  std::vector<double> rp = {0.5, -1.0, 2.0}, rm(3, 0.0), rv(3, 0.0);
  const std::vector<std::vector<double>> grads = {{0.2, -0.4, 1.0}, {-0.1, 0.3, 0.5}};
  for (int t = 1; t <= 2; ++t) {
    for (int j = 0; j < 3; ++j) g[j] = static_cast<float>(grads[t - 1][j]);
    opt.step();
    for (int j = 0; j < 3; ++j) {
      const double gj = grads[t - 1][j];
      rp[j] *= 1.0 - 0.1 * 0.01;
      rm[j] = 0.9 * rm[j] + 0.1 * gj;
      rv[j] = 0.999 * rv[j] + 0.001 * gj * gj;
      const double m_hat = rm[j] / (1.0 - std::pow(0.9, t));
      const double v_hat = rv[j] / (1.0 - std::pow(0.999, t));
      rp[j] -= 0.1 * m_hat / (std::sqrt(v_hat) + 1e-8);
    }
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(p[j], rp[j], 2e-6) << "step " << t << " param " << j;
    if (t == 1) {  // the first step moves each parameter by lr against its gradient's sign, after decay
      EXPECT_NEAR(p[0], 0.5f * 0.999f - 0.1f, 1e-6f);
      EXPECT_NEAR(p[1], -1.0f * 0.999f + 0.1f, 1e-6f);
      EXPECT_NEAR(p[2], 2.0f * 0.999f - 0.1f, 1e-6f);
    }
  }
  EXPECT_EQ(opt.steps_taken(), 2);
  // reset(): the next step is a first step again.
  opt.reset();
  EXPECT_EQ(opt.steps_taken(), 0);
  const float before = p[0];
  g[0] = 3.0f;
  opt.step();
  EXPECT_NEAR(p[0], before * (1.0f - 0.001f) - 0.1f, 1e-6);
}

TEST(AdamW, ZeroGradientOnlyDecays) {
  std::vector<float> p = {1.0f, -2.0f}, g = {0.0f, 0.0f};
  AdamWConfig cfg;
  cfg.lr = 0.01f;
  cfg.weight_decay = 0.5f;
  AdamW opt(cfg, {{"p", p.data(), g.data(), 2}});
  opt.step();
  EXPECT_FLOAT_EQ(p[0], 0.995f);
  EXPECT_FLOAT_EQ(p[1], -1.99f);
}

TEST(AdamW, StateRoundTripResumesExactly) {
  std::vector<float> p = {0.5f, -1.0f}, g = {0.3f, -0.2f};
  AdamWConfig cfg;
  cfg.lr = 0.05f;
  cfg.weight_decay = 0.1f;
  AdamW a(cfg, {{"w", p.data(), g.data(), 2}});
  a.step();
  a.step();
  std::vector<float> q = p;
  AdamW b(cfg, {{"w", q.data(), g.data(), 2}});
  b.load_state(from_safetensors_bytes(to_safetensors_bytes(a.state())), "ckpt");
  EXPECT_EQ(b.steps_taken(), 2);
  a.step();
  b.step();
  EXPECT_EQ(p, q);
  AdamW c(cfg, {{"other", q.data(), g.data(), 2}});
  EXPECT_THROW(c.load_state(a.state(), "ckpt"), std::invalid_argument);
}

TEST(ClipGradNorm, ScalesOnlyAboveMax) {
  std::vector<float> a = {3.0f, 0.0f}, b = {4.0f};  // global norm 5 over two tensors
  std::vector<float> va(2), vb(1);
  std::vector<ParamRef> refs = {{"a", va.data(), a.data(), 2}, {"b", vb.data(), b.data(), 1}};

  EXPECT_FLOAT_EQ(clip_grad_norm(refs, 10.0f), 5.0f);  // below max: untouched
  EXPECT_EQ(a[0], 3.0f);
  EXPECT_EQ(b[0], 4.0f);

  EXPECT_FLOAT_EQ(clip_grad_norm(refs, 1.0f), 5.0f);  // above: scaled by max / (norm + 1e-6)
  const float coef = 1.0f / (5.0f + 1e-6f);
  EXPECT_FLOAT_EQ(a[0], 3.0f * coef);
  EXPECT_FLOAT_EQ(b[0], 4.0f * coef);
  const float after = std::sqrt(a[0] * a[0] + b[0] * b[0]);
  EXPECT_NEAR(after, 1.0f, 1e-6f);
  EXPECT_LE(after, 1.0f);
}

}  // namespace
}  // namespace ttvla::policy
