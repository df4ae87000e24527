// Layers: every gradient against central finite differences, Conv2d against a direct
// convolution, and the action log-probability against its definition.
#include <gtest/gtest.h>

#include <cmath>

#include "fd_check.h"
#include "ttvla/policy/layers.h"

namespace ttvla::policy {
namespace {

using test::expect_gradient_matches;
using test::fill_normal;

// Direct convolution (NHWC, weight columns ordered ky, kx, c) as the reference.
Matrix direct_conv(const Matrix& x, const ImageShape& in, const Conv2d& conv) {
  const Conv2dConfig& c = conv.config();
  const ImageShape out = conv.output_shape(in);
  Matrix y = Matrix::Zero(out.rows(), out.c);
  for (int n = 0; n < in.n; ++n)
    for (int oy = 0; oy < out.h; ++oy)
      for (int ox = 0; ox < out.w; ++ox)
        for (int o = 0; o < out.c; ++o) {
          double s = conv.linear.b[o];
          for (int ky = 0; ky < c.kernel; ++ky)
            for (int kx = 0; kx < c.kernel; ++kx) {
              const int iy = oy * c.stride - c.padding + ky, ix = ox * c.stride - c.padding + kx;
              if (iy < 0 || iy >= in.h || ix < 0 || ix >= in.w) continue;
              for (int ci = 0; ci < in.c; ++ci)
                s += conv.linear.W(o, (ky * c.kernel + kx) * in.c + ci) * x((n * in.h + iy) * in.w + ix, ci);
            }
          y((n * out.h + oy) * out.w + ox, o) = static_cast<float>(s);
        }
  return y;
}

TEST(Conv2d, MatchesDirectConvolution) {
  Rng rng(1);
  for (const Conv2dConfig cfg : {Conv2dConfig{3, 5, 3, 1, 1}, Conv2dConfig{2, 4, 5, 2, 2}, Conv2dConfig{4, 3, 1, 1, 0},
                                 Conv2dConfig{3, 2, 4, 3, 0}}) {
    Conv2d conv("conv", cfg);
    conv.init_base(rng);
    const ImageShape in{2, 9, 7, cfg.in_channels};
    Matrix x(in.rows(), in.c), y;
    fill_normal(x, rng);
    Conv2d::Workspace ws;
    conv.forward(x, in, y, ws);
    const ImageShape out = conv.output_shape(in);
    ASSERT_EQ(y.rows(), out.rows());
    EXPECT_LT((y - direct_conv(x, in, conv)).cwiseAbs().maxCoeff(), 1e-5f) << "kernel " << cfg.kernel;
  }
}

TEST(Conv2d, GradientMatchesFiniteDifference) {
  Rng rng(2);
  for (const Conv2dConfig cfg : {Conv2dConfig{3, 4, 3, 2, 1}, Conv2dConfig{2, 3, 1, 1, 0}}) {
    Conv2d conv("conv", cfg);
    conv.init_base(rng);
    conv.linear.attach_lora(LoraConfig{2, 4.0f}, rng);
    fill_normal(conv.linear.B, rng, 0.3);
    const ImageShape in{2, 7, 6, cfg.in_channels};
    Matrix x(in.rows(), in.c), y, dx;
    fill_normal(x, rng);
    const ImageShape out = conv.output_shape(in);
    test::QuadraticLoss loss;
    loss.r.resize(out.rows(), out.c);
    fill_normal(loss.r, rng, 0.2);
    Conv2d::Workspace ws;
    auto eval = [&] {
      conv.forward(x, in, y, ws);
      return loss.value(y);
    };
    eval();
    LoraLinearGrad grad;
    conv.backward(x, in, loss.grad(y), ws, grad, &dx, true);
    ASSERT_EQ(dx.rows(), in.rows());
    LoraLinear& l = conv.linear;
    expect_gradient_matches("conv W", l.W.data(), grad.dW.data(), l.W.size(), eval, rng);
    expect_gradient_matches("conv b", l.b.data(), grad.db.data(), l.b.size(), eval, rng);
    expect_gradient_matches("conv A", l.A.data(), grad.dA.data(), l.A.size(), eval, rng);
    expect_gradient_matches("conv B", l.B.data(), grad.dB.data(), l.B.size(), eval, rng);
    expect_gradient_matches("conv x", x.data(), dx.data(), x.size(), eval, rng, 60);
  }
}

TEST(Relu, GradientMatchesFiniteDifference) {
  Rng rng(3);
  Matrix x(6, 5), y, dx;
  fill_normal(x, rng);
  for (Eigen::Index i = 0; i < x.size(); ++i)  // keep away from the kink so differences are exact
    if (std::abs(x.data()[i]) < 0.05f) x.data()[i] = 0.1f;
  test::QuadraticLoss loss;
  loss.r.resize(6, 5);
  fill_normal(loss.r, rng);
  auto eval = [&] {
    relu_forward(x, y);
    return loss.value(y);
  };
  eval();
  relu_backward(y, loss.grad(y), dx);
  expect_gradient_matches("relu x", x.data(), dx.data(), x.size(), eval, rng, 30, 1e-3f);
  Matrix z = x;
  relu_inplace(z);
  EXPECT_EQ(z, y);
}

TEST(Film, GradientMatchesFiniteDifference) {
  Rng rng(4);
  const ImageShape shape{3, 4, 5, 6};
  Film film("film", 7, shape.c);
  film.linear.init_base(rng);
  film.linear.attach_lora(LoraConfig{3, 6.0f}, rng);
  fill_normal(film.linear.B, rng, 0.3);
  Matrix x(shape.rows(), shape.c), cond(shape.n, 7), y, dx, dcond;
  fill_normal(x, rng);
  fill_normal(cond, rng);
  test::QuadraticLoss loss;
  loss.r.resize(shape.rows(), shape.c);
  fill_normal(loss.r, rng, 0.3);
  Film::Workspace ws;
  auto eval = [&] {
    film.forward(x, shape, cond, y, ws);
    return loss.value(y);
  };
  eval();
  LoraLinearGrad grad;
  film.backward(x, shape, cond, loss.grad(y), ws, grad, &dx, &dcond, true);
  LoraLinear& l = film.linear;
  expect_gradient_matches("film W", l.W.data(), grad.dW.data(), l.W.size(), eval, rng);
  expect_gradient_matches("film b", l.b.data(), grad.db.data(), l.b.size(), eval, rng);
  expect_gradient_matches("film A", l.A.data(), grad.dA.data(), l.A.size(), eval, rng);
  expect_gradient_matches("film B", l.B.data(), grad.dB.data(), l.B.size(), eval, rng);
  expect_gradient_matches("film x", x.data(), dx.data(), x.size(), eval, rng);
  expect_gradient_matches("film cond", cond.data(), dcond.data(), cond.size(), eval, rng);
}

TEST(Film, ZeroLayerIsIdentity) {
  const ImageShape shape{1, 2, 2, 3};
  Film film("film", 4, 3);  // W = 0, b = 0
  Rng rng(5);
  Matrix x(shape.rows(), 3), cond(1, 4), y;
  fill_normal(x, rng);
  fill_normal(cond, rng);
  Film::Workspace ws;
  film.forward(x, shape, cond, y, ws);
  EXPECT_EQ(y, x);
}

TEST(SpatialSoftmax, KeypointOfAPeakIsItsCoordinate) {
  const ImageShape shape{1, 5, 9, 2};
  Matrix x = Matrix::Zero(shape.rows(), 2), kp, sm;
  x(2 * 9 + 8, 0) = 100.0f;  // channel 0: peak at (px 8, py 2) -> (1, 0)
  x(0, 1) = 100.0f;          // channel 1: peak at the top-left corner -> (-1, -1)
  SpatialSoftmax(1.0f).forward(x, shape, kp, sm);
  EXPECT_NEAR(kp(0, 0), 1.0f, 1e-4f);
  EXPECT_NEAR(kp(0, 1), 0.0f, 1e-4f);
  EXPECT_NEAR(kp(0, 2), -1.0f, 1e-4f);
  EXPECT_NEAR(kp(0, 3), -1.0f, 1e-4f);
  EXPECT_NEAR(sm.col(0).sum(), 1.0f, 1e-6f);
}

TEST(SpatialSoftmax, GradientMatchesFiniteDifference) {
  Rng rng(6);
  const ImageShape shape{2, 6, 5, 3};
  const SpatialSoftmax ss(0.7f);
  Matrix x(shape.rows(), shape.c), kp, sm, dx;
  fill_normal(x, rng);
  test::QuadraticLoss loss;
  loss.r.resize(shape.n, 2 * shape.c);
  fill_normal(loss.r, rng);
  auto eval = [&] {
    ss.forward(x, shape, kp, sm);
    return loss.value(kp);
  };
  eval();
  ss.backward(shape, sm, kp, loss.grad(kp), dx);
  expect_gradient_matches("spatial softmax x", x.data(), dx.data(), x.size(), eval, rng, 60, 1e-2f, 1e-2, 1e-4);
}

TEST(ActionHeads, LogProbIsSumOfGroupLogSoftmax) {
  Rng rng(7);
  const int groups = 7, bins = 256;
  Matrix logits(3, groups * bins), lp;
  fill_normal(logits, rng, 2.0);
  TokenMatrix tokens(3, groups);
  for (Eigen::Index i = 0; i < tokens.size(); ++i) tokens.data()[i] = static_cast<int32_t>(rng.below(bins));
  grouped_log_softmax(logits, groups, lp);
  Vector logp;
  gather_log_prob(lp, tokens, logp);
  for (int i = 0; i < 3; ++i) {
    double ref = 0.0;
    for (int d = 0; d < groups; ++d) {
      double sum = 0.0;
      for (int k = 0; k < bins; ++k) sum += std::exp(static_cast<double>(logits(i, d * bins + k)));
      ref += logits(i, d * bins + tokens(i, d)) - std::log(sum);
      EXPECT_NEAR(lp.row(i).segment(d * bins, bins).array().exp().sum(), 1.0f, 1e-5f);
    }
    EXPECT_NEAR(logp[i], ref, 1e-4);
  }
  Vector entropy;
  grouped_entropy(lp, groups, entropy);
  Matrix uniform = Matrix::Zero(1, groups * bins), ulp;
  grouped_log_softmax(uniform, groups, ulp);
  grouped_entropy(ulp, groups, entropy);
  EXPECT_NEAR(entropy[0], groups * std::log(256.0), 1e-3);
}

TEST(ActionHeads, WeightedLogProbGradientMatchesFiniteDifference) {
  Rng rng(8);
  const int groups = 7, bins = 256;
  Matrix logits(4, groups * bins), lp, dlogits;
  fill_normal(logits, rng, 3.0);
  TokenMatrix tokens(4, groups);
  for (Eigen::Index i = 0; i < tokens.size(); ++i) tokens.data()[i] = static_cast<int32_t>(rng.below(bins));
  Vector weight(4);
  weight << 1.5f, -0.5f, 0.0f, 2.0f;  // PPO-style per-sample weights, signs included
  auto eval = [&] {
    grouped_log_softmax(logits, groups, lp);
    return test::weighted_log_prob(lp, tokens, weight);
  };
  eval();
  log_prob_backward(lp, tokens, weight, dlogits);
  // The sampled logits (tokens) carry most of the gradient: check all of them, then random others.
  for (int i = 0; i < 4; ++i)
    for (int d = 0; d < groups; ++d) {
      const int j = d * bins + tokens(i, d);
      expect_gradient_matches("logit at token", &logits(i, j), &dlogits(i, j), 1, eval, rng, 1, 5e-2f, 1e-2, 1e-4);
    }
  expect_gradient_matches("logits", logits.data(), dlogits.data(), logits.size(), eval, rng, 60, 5e-2f, 1e-2, 1e-4);
  // Within each group the gradient sums to zero (softmax invariance to a shift).
  for (int i = 0; i < 4; ++i)
    for (int d = 0; d < groups; ++d) EXPECT_NEAR(dlogits.row(i).segment(d * bins, bins).sum(), 0.0f, 1e-5f);
}

TEST(ActionHeads, EntropyGradientMatchesFiniteDifference) {
  Rng rng(9);
  const int groups = 7, bins = 256;
  Matrix logits(2, groups * bins), lp, dlogits;
  fill_normal(logits, rng, 2.0);
  Vector weight(2);
  weight << 1.0f, -0.5f;
  Vector entropy;
  auto eval = [&] {
    grouped_log_softmax(logits, groups, lp);
    double s = 0.0;  // in double: the entropy of 7 groups is ~30
    for (int i = 0; i < 2; ++i)
      for (Eigen::Index k = 0; k < lp.cols(); ++k) s -= weight[i] * std::exp(double(lp(i, k))) * double(lp(i, k));
    return s;
  };
  eval();
  entropy_backward(lp, groups, weight, dlogits);
  expect_gradient_matches("entropy logits", logits.data(), dlogits.data(), logits.size(), eval, rng, 60, 5e-2f, 2e-2, 2e-4);
  grouped_entropy(lp, groups, entropy);
  EXPECT_NEAR(eval(), weight.dot(entropy), 1e-3);
}

TEST(ActionHeads, SamplingFollowsTheTemperedDistribution) {
  // Two groups of 4 bins: probabilities softmax(z / T) at T = 1, sharper at T = 0.5.
  Matrix logits(1, 8);
  logits << std::log(0.1f), std::log(0.2f), std::log(0.3f), std::log(0.4f), 0.0f, 0.0f, 5.0f, 0.0f;
  Rng rng(10);
  TokenMatrix tokens;
  Vector logp;
  std::vector<int> counts(4, 0);
  const int draws = 20000;
  for (int n = 0; n < draws; ++n) {
    sample_tokens(logits, 2, 1.0f, false, rng, tokens, &logp);
    ++counts[tokens(0, 0)];
    const double expected = std::log(0.1 + 0.1 * tokens(0, 0)) +
                            (tokens(0, 1) == 2 ? 5.0 : 0.0) - std::log(3.0 + std::exp(5.0));
    ASSERT_NEAR(logp[0], expected, 1e-5);
  }
  for (int k = 0; k < 4; ++k) EXPECT_NEAR(counts[k] / double(draws), 0.1 + 0.1 * k, 0.012) << "bin " << k;
  // Seeded: the same seed gives the same tokens.
  Rng a(3), b(3);
  TokenMatrix ta, tb;
  for (int n = 0; n < 10; ++n) {
    sample_tokens(logits, 2, 1.0f, false, a, ta, nullptr);
    sample_tokens(logits, 2, 1.0f, false, b, tb, nullptr);
    EXPECT_EQ(ta, tb);
  }
  // Greedy: the argmax, no draws.
  Rng g(4);
  const uint64_t before = Rng(4).next_u64();
  sample_tokens(logits, 2, 1.0f, true, g, tokens, &logp);
  EXPECT_EQ(tokens(0, 0), 3);
  EXPECT_EQ(tokens(0, 1), 2);
  EXPECT_EQ(g.next_u64(), before);
  // Lower temperature: the mode gets likelier (0.4^2 / (0.01 + 0.04 + 0.09 + 0.16) = 0.533).
  std::fill(counts.begin(), counts.end(), 0);
  for (int n = 0; n < draws; ++n) {
    sample_tokens(logits, 2, 0.5f, false, rng, tokens, nullptr);
    ++counts[tokens(0, 0)];
  }
  EXPECT_NEAR(counts[3] / double(draws), 0.16 / 0.30, 0.012);
}

}  // namespace
}  // namespace ttvla::policy
