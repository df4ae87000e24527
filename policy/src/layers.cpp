// Layers of the compact VLA: forward and exact backward (see layers.h for the conventions).
#include "ttvla/policy/layers.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace ttvla::policy {

namespace {
// Per-channel scratch rows on the stack (no heap allocation in forward).
constexpr int kMaxChannels = 512;
using ChannelRow = Eigen::Matrix<float, 1, Eigen::Dynamic, Eigen::RowMajor, 1, kMaxChannels>;
}  // namespace

// ---------------------------------------------------------------- Conv2d

Conv2d::Conv2d(std::string name, const Conv2dConfig& config)
    : linear(std::move(name), config.kernel * config.kernel * config.in_channels, config.out_channels),
      config_(config) {
  assert(config.in_channels > 0 && config.out_channels > 0 && config.kernel > 0 && config.stride > 0 &&
         config.padding >= 0);
}

ImageShape Conv2d::output_shape(const ImageShape& in) const {
  const int k = config_.kernel, s = config_.stride, p = config_.padding;
  return {in.n, (in.h + 2 * p - k) / s + 1, (in.w + 2 * p - k) / s + 1, config_.out_channels};
}

void Conv2d::im2col(const Matrix& x, const ImageShape& in, Matrix& col) const {
  const ImageShape out = output_shape(in);
  const int k = config_.kernel, s = config_.stride, p = config_.padding, c = in.c;
  col.resize(out.rows(), k * k * c);
  for (int n = 0; n < in.n; ++n)
    for (int oy = 0; oy < out.h; ++oy)
      for (int ox = 0; ox < out.w; ++ox) {
        float* row = col.row((n * out.h + oy) * out.w + ox).data();
        // The in-bounds taps of one kernel row are adjacent pixels: one contiguous copy.
        const int ix0 = ox * s - p;
        const int kx_begin = std::max(0, -ix0), kx_end = std::min(k, in.w - ix0);
        for (int ky = 0; ky < k; ++ky) {
          const int iy = oy * s - p + ky;
          float* dst = row + ky * k * c;
          if (iy < 0 || iy >= in.h || kx_begin >= kx_end) {
            std::fill(dst, dst + k * c, 0.0f);
            continue;
          }
          std::fill(dst, dst + kx_begin * c, 0.0f);
          const float* src = x.row((n * in.h + iy) * in.w + ix0 + kx_begin).data();
          std::copy(src, src + (kx_end - kx_begin) * c, dst + kx_begin * c);
          std::fill(dst + kx_end * c, dst + k * c, 0.0f);
        }
      }
}

void Conv2d::col2im(const Matrix& dcol, const ImageShape& in, Matrix& dx) const {
  const ImageShape out = output_shape(in);
  const int k = config_.kernel, s = config_.stride, p = config_.padding, c = in.c;
  dx.setZero(in.rows(), c);
  for (int n = 0; n < in.n; ++n)
    for (int oy = 0; oy < out.h; ++oy)
      for (int ox = 0; ox < out.w; ++ox) {
        const float* row = dcol.row((n * out.h + oy) * out.w + ox).data();
        for (int ky = 0; ky < k; ++ky) {
          const int iy = oy * s - p + ky;
          if (iy < 0 || iy >= in.h) continue;
          for (int kx = 0; kx < k; ++kx) {
            const int ix = ox * s - p + kx;
            if (ix < 0 || ix >= in.w) continue;
            const float* src = row + (ky * k + kx) * c;
            float* dst = dx.row((n * in.h + iy) * in.w + ix).data();
            for (int j = 0; j < c; ++j) dst[j] += src[j];
          }
        }
      }
}

void Conv2d::forward(const Matrix& x, const ImageShape& in, Matrix& y, Workspace& ws) const {
  assert(in.c == config_.in_channels && x.rows() == in.rows() && x.cols() == in.c);
  if (pointwise()) {
    linear.forward(x, y, ws.xa);  // a 1x1 convolution is a per-pixel linear layer
    return;
  }
  im2col(x, in, ws.col);
  linear.forward(ws.col, y, ws.xa);
}

