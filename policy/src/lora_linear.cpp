// LoraLinear: forward and exact backward of y = x W^T + b + scale (x A^T) B^T.
#include "ttvla/policy/lora_linear.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace ttvla::policy {

void LoraLinearGrad::set_zero() {
  dW.setZero();
  dA.setZero();
  dB.setZero();
  db.setZero();
}

void LoraLinearGrad::add(const LoraLinearGrad& o) {
  assert(dW.size() == o.dW.size() && dA.size() == o.dA.size() && dB.size() == o.dB.size() && db.size() == o.db.size());
  dW += o.dW;
  db += o.db;
  dA += o.dA;
  dB += o.dB;
}

LoraLinear::LoraLinear(std::string name, int in_features, int out_features)
    : W(Matrix::Zero(out_features, in_features)), b(Vector::Zero(out_features)), name_(std::move(name)) {
  assert(in_features > 0 && out_features > 0);
}

void LoraLinear::init_base(Rng& rng) {
  const double bound = 1.0 / std::sqrt(static_cast<double>(in_features()));
  for (Eigen::Index i = 0; i < W.size(); ++i) W.data()[i] = static_cast<float>(rng.uniform(-bound, bound));
  for (Eigen::Index i = 0; i < b.size(); ++i) b[i] = static_cast<float>(rng.uniform(-bound, bound));
}

void LoraLinear::attach_lora(const LoraConfig& config, Rng& rng) {
  assert(config.rank > 0);
  lora = config;
  A.resize(config.rank, in_features());
  B.resize(out_features(), config.rank);
  reset_lora(rng);
}

void LoraLinear::reset_lora(Rng& rng) {
  assert(has_lora());
  const double stddev = 1.0 / std::sqrt(static_cast<double>(in_features()));
  for (Eigen::Index i = 0; i < A.size(); ++i) A.data()[i] = static_cast<float>(rng.normal(0.0, stddev));
  B.setZero();
}

void LoraLinear::merge_lora() {
  if (!has_lora()) return;
  W.noalias() += lora.scale() * (B * A);
  A.resize(0, 0);
  B.resize(0, 0);
}

// Rows per GEMM call in forward. Eigen packs a kc x mc block of the left operand (kc <= 288 for
// float with AVX); with mc <= 64 rows that block stays under EIGEN_STACK_ALLOCATION_LIMIT
// (128 KiB) and lives on the stack, so a forward pass does no heap allocation. Re-packing W per
// chunk costs ~1/64 of the multiply.
constexpr Eigen::Index kForwardRowChunk = 64;

void LoraLinear::forward(const Matrix& x, Matrix& y, Matrix& xa) const {
  assert(x.cols() == in_features());
  const Eigen::Index rows = x.rows();
  y.resize(rows, out_features());
  if (has_lora()) {
    xa.resize(rows, A.rows());
  } else {
    xa.resize(rows, 0);
  }
  for (Eigen::Index r = 0; r < rows; r += kForwardRowChunk) {
    const Eigen::Index n = std::min(kForwardRowChunk, rows - r);
    auto yb = y.middleRows(r, n);
    yb.noalias() = x.middleRows(r, n) * W.transpose();
    if (has_lora()) {
      auto xab = xa.middleRows(r, n);
      xab.noalias() = x.middleRows(r, n) * A.transpose();
      if (n == 1) {
        // A compile-time row vector: at runtime-detected batch 1, Eigen would evaluate the scaled
        // left operand (s * xa) into a heap temporary.
        yb.row(0).noalias() += lora.scale() * (xab.row(0) * B.transpose());
      } else {
        yb.noalias() += lora.scale() * (xab * B.transpose());
      }
    }
  }
  y.rowwise() += b.transpose();
}

namespace {
void ensure_sized(Matrix& m, Eigen::Index rows, Eigen::Index cols) {
  if (m.rows() != rows || m.cols() != cols) m = Matrix::Zero(rows, cols);
}
}  // namespace

void LoraLinear::backward(const Matrix& x, const Matrix& xa, const Matrix& dy, LoraLinearGrad& grad, Matrix* dx,
                          bool train_base) const {
  assert(x.cols() == in_features() && dy.cols() == out_features() && dy.rows() == x.rows());
  if (train_base) {
    ensure_sized(grad.dW, W.rows(), W.cols());
    if (grad.db.size() != b.size()) grad.db = Vector::Zero(b.size());
    grad.dW.noalias() += dy.transpose() * x;
    grad.db += dy.colwise().sum().transpose();
  }
  if (dx) {
    dx->resize(x.rows(), in_features());
    dx->noalias() = dy * W;
  }
  if (has_lora()) {
    assert(xa.rows() == x.rows() && xa.cols() == A.rows());
    const float s = lora.scale();
    ensure_sized(grad.dA, A.rows(), A.cols());
    ensure_sized(grad.dB, B.rows(), B.cols());
    grad.dB.noalias() += s * (dy.transpose() * xa);
    const Matrix dxa = s * (dy * B);  // dL/d(x A^T), batch x rank
    grad.dA.noalias() += dxa.transpose() * x;
    if (dx) dx->noalias() += dxa * A;
  }
}

void LoraLinear::init_grad(LoraLinearGrad& grad) const {
  grad.dW = Matrix::Zero(W.rows(), W.cols());
  grad.db = Vector::Zero(b.size());
  grad.dA = Matrix::Zero(A.rows(), A.cols());
  grad.dB = Matrix::Zero(B.rows(), B.cols());
}

void LoraLinear::append_lora_params(LoraLinearGrad& grad, std::vector<ParamRef>& out) {
  if (!has_lora()) return;
  assert(grad.dA.size() == A.size() && grad.dB.size() == B.size());
  out.push_back({name_ + ".lora_A", A.data(), grad.dA.data(), static_cast<size_t>(A.size())});
  out.push_back({name_ + ".lora_B", B.data(), grad.dB.data(), static_cast<size_t>(B.size())});
}

void LoraLinear::append_base_params(LoraLinearGrad& grad, std::vector<ParamRef>& out) {
  assert(grad.dW.size() == W.size() && grad.db.size() == b.size());
  out.push_back({name_ + ".weight", W.data(), grad.dW.data(), static_cast<size_t>(W.size())});
  out.push_back({name_ + ".bias", b.data(), grad.db.data(), static_cast<size_t>(b.size())});
}

}  // namespace ttvla::policy
