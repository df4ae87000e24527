// LoraLinear: exact gradients (finite differences), and the adapter's life cycle
// (B = 0 is the base model, merge keeps the function, reset returns to the base).
#include <gtest/gtest.h>

#include "fd_check.h"
#include "ttvla/policy/lora_linear.h"

namespace ttvla::policy {
namespace {

using test::expect_gradient_matches;
using test::fill_normal;

LoraLinear make_layer(Rng& rng, int in, int out, int rank) {
  LoraLinear layer("fc", in, out);
  layer.init_base(rng);
  layer.attach_lora(LoraConfig{rank, 16.0f}, rng);
  fill_normal(layer.B, rng, 0.3);  // a trained-looking adapter, so that dA is not trivially zero
  return layer;
}

TEST(LoraLinear, GradientMatchesFiniteDifference) {
  Rng rng(7);
  LoraLinear layer = make_layer(rng, 9, 6, 4);
  Matrix x(5, 9);
  fill_normal(x, rng);
  test::QuadraticLoss loss;
  loss.r.resize(5, 6);
  fill_normal(loss.r, rng);

  Matrix y, xa, dx;
  auto eval = [&] {
    layer.forward(x, y, xa);
    return loss.value(y);
  };
  eval();
  LoraLinearGrad grad;
  layer.backward(x, xa, loss.grad(y), grad, &dx, /*train_base=*/true);
  ASSERT_EQ(grad.dW.rows(), 6);
  ASSERT_EQ(grad.dA.rows(), 4);

  expect_gradient_matches("W", layer.W.data(), grad.dW.data(), layer.W.size(), eval, rng);
  expect_gradient_matches("b", layer.b.data(), grad.db.data(), layer.b.size(), eval, rng);
  expect_gradient_matches("A", layer.A.data(), grad.dA.data(), layer.A.size(), eval, rng);
  expect_gradient_matches("B", layer.B.data(), grad.dB.data(), layer.B.size(), eval, rng);
  expect_gradient_matches("x", x.data(), dx.data(), x.size(), eval, rng);
}

TEST(LoraLinear, BackwardAccumulatesAndSkipsBase) {
  Rng rng(8);
  LoraLinear layer = make_layer(rng, 5, 3, 2);
  Matrix x(2, 5), dy(2, 3), y, xa;
  fill_normal(x, rng);
  fill_normal(dy, rng);
  layer.forward(x, y, xa);
  LoraLinearGrad once, twice;
  layer.backward(x, xa, dy, once, nullptr, false);
  EXPECT_EQ(once.dW.size(), 0);  // frozen base: no gradient buffer touched
  layer.backward(x, xa, dy, twice, nullptr, false);
  layer.backward(x, xa, dy, twice, nullptr, false);
  EXPECT_TRUE(twice.dA.isApprox(2.0f * once.dA));
  EXPECT_TRUE(twice.dB.isApprox(2.0f * once.dB));
}

TEST(LoraLinear, ZeroBEqualsBase) {
  Rng rng(9);
  LoraLinear layer("fc", 16, 8);
  layer.init_base(rng);
  Matrix x(3, 16), base_y, y, xa;
  fill_normal(x, rng);
  layer.forward(x, base_y, xa);
  layer.attach_lora(LoraConfig{}, rng);
  EXPECT_EQ(layer.A.rows(), 32);
  EXPECT_FLOAT_EQ(layer.lora.scale(), 0.5f);
  EXPECT_TRUE(layer.B.isZero());
  layer.forward(x, y, xa);
  EXPECT_EQ((y - base_y).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(LoraLinear, MergedEqualsUnmerged) {
  Rng rng(10);
  LoraLinear layer = make_layer(rng, 12, 7, 3);
  Matrix x(4, 12), y, merged_y, xa;
  fill_normal(x, rng);
  layer.forward(x, y, xa);
  layer.merge_lora();
  EXPECT_FALSE(layer.has_lora());
  layer.forward(x, merged_y, xa);
  EXPECT_LT((y - merged_y).cwiseAbs().maxCoeff(), 1e-5f * (1.0f + y.cwiseAbs().maxCoeff()));
}

TEST(LoraLinear, ResetReturnsToBase) {
  Rng rng(11);
  LoraLinear layer("fc", 10, 4);
  layer.init_base(rng);
  Matrix x(2, 10), base_y, y, xa;
  fill_normal(x, rng);
  layer.forward(x, base_y, xa);
  layer.attach_lora(LoraConfig{4, 8.0f}, rng);
  fill_normal(layer.B, rng);
  layer.forward(x, y, xa);
  EXPECT_GT((y - base_y).cwiseAbs().maxCoeff(), 1e-3f);
  layer.reset_lora(rng);
  layer.forward(x, y, xa);
  EXPECT_EQ((y - base_y).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(LoraLinear, ParamRefsNameAndAddressTheAdapter) {
  Rng rng(12);
  LoraLinear layer = make_layer(rng, 4, 3, 2);
  LoraLinearGrad grad;
  layer.init_grad(grad);
  std::vector<ParamRef> refs;
  layer.append_lora_params(grad, refs);
  ASSERT_EQ(refs.size(), 2u);
  EXPECT_EQ(refs[0].name, "fc.lora_A");
  EXPECT_EQ(refs[0].value, layer.A.data());
  EXPECT_EQ(refs[0].size, 8u);
  EXPECT_EQ(refs[1].name, "fc.lora_B");
  EXPECT_EQ(refs[1].grad, grad.dB.data());
}

}  // namespace
}  // namespace ttvla::policy