void Conv2d::backward(const Matrix& x, const ImageShape& in, const Matrix& dy, Workspace& ws, LoraLinearGrad& grad,
                      Matrix* dx, bool train_base) const {
  if (pointwise()) {
    linear.backward(x, ws.xa, dy, grad, dx, train_base);
    return;
  }
  linear.backward(ws.col, ws.xa, dy, grad, dx ? &ws.dcol : nullptr, train_base);
  if (dx) col2im(ws.dcol, in, *dx);
}

// ---------------------------------------------------------------- ReLU

void relu_forward(const Matrix& x, Matrix& y) {
  y.resize(x.rows(), x.cols());
  y.array() = x.array().max(0.0f);
}

void relu_inplace(Matrix& x) { x.array() = x.array().max(0.0f); }

void relu_backward(const Matrix& y, const Matrix& dy, Matrix& dx) {
  assert(y.rows() == dy.rows() && y.cols() == dy.cols());
  dx.resize(dy.rows(), dy.cols());
  dx.array() = (y.array() > 0.0f).select(dy.array(), 0.0f);
}

// ---------------------------------------------------------------- FiLM

Film::Film(std::string name, int cond_features, int channels) : linear(std::move(name), cond_features, 2 * channels) {}

void Film::forward(const Matrix& x, const ImageShape& shape, const Matrix& cond, Matrix& y, Workspace& ws) const {
  const int c = channels(), hw = shape.pixels();
  assert(shape.c == c && x.rows() == shape.rows() && x.cols() == c && cond.rows() == shape.n);
  assert(c <= kMaxChannels);
  linear.forward(cond, ws.gb, ws.xa);
  y.resize(x.rows(), c);
  for (int n = 0; n < shape.n; ++n) {
    const ChannelRow gamma = ws.gb.row(n).head(c).array() + 1.0f;
    const ChannelRow beta = ws.gb.row(n).tail(c);
    auto yb = y.middleRows(n * hw, hw);
    yb.array() = x.middleRows(n * hw, hw).array().rowwise() * gamma.array();
    yb.rowwise() += beta;
  }
}

void Film::backward(const Matrix& x, const ImageShape& shape, const Matrix& cond, const Matrix& dy, Workspace& ws,
                    LoraLinearGrad& grad, Matrix* dx, Matrix* dcond, bool train_base) const {
  const int c = channels(), hw = shape.pixels();
  assert(dy.rows() == x.rows() && dy.cols() == c);
  ws.dgb.resize(shape.n, 2 * c);
  if (dx) dx->resize(x.rows(), c);
  for (int n = 0; n < shape.n; ++n) {
    const auto xb = x.middleRows(n * hw, hw);
    const auto dyb = dy.middleRows(n * hw, hw);
    ws.dgb.row(n).head(c) = (xb.array() * dyb.array()).colwise().sum();
    ws.dgb.row(n).tail(c) = dyb.colwise().sum();
    if (dx) {
      const ChannelRow gamma = ws.gb.row(n).head(c).array() + 1.0f;
      dx->middleRows(n * hw, hw).array() = dyb.array().rowwise() * gamma.array();
    }
  }
  linear.backward(cond, ws.xa, ws.dgb, grad, dcond, train_base);
}

// ---------------------------------------------------------------- embedding bag

void embedding_bag_forward(const Matrix& table, const std::vector<std::vector<int32_t>>& tokens, Matrix& out) {
  out.resize(static_cast<Eigen::Index>(tokens.size()), table.cols());
  for (size_t s = 0; s < tokens.size(); ++s) {
    assert(!tokens[s].empty());
    auto e = out.row(static_cast<Eigen::Index>(s));
    e.setZero();
    for (int32_t t : tokens[s]) {
      assert(t >= 0 && t < table.rows());
      e += table.row(t);
    }
    e *= 1.0f / static_cast<float>(tokens[s].size());
  }
}

void embedding_bag_backward(const std::vector<std::vector<int32_t>>& tokens, const Matrix& dout, Matrix& dtable) {
  assert(dout.rows() == static_cast<Eigen::Index>(tokens.size()) && dout.cols() == dtable.cols());
  for (size_t s = 0; s < tokens.size(); ++s) {
    const float inv = 1.0f / static_cast<float>(tokens[s].size());
    for (int32_t t : tokens[s]) dtable.row(t) += inv * dout.row(static_cast<Eigen::Index>(s));
  }
}

// ---------------------------------------------------------------- SpatialSoftmax

namespace {
float coordinate(int i, int size) { return size > 1 ? -1.0f + 2.0f * static_cast<float>(i) / static_cast<float>(size - 1) : 0.0f; }
}  // namespace

void SpatialSoftmax::forward(const Matrix& x, const ImageShape& shape, Matrix& keypoints, Matrix& softmax) const {
  const int c = shape.c, hw = shape.pixels();
  assert(x.rows() == shape.rows() && x.cols() == c && c <= kMaxChannels);
  softmax.resize(x.rows(), c);
  keypoints.resize(shape.n, 2 * c);
  const float inv_t = 1.0f / temperature_;
  for (int n = 0; n < shape.n; ++n) {
    auto p = softmax.middleRows(n * hw, hw);
    const ChannelRow max = x.middleRows(n * hw, hw).colwise().maxCoeff();
    p.array() = (x.middleRows(n * hw, hw).rowwise() - max).array() * inv_t;
    p.array() = p.array().exp();  // in place on a contiguous block: Eigen's vectorised exp
    const ChannelRow inv_sum = p.colwise().sum().cwiseInverse();
    p.array().rowwise() *= inv_sum.array();
    // Expected coordinates: accumulate per image row (y) and per pixel column (x).
    ChannelRow ex = ChannelRow::Zero(c), ey = ChannelRow::Zero(c);
    for (int py = 0; py < shape.h; ++py) {
      const float cy = coordinate(py, shape.h);
      for (int px = 0; px < shape.w; ++px) {
        const auto pr = p.row(py * shape.w + px);
        ex.noalias() += coordinate(px, shape.w) * pr;
        ey.noalias() += cy * pr;
      }
    }
    for (int j = 0; j < c; ++j) {
      keypoints(n, 2 * j) = ex[j];
      keypoints(n, 2 * j + 1) = ey[j];
    }
  }
}

void SpatialSoftmax::backward(const ImageShape& shape, const Matrix& softmax, const Matrix& keypoints,
                              const Matrix& dkeypoints, Matrix& dx) const {
  // d ex / d f_i = p_i (x_i - ex) / T, likewise for y.
  const int c = shape.c, hw = shape.pixels();
  dx.resize(softmax.rows(), c);
  const float inv_t = 1.0f / temperature_;
  assert(c <= kMaxChannels);
  ChannelRow ex(c), ey(c), gx(c), gy(c);
  for (int n = 0; n < shape.n; ++n) {
    for (int j = 0; j < c; ++j) {
      ex[j] = keypoints(n, 2 * j);
      ey[j] = keypoints(n, 2 * j + 1);
      gx[j] = dkeypoints(n, 2 * j) * inv_t;
      gy[j] = dkeypoints(n, 2 * j + 1) * inv_t;
    }
    for (int py = 0; py < shape.h; ++py) {
      const float cy = coordinate(py, shape.h);
      for (int px = 0; px < shape.w; ++px) {
        const int r = n * hw + py * shape.w + px;
        const float cx = coordinate(px, shape.w);
        dx.row(r).array() = softmax.row(r).array() *
                            (gx.array() * (cx - ex.array()) + gy.array() * (cy - ey.array()));
      }
    }
  }
}

// ---------------------------------------------------------------- action heads

void grouped_log_softmax(const Matrix& logits, int groups, Matrix& log_probs) {
  assert(groups > 0 && logits.cols() % groups == 0);
  const int bins = static_cast<int>(logits.cols()) / groups;
  log_probs.resize(logits.rows(), logits.cols());
  for (Eigen::Index i = 0; i < logits.rows(); ++i)
    for (int d = 0; d < groups; ++d) {
      const auto z = logits.row(i).segment(d * bins, bins);
      const float max = z.maxCoeff();
      const float lse = max + std::log((z.array() - max).exp().sum());
      log_probs.row(i).segment(d * bins, bins).array() = z.array() - lse;
    }
}

void gather_log_prob(const Matrix& log_probs, const TokenMatrix& tokens, Vector& logp) {
  const int groups = static_cast<int>(tokens.cols());
  assert(groups > 0 && tokens.rows() == log_probs.rows() && log_probs.cols() % groups == 0);
  const int bins = static_cast<int>(log_probs.cols()) / groups;
  logp.resize(log_probs.rows());
  for (Eigen::Index i = 0; i < log_probs.rows(); ++i) {
    double s = 0.0;
    for (int d = 0; d < groups; ++d) {
      const int t = tokens(i, d);
      assert(t >= 0 && t < bins);
      s += log_probs(i, d * bins + t);
    }
    logp[i] = static_cast<float>(s);
  }
}

void log_prob_backward(const Matrix& log_probs, const TokenMatrix& tokens, const Vector& weight, Matrix& dlogits) {
  const int groups = static_cast<int>(tokens.cols());
  assert(groups > 0 && tokens.rows() == log_probs.rows() && weight.size() == log_probs.rows());
  const int bins = static_cast<int>(log_probs.cols()) / groups;
  dlogits.resize(log_probs.rows(), log_probs.cols());
  for (Eigen::Index i = 0; i < log_probs.rows(); ++i) {
    dlogits.row(i).array() = -weight[i] * log_probs.row(i).array().exp();
    for (int d = 0; d < groups; ++d) dlogits(i, d * bins + tokens(i, d)) += weight[i];
  }
}

void grouped_entropy(const Matrix& log_probs, int groups, Vector& entropy) {
  assert(groups > 0 && log_probs.cols() % groups == 0);
  entropy.resize(log_probs.rows());
  for (Eigen::Index i = 0; i < log_probs.rows(); ++i)
    entropy[i] = -(log_probs.row(i).array().exp() * log_probs.row(i).array()).sum();
}

void entropy_backward(const Matrix& log_probs, int groups, const Vector& weight, Matrix& dlogits) {
  assert(groups > 0 && log_probs.cols() % groups == 0 && weight.size() == log_probs.rows());
  const int bins = static_cast<int>(log_probs.cols()) / groups;
  dlogits.resize(log_probs.rows(), log_probs.cols());
  for (Eigen::Index i = 0; i < log_probs.rows(); ++i)
    for (int d = 0; d < groups; ++d) {
      const auto lp = log_probs.row(i).segment(d * bins, bins).array();
      const float h = -(lp.exp() * lp).sum();
      dlogits.row(i).segment(d * bins, bins).array() = -weight[i] * lp.exp() * (lp + h);
    }
}

void sample_tokens(const Matrix& logits, int groups, float temperature, bool greedy, Rng& rng, TokenMatrix& tokens,
                   Vector* logp) {
  assert(groups > 0 && logits.cols() % groups == 0 && (greedy || temperature > 0.0f));
  const int bins = static_cast<int>(logits.cols()) / groups;
  const float inv_t = greedy ? 1.0f : 1.0f / temperature;
  tokens.resize(logits.rows(), groups);
  if (logp) logp->resize(logits.rows());
  for (Eigen::Index i = 0; i < logits.rows(); ++i) {
    double total_logp = 0.0;
    for (int d = 0; d < groups; ++d) {
      const float* z = logits.row(i).data() + d * bins;
      int argmax = 0;
      for (int k = 1; k < bins; ++k)
        if (z[k] > z[argmax]) argmax = k;
      const float max = z[argmax];
      double sum = 0.0;
      for (int k = 0; k < bins; ++k) sum += std::exp(static_cast<double>((z[k] - max) * inv_t));
      int chosen = argmax;
      if (!greedy) {
        const double target = rng.uniform() * sum;
        double cumulative = 0.0;
        chosen = bins - 1;  // guards the rounding of the last partial sum
        for (int k = 0; k < bins; ++k) {
          cumulative += std::exp(static_cast<double>((z[k] - max) * inv_t));
          if (target < cumulative) {
            chosen = k;
            break;
          }
        }
      }
      tokens(i, d) = chosen;
      total_logp += static_cast<double>((z[chosen] - max) * inv_t) - std::log(sum);
    }
    if (logp) (*logp)[i] = static_cast<float>(total_logp);
  }
}

}  // namespace ttvla::policy
