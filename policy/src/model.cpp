// CompactVla: forward, backward of the weighted log-likelihood, LoRA life cycle, safetensors.
#include "ttvla/policy/model.h"
#include "ttvla/policy/tensor_io.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace ttvla::policy {

namespace {

constexpr const char* kFormat = "ttvla.compact_vla.v1";

// Index of each layer in forward order; the backward pass descends to the lowest index needed.
enum LayerIndex { kConv1, kConv2, kFilm1, kConv3, kFilm2, kConv4, kFilm3, kFc1, kFc2, kHead, kLayerCount };

// Separable area-resize taps: output i averages input [i * in / out, (i + 1) * in / out),
// each input pixel weighted by its overlap; taps of output i are count[i] inputs from first[i],
// with weights at weight[offset[i]...].
void area_taps(int in, int out, std::vector<int>& first, std::vector<int>& offset, std::vector<int>& count,
               std::vector<float>& weight) {
  first.assign(out, 0);
  offset.assign(out, 0);
  count.assign(out, 0);
  weight.clear();
  const double scale = static_cast<double>(in) / out;
  for (int i = 0; i < out; ++i) {
    const double a = i * scale, b = (i + 1) * scale;
    const int j0 = static_cast<int>(std::floor(a));
    const int j1 = std::min(in, static_cast<int>(std::ceil(b)));
    first[i] = j0;
    offset[i] = static_cast<int>(weight.size());
    count[i] = j1 - j0;
    for (int j = j0; j < j1; ++j)
      weight.push_back(static_cast<float>((std::min(b, j + 1.0) - std::max(a, static_cast<double>(j))) / (b - a)));
  }
}

}  // namespace

// ---------------------------------------------------------------- config

std::string CompactVlaConfig::to_json() const {
  nlohmann::json j = {{"format", kFormat},
                      {"image_w", image_w},
                      {"image_h", image_h},
                      {"channels", channels},
                      {"embed_dim", embed_dim},
                      {"hidden", hidden},
                      {"proprio_dims", proprio_dims},
                      {"keypoint_temperature", keypoint_temperature},
                      {"tokenizer",
                       {{"buckets", tokenizer.buckets},
                        {"min_ngram", tokenizer.min_ngram},
                        {"max_ngram", tokenizer.max_ngram},
                        {"max_tokens", tokenizer.max_tokens},
                        {"seed", tokenizer.seed}}}};
  return j.dump();
}

CompactVlaConfig CompactVlaConfig::from_json(const std::string& json, const std::string& source) {
  try {
    const nlohmann::json j = nlohmann::json::parse(json);
    if (j.at("format").get<std::string>() != kFormat)
      throw std::invalid_argument("format '" + j.at("format").get<std::string>() + "', expected " + kFormat);
    CompactVlaConfig c;
    c.image_w = j.at("image_w").get<int>();
    c.image_h = j.at("image_h").get<int>();
    c.channels = j.at("channels").get<std::array<int, 4>>();
    c.embed_dim = j.at("embed_dim").get<int>();
    c.hidden = j.at("hidden").get<int>();
    c.proprio_dims = j.at("proprio_dims").get<int>();
    c.keypoint_temperature = j.at("keypoint_temperature").get<float>();
    const auto& t = j.at("tokenizer");
    c.tokenizer.buckets = t.at("buckets").get<int>();
    c.tokenizer.min_ngram = t.at("min_ngram").get<int>();
    c.tokenizer.max_ngram = t.at("max_ngram").get<int>();
    c.tokenizer.max_tokens = t.at("max_tokens").get<int>();
    c.tokenizer.seed = t.at("seed").get<uint64_t>();
    if (c.image_w < 8 || c.image_h < 8 || c.embed_dim < 1 || c.hidden < 1 || c.proprio_dims < 0 ||
        *std::min_element(c.channels.begin(), c.channels.end()) < 1 || !(c.keypoint_temperature > 0.0f))
      throw std::invalid_argument("dimensions out of range");
    return c;
  } catch (const std::exception& e) {
    throw std::invalid_argument(source + ": architecture: " + e.what());
  }
}

void CompactVlaGrad::set_zero() {
  for (auto& g : conv) g.set_zero();
  for (auto& g : film) g.set_zero();
  fc1.set_zero();
  fc2.set_zero();
  head.set_zero();
  embedding.setZero();
}

void CompactVlaGrad::add(const CompactVlaGrad& o) {
  for (int i = 0; i < 4; ++i) conv[i].add(o.conv[i]);
  for (int i = 0; i < 3; ++i) film[i].add(o.film[i]);
  fc1.add(o.fc1);
  fc2.add(o.fc2);
  head.add(o.head);
  embedding += o.embedding;
}

// ---------------------------------------------------------------- construction

CompactVla::CompactVla(const CompactVlaConfig& config) : tokenizer(config.tokenizer), config_(config) {
  const auto& ch = config.channels;
  conv[0] = Conv2d("conv1", {3, ch[0], 5, 2, 2});
  conv[1] = Conv2d("conv2", {ch[0], ch[1], 3, 2, 1});
  conv[2] = Conv2d("conv3", {ch[1], ch[2], 3, 1, 1});
  conv[3] = Conv2d("conv4", {ch[2], ch[3], 3, 1, 1});
  for (int i = 0; i < 3; ++i) film[i] = Film("film" + std::to_string(i + 1), config.embed_dim, ch[i + 1]);
  const int fused = 2 * ch[3] + config.proprio_dims + config.embed_dim;
  fc1 = LoraLinear("fc1", fused, config.hidden);
  fc2 = LoraLinear("fc2", config.hidden, config.hidden);
  head = LoraLinear("head", config.hidden, ActionTokenizer::kDims * ActionTokenizer::kBins);
  embedding = Matrix::Zero(config.tokenizer.buckets, config.embed_dim);
  proprio_mean = Vector::Zero(config.proprio_dims);
  proprio_std = Vector::Ones(config.proprio_dims);
}

void CompactVla::init_base(Rng& rng) {
  for (auto& c : conv) c.init_base(rng);
  for (auto& f : film) {  // identity at initialisation: gamma = beta = 0
    f.linear.W.setZero();
    f.linear.b.setZero();
  }
  fc1.init_base(rng);
  fc2.init_base(rng);
  head.init_base(rng);
  for (Eigen::Index i = 0; i < embedding.size(); ++i) embedding.data()[i] = static_cast<float>(rng.normal());
}

void CompactVla::fit_proprio(const std::vector<std::vector<float>>& proprio) {
  if (proprio.empty()) throw std::invalid_argument("CompactVla::fit_proprio: no observations");
  const int pd = config_.proprio_dims;
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(pd), sum_sq = Eigen::VectorXd::Zero(pd);
  for (const auto& p : proprio) {
    if (static_cast<int>(p.size()) != pd)
      throw std::invalid_argument("CompactVla::fit_proprio: a row has " + std::to_string(p.size()) + " values, expected " +
                                  std::to_string(pd));
    for (int d = 0; d < pd; ++d) {
      sum[d] += p[d];
      sum_sq[d] += static_cast<double>(p[d]) * p[d];
    }
  }
  const double n = static_cast<double>(proprio.size());
  for (int d = 0; d < pd; ++d) {
    const double mean = sum[d] / n;
    proprio_mean[d] = static_cast<float>(mean);
    proprio_std[d] = static_cast<float>(std::max(std::sqrt(std::max(sum_sq[d] / n - mean * mean, 0.0)), 1e-4));
  }
}

std::vector<std::string> parse_layer_list(const std::string& csv) {
  std::vector<std::string> names;
  for (size_t pos = 0; pos < csv.size();) {
    const size_t end = std::min(csv.find(',', pos), csv.size());
    if (end > pos) names.push_back(csv.substr(pos, end - pos));
    pos = end + 1;
  }
  return names;
}

const std::vector<std::string>& CompactVla::layer_names() {
  static const std::vector<std::string> names = {"conv1", "conv2", "film1", "conv3", "film2",
                                                 "conv4", "film3", "fc1",   "fc2",   "head"};
  return names;
}

LoraLinear* CompactVla::layer(const std::string& name) {
  return const_cast<LoraLinear*>(static_cast<const CompactVla*>(this)->layer(name));
}

const LoraLinear* CompactVla::layer(const std::string& name) const {
  const auto& names = layer_names();
  const auto it = std::find(names.begin(), names.end(), name);
  if (it == names.end()) return nullptr;
  switch (static_cast<int>(it - names.begin())) {
    case kConv1: return &conv[0].linear;
    case kConv2: return &conv[1].linear;
    case kFilm1: return &film[0].linear;
    case kConv3: return &conv[2].linear;
    case kFilm2: return &film[1].linear;
    case kConv4: return &conv[3].linear;
    case kFilm3: return &film[2].linear;
    case kFc1: return &fc1;
    case kFc2: return &fc2;
    default: return &head;
  }
}

void CompactVla::attach_lora(const LoraTargets& targets, Rng& rng) {
  for (const std::string& name : targets.layers)
    if (!layer(name)) throw std::invalid_argument("LoRA target '" + name + "' is not a layer of CompactVla");
  for (const std::string& name : targets.layers) layer(name)->attach_lora(targets.config, rng);
}

void CompactVla::reset_lora(Rng& rng) {
  for (const std::string& name : layer_names())
    if (layer(name)->has_lora()) layer(name)->reset_lora(rng);
}

void CompactVla::merge_lora() {
  for (const std::string& name : layer_names()) layer(name)->merge_lora();
}

bool CompactVla::has_lora() const { return !lora_layers().empty(); }

std::vector<std::string> CompactVla::lora_layers() const {
  std::vector<std::string> out;
  for (const std::string& name : layer_names())
    if (layer(name)->has_lora()) out.push_back(name);
  return out;
}

// ---------------------------------------------------------------- forward

void CompactVla::preprocess(const std::vector<VlaInput>& batch, VlaWorkspace& ws) const {
  const int n = static_cast<int>(batch.size());
  const int ow = config_.image_w, oh = config_.image_h;
  const int iw = batch[0].width, ih = batch[0].height;
  ws.image.resize(static_cast<Eigen::Index>(n) * oh * ow, 3);
  if (iw % ow == 0 && ih % oh == 0 && iw / ow == ih / oh && iw / ow <= 16) {
    box_downscale(batch, iw / ow, ws);
    return;
  }
  if (iw != ws.taps_in_w || ih != ws.taps_in_h) {
    area_taps(iw, ow, ws.tap_x_first, ws.tap_x_offset, ws.tap_x_count, ws.tap_x_weight);
    area_taps(ih, oh, ws.tap_y_first, ws.tap_y_offset, ws.tap_y_count, ws.tap_y_weight);
    ws.taps_in_w = iw;
    ws.taps_in_h = ih;
  }
  ws.row_pass.resize(static_cast<size_t>(ih) * ow * 3);
  for (int s = 0; s < n; ++s) {
    const VlaInput& in = batch[s];
    assert(in.rgb && in.width == iw && in.height == ih);
    // Horizontal pass: each input row to image_w columns.
    for (int y = 0; y < ih; ++y) {
      const uint8_t* src = in.rgb + static_cast<size_t>(y) * iw * 3;
      float* dst = ws.row_pass.data() + static_cast<size_t>(y) * ow * 3;
      for (int x = 0; x < ow; ++x) {
        const float* w = ws.tap_x_weight.data() + ws.tap_x_offset[x];
        const int count = ws.tap_x_count[x], j0 = ws.tap_x_first[x];
        float r = 0, g = 0, b = 0;
        for (int k = 0; k < count; ++k) {
          const uint8_t* p = src + (j0 + k) * 3;
          r += w[k] * p[0];
          g += w[k] * p[1];
          b += w[k] * p[2];
        }
        dst[3 * x] = r;
        dst[3 * x + 1] = g;
        dst[3 * x + 2] = b;
      }
    }
    // Vertical pass, scaled from [0, 255] to [-1, 1].
    float* out = ws.image.data() + static_cast<size_t>(s) * oh * ow * 3;
    for (int y = 0; y < oh; ++y) {
      const float* w = ws.tap_y_weight.data() + ws.tap_y_offset[y];
      const int count = ws.tap_y_count[y], j0 = ws.tap_y_first[y];
      float* dst = out + static_cast<size_t>(y) * ow * 3;
      std::fill(dst, dst + ow * 3, -1.0f);
      for (int k = 0; k < count; ++k) {
        const float wk = w[k] * (2.0f / 255.0f);
        const float* src = ws.row_pass.data() + static_cast<size_t>(j0 + k) * ow * 3;
        for (int i = 0; i < ow * 3; ++i) dst[i] += wk * src[i];
      }
    }
  }
}

// Area resize by an integer factor f (the 640x480 camera frame to 128x96 is f = 5; stored
// 128x96 demonstrations are f = 1): each output pixel is the mean of an f x f block. The sums
// over f <= 16 rows fit 16 bits (16 * 255) and vectorise well; this is the serving path.
void CompactVla::box_downscale(const std::vector<VlaInput>& batch, int f, VlaWorkspace& ws) const {
  const int ow = config_.image_w, oh = config_.image_h, iw = ow * f, row = iw * 3;
  ws.column_sums.resize(static_cast<size_t>(row));
  const float scale = 2.0f / (255.0f * static_cast<float>(f * f));
  for (size_t s = 0; s < batch.size(); ++s) {
    const uint8_t* rgb = batch[s].rgb;
    float* out = ws.image.data() + s * static_cast<size_t>(oh) * ow * 3;
    for (int y = 0; y < oh; ++y) {
      uint16_t* sums = ws.column_sums.data();
      const uint8_t* src = rgb + static_cast<size_t>(y) * f * row;
      for (int i = 0; i < row; ++i) sums[i] = src[i];
      for (int k = 1; k < f; ++k) {
        const uint8_t* r = src + static_cast<size_t>(k) * row;
        for (int i = 0; i < row; ++i) sums[i] = static_cast<uint16_t>(sums[i] + r[i]);
      }
      float* dst = out + static_cast<size_t>(y) * ow * 3;
      for (int x = 0; x < ow; ++x) {
        const uint16_t* p = sums + static_cast<size_t>(x) * f * 3;
        uint32_t r = 0, g = 0, b = 0;
        for (int k = 0; k < f; ++k) {
          r += p[3 * k];
          g += p[3 * k + 1];
          b += p[3 * k + 2];
        }
        dst[3 * x] = static_cast<float>(r) * scale - 1.0f;
        dst[3 * x + 1] = static_cast<float>(g) * scale - 1.0f;
        dst[3 * x + 2] = static_cast<float>(b) * scale - 1.0f;
      }
    }
  }
}

std::string CompactVla::check_input(const VlaInput& in, int expected_width, int expected_height) const {
  if (!in.rgb) return "no image";
  if (expected_width > 0 && (in.width != expected_width || in.height != expected_height))
    return "frame is " + std::to_string(in.width) + "x" + std::to_string(in.height) + ", expected " +
           std::to_string(expected_width) + "x" + std::to_string(expected_height);
  if (in.width < config_.image_w || in.height < config_.image_h)
    return "frame " + std::to_string(in.width) + "x" + std::to_string(in.height) + " is smaller than the model's " +
           std::to_string(config_.image_w) + "x" + std::to_string(config_.image_h);
  if (config_.proprio_dims > 0 && !in.proprio) return "no proprioception";
  for (int d = 0; d < config_.proprio_dims; ++d)
    if (!std::isfinite(in.proprio[d])) return "proprioception[" + std::to_string(d) + "] is not finite";
  if (!in.instruction || in.instruction->empty()) return "no instruction tokens";
  for (int32_t t : *in.instruction)
    if (t < 0 || t >= embedding.rows()) return "instruction token " + std::to_string(t) + " out of range";
  return {};
}

void CompactVla::forward(const std::vector<VlaInput>& batch, VlaWorkspace& ws) const {
  assert(!batch.empty());
  preprocess(batch, ws);
  forward_preprocessed(batch, ws);
}

void CompactVla::forward(const std::vector<VlaInput>& batch, VlaWorkspace& ws, const Augmentation& aug,
                         Rng& rng) const {
  assert(!batch.empty());
  preprocess(batch, ws);
  // Per sample after the downscale, in batch order (one rng, so a seed fixes the batch's draws).
  const size_t plane = static_cast<size_t>(config_.image_h) * config_.image_w * 3;
  for (size_t s = 0; s < batch.size(); ++s)
    augment_image(ws.image.data() + s * plane, config_.image_w, config_.image_h, aug, rng, ws.augment_scratch);
  forward_preprocessed(batch, ws);
}

void CompactVla::forward_preprocessed(const std::vector<VlaInput>& batch, VlaWorkspace& ws) const {
  const int n = static_cast<int>(batch.size());
  ws.batch = n;

  // Instruction embedding (mean of the token rows) and standardised proprio, into the fusion input.
  const int kp_dims = 2 * config_.channels[3], pd = config_.proprio_dims, ed = config_.embed_dim;
  ws.fused.resize(n, kp_dims + pd + ed);
  ws.instruction_tokens.resize(n);
  for (int s = 0; s < n; ++s)  // copies for the backward; capacity reused: no allocation
    ws.instruction_tokens[s].assign(batch[s].instruction->begin(), batch[s].instruction->end());
  embedding_bag_forward(embedding, ws.instruction_tokens, ws.embedding);
  for (int s = 0; s < n; ++s) {
    for (int d = 0; d < pd; ++d) ws.fused(s, kp_dims + d) = (batch[s].proprio[d] - proprio_mean[d]) / proprio_std[d];
    ws.fused.row(s).tail(ed) = ws.embedding.row(s);
  }

  // Vision trunk.
  ws.shape[0] = {n, config_.image_h, config_.image_w, 3};
  const Matrix* x = &ws.image;
  for (int i = 0; i < 4; ++i) {
    ws.shape[i + 1] = conv[i].output_shape(ws.shape[i]);
    if (i == 0) {
      conv[0].forward(*x, ws.shape[0], ws.conv_out[0], ws.conv_ws[0]);
    } else {
      conv[i].forward(*x, ws.shape[i], ws.film_in[i - 1], ws.conv_ws[i]);
      film[i - 1].forward(ws.film_in[i - 1], ws.shape[i + 1], ws.embedding, ws.conv_out[i], ws.film_ws[i - 1]);
    }
    relu_forward(ws.conv_out[i], ws.act[i]);
    x = &ws.act[i];
  }
  const SpatialSoftmax keypoints(config_.keypoint_temperature);
  keypoints.forward(ws.act[3], ws.shape[4], ws.keypoints, ws.softmax);
  ws.fused.leftCols(kp_dims) = ws.keypoints;

  ws.has_trunk = true;
  forward_mlp(ws);
}

void CompactVla::forward_features(const Matrix& fused, VlaWorkspace& ws) const {
  assert(fused.cols() == fusion_features() && fused.rows() > 0);
  ws.batch = static_cast<int>(fused.rows());
  ws.has_trunk = false;
  ws.fused = fused;
  forward_mlp(ws);
}

bool CompactVla::features_frozen() const {
  for (int i = 0; i < kFc1; ++i)
    if (layer(layer_names()[i])->has_lora()) return false;
  return true;
}

void CompactVla::forward_mlp(VlaWorkspace& ws) const {
  fc1.forward(ws.fused, ws.h1, ws.xa_fc1);
  relu_inplace(ws.h1);
  fc2.forward(ws.h1, ws.h2, ws.xa_fc2);
  relu_inplace(ws.h2);
  head.forward(ws.h2, ws.logits, ws.xa_head);
  grouped_log_softmax(ws.logits, ActionTokenizer::kDims, ws.log_probs);
}

void CompactVla::log_prob(const VlaWorkspace& ws, const TokenMatrix& tokens, Vector& logp) const {
  assert(tokens.rows() == ws.batch && tokens.cols() == ActionTokenizer::kDims);
  gather_log_prob(ws.log_probs, tokens, logp);
}

// ---------------------------------------------------------------- backward

void CompactVla::backward_log_prob(const TokenMatrix& tokens, const Vector& weight, VlaWorkspace& ws,
                                   CompactVlaGrad& grad, bool train_base, const Matrix* extra_dh1) const {
  assert(tokens.rows() == ws.batch && weight.size() == ws.batch);
  log_prob_backward(ws.log_probs, tokens, weight, ws.dlogits);
  backward_logits(ws.dlogits, ws, grad, train_base, extra_dh1);
}

void CompactVla::backward_logits(const Matrix& dlogits, VlaWorkspace& ws, CompactVlaGrad& grad, bool train_base,
                                 const Matrix* extra_dh1) const {
  assert(dlogits.rows() == ws.batch && dlogits.cols() == head.out_features());
  // The lowest layer that needs a gradient; with train_base the embedding (below everything).
  int lowest = kLayerCount;
  if (train_base) {
    lowest = -1;
  } else {
    const auto& names = layer_names();
    for (int i = 0; i < kLayerCount; ++i)
      if (layer(names[i])->has_lora()) {
        lowest = i;
        break;
      }
  }
  if (lowest == kLayerCount) return;  // nothing to train
  const int kp_dims = 2 * config_.channels[3], ed = config_.embed_dim;

  head.backward(ws.h2, ws.xa_head, dlogits, grad.head, lowest < kHead ? &ws.dh2 : nullptr, train_base);
  if (lowest >= kHead) return;
  relu_backward(ws.h2, ws.dh2, ws.dh2);
  fc2.backward(ws.h1, ws.xa_fc2, ws.dh2, grad.fc2, lowest < kFc2 ? &ws.dh1 : nullptr, train_base);
  if (extra_dh1) {
    if (lowest >= kFc2) throw std::logic_error("CompactVla::backward_logits: extra_dh1 needs a gradient below fc2");
    assert(extra_dh1->rows() == ws.dh1.rows() && extra_dh1->cols() == ws.dh1.cols());
    ws.dh1 += *extra_dh1;
  }
  if (lowest >= kFc2) return;
  relu_backward(ws.h1, ws.dh1, ws.dh1);
  fc1.backward(ws.fused, ws.xa_fc1, ws.dh1, grad.fc1, lowest < kFc1 ? &ws.dfused : nullptr, train_base);
  if (lowest >= kFc1) return;
  if (!ws.has_trunk)
    throw std::logic_error("CompactVla::backward_log_prob: layers below fc1 need gradients; call forward(), not forward_features()");
  if (train_base) ws.dembedding = ws.dfused.rightCols(ed);

  // Vision trunk: conv i (i = 3..0) with FiLM i - 1 above it (for i >= 1).
  ws.dkeypoints = ws.dfused.leftCols(kp_dims);
  const SpatialSoftmax keypoints(config_.keypoint_temperature);
  keypoints.backward(ws.shape[4], ws.softmax, ws.keypoints, ws.dkeypoints, ws.dact[3]);
  static constexpr int kConvIndex[4] = {kConv1, kConv2, kConv3, kConv4};
  static constexpr int kFilmIndex[4] = {-1, kFilm1, kFilm2, kFilm3};
  // One buffer per level, so that shapes never change between calls (no reallocation).
  for (int i = 3; i >= 0; --i) {
    relu_backward(ws.act[i], ws.dact[i], ws.dpre[i]);  // dL/d conv_out[i]
    const Matrix* dconv = &ws.dpre[i];                // dL/d conv i's raw output
    if (i >= 1) {
      const bool below_film = lowest < kFilmIndex[i];
      Matrix* dcond = train_base ? &ws.dcond : nullptr;
      film[i - 1].backward(ws.film_in[i - 1], ws.shape[i + 1], ws.embedding, ws.dpre[i], ws.film_ws[i - 1],
                           grad.film[i - 1], below_film ? &ws.dfilm_in[i - 1] : nullptr, dcond, train_base);
      if (dcond) ws.dembedding += ws.dcond;
      if (!below_film) break;
      dconv = &ws.dfilm_in[i - 1];
    }
    const bool below_conv = lowest < kConvIndex[i] && i > 0;
    const Matrix& conv_in = i == 0 ? ws.image : ws.act[i - 1];
    conv[i].backward(conv_in, ws.shape[i], *dconv, ws.conv_ws[i], grad.conv[i], below_conv ? &ws.dact[i - 1] : nullptr,
                     train_base);
    if (!below_conv) break;
  }

  if (train_base) embedding_bag_backward(ws.instruction_tokens, ws.dembedding, grad.embedding);
}

// ---------------------------------------------------------------- parameters

void CompactVla::init_grad(CompactVlaGrad& grad) const {
  for (int i = 0; i < 4; ++i) conv[i].linear.init_grad(grad.conv[i]);
  for (int i = 0; i < 3; ++i) film[i].linear.init_grad(grad.film[i]);
  fc1.init_grad(grad.fc1);
  fc2.init_grad(grad.fc2);
  head.init_grad(grad.head);
  grad.embedding = Matrix::Zero(embedding.rows(), embedding.cols());
}

namespace {
// Gradient slot of each named layer, in layer_names() order.
std::vector<LoraLinearGrad*> grad_slots(CompactVlaGrad& g) {
  return {&g.conv[0], &g.conv[1], &g.film[0], &g.conv[2], &g.film[1], &g.conv[3], &g.film[2], &g.fc1, &g.fc2, &g.head};
}
}  // namespace

std::vector<ParamRef> CompactVla::lora_params(CompactVlaGrad& grad) {
  std::vector<ParamRef> out;
  const auto slots = grad_slots(grad);
  for (size_t i = 0; i < layer_names().size(); ++i) layer(layer_names()[i])->append_lora_params(*slots[i], out);
  return out;
}

std::vector<ParamRef> CompactVla::base_params(CompactVlaGrad& grad) {
  std::vector<ParamRef> out;
  const auto slots = grad_slots(grad);
  for (size_t i = 0; i < layer_names().size(); ++i) layer(layer_names()[i])->append_base_params(*slots[i], out);
  assert(grad.embedding.size() == embedding.size());
  out.push_back({"embedding.weight", embedding.data(), grad.embedding.data(), static_cast<size_t>(embedding.size())});
  return out;
}

// ---------------------------------------------------------------- safetensors


Safetensors CompactVla::to_safetensors() const {
  Safetensors st;
  for (const std::string& name : layer_names()) {
    const LoraLinear* l = layer(name);
    st.tensors[name + ".weight"] = to_tensor(l->W);
    st.tensors[name + ".bias"] = to_tensor(l->b);
  }
  st.tensors["embedding.weight"] = to_tensor(embedding);
  st.tensors["proprio.mean"] = to_tensor(proprio_mean);
  st.tensors["proprio.std"] = to_tensor(proprio_std);
  st.metadata["format"] = kFormat;
  st.metadata["architecture"] = config_.to_json();
  st.metadata["action_normalization"] = actions.to_json();
  st.metadata["vocabulary"] = tokenizer.to_json();
  st.metadata["base_model_id"] = content_hash(st.tensors);
  return st;
}

std::string CompactVla::base_model_id() const { return to_safetensors().metadata.at("base_model_id"); }

CompactVla CompactVla::from_safetensors(const Safetensors& st, const std::string& source) {
  if (metadata(st, "format", source) != kFormat)
    throw std::invalid_argument(source + ": format '" + st.metadata.at("format") + "', expected " + kFormat);
  CompactVla model(CompactVlaConfig::from_json(metadata(st, "architecture", source), source));
  model.actions = ActionTokenizer::from_json(metadata(st, "action_normalization", source), source);
  model.tokenizer = InstructionTokenizer::from_json(metadata(st, "vocabulary", source), source);
  const InstructionTokenizerConfig& a = model.tokenizer.config();
  const InstructionTokenizerConfig& b = model.config_.tokenizer;
  if (a.buckets != b.buckets || a.min_ngram != b.min_ngram || a.max_ngram != b.max_ngram ||
      a.max_tokens != b.max_tokens || a.seed != b.seed)
    throw std::invalid_argument(source + ": vocabulary and architecture disagree on the tokenizer");
  size_t expected = 3;
  for (const std::string& name : layer_names()) {
    LoraLinear* l = model.layer(name);
    copy_into(expect_tensor(st, name + ".weight", {l->W.rows(), l->W.cols()}, source), l->W.data());
    copy_into(expect_tensor(st, name + ".bias", {l->b.size()}, source), l->b.data());
    expected += 2;
  }
  copy_into(expect_tensor(st, "embedding.weight", {model.embedding.rows(), model.embedding.cols()}, source),
            model.embedding.data());
  copy_into(expect_tensor(st, "proprio.mean", {model.proprio_mean.size()}, source), model.proprio_mean.data());
  copy_into(expect_tensor(st, "proprio.std", {model.proprio_std.size()}, source), model.proprio_std.data());
  if (!(model.proprio_std.array() > 0.0f).all())
    throw std::invalid_argument(source + ": tensor 'proprio.std' must be positive");
  if (st.tensors.size() != expected) {
    for (const auto& [name, t] : st.tensors)
      if (name.rfind("proprio.", 0) != 0 && name != "embedding.weight" &&
          !model.layer(name.substr(0, name.find('.'))))
        throw std::invalid_argument(source + ": unexpected tensor '" + name + "'");
    throw std::invalid_argument(source + ": unexpected tensors (" + std::to_string(st.tensors.size()) + ", expected " +
                                std::to_string(expected) + ")");
  }
  const std::string id = metadata(st, "base_model_id", source);
  if (id != content_hash(st.tensors))
    throw std::invalid_argument(source + ": base_model_id " + id + " does not match the tensors' content hash " +
                                content_hash(st.tensors));
  return model;
}

Safetensors CompactVla::export_adapter(const std::string& id) const {
  Safetensors st;
  std::string layers;
  const LoraLinear* any = nullptr;
  for (const std::string& name : lora_layers()) {
    const LoraLinear* l = layer(name);
    st.tensors[name + ".lora_A"] = to_tensor(l->A);
    st.tensors[name + ".lora_B"] = to_tensor(l->B);
    layers += (layers.empty() ? "" : ",") + name;
    any = l;
  }
  st.metadata["format"] = "ttvla.lora.v1";
  st.metadata["base_model_id"] = id;
  st.metadata["layers"] = layers;
  if (any) {
    st.metadata["lora_rank"] = std::to_string(any->lora.rank);
    st.metadata["lora_alpha"] = nlohmann::json(any->lora.alpha).dump();
  }
  return st;
}

void CompactVla::import_adapter(const Safetensors& adapter, const std::string& source, const std::string& own_id) {
  if (metadata(adapter, "format", source) != "ttvla.lora.v1")
    throw std::invalid_argument(source + ": not a ttvla.lora.v1 adapter");
  const std::string id = metadata(adapter, "base_model_id", source);
  if (id != own_id) throw std::invalid_argument(source + ": adapter is for base model " + id + ", this is " + own_id);
  const std::vector<std::string> names = parse_layer_list(metadata(adapter, "layers", source));
  LoraConfig cfg;
  if (!names.empty()) {
    try {
      cfg.rank = std::stoi(metadata(adapter, "lora_rank", source));
      cfg.alpha = std::stof(metadata(adapter, "lora_alpha", source));
    } catch (const std::logic_error&) {
      throw std::invalid_argument(source + ": lora_rank / lora_alpha are not numbers");
    }
    if (cfg.rank < 1 || !std::isfinite(cfg.alpha)) throw std::invalid_argument(source + ": invalid lora_rank / lora_alpha");
  }
  // Validate everything before changing anything.
  std::vector<std::pair<const Tensor*, const Tensor*>> ab;
  for (const std::string& name : names) {
    const LoraLinear* l = layer(name);
    if (!l) throw std::invalid_argument(source + ": adapter layer '" + name + "' is not a layer of CompactVla");
    ab.emplace_back(&expect_tensor(adapter, name + ".lora_A", {cfg.rank, l->in_features()}, source),
                    &expect_tensor(adapter, name + ".lora_B", {l->out_features(), cfg.rank}, source));
  }
  if (adapter.tensors.size() != 2 * names.size())
    throw std::invalid_argument(source + ": adapter has tensors for layers not listed in its metadata");
  for (const std::string& name : layer_names()) {
    LoraLinear* l = layer(name);
    const auto it = std::find(names.begin(), names.end(), name);
    if (it == names.end()) {
      l->A.resize(0, 0);
      l->B.resize(0, 0);
      continue;
    }
    // Same shapes keep the buffers (and any optimiser's ParamRefs into them) in place.
    l->lora = cfg;
    l->A.resize(cfg.rank, l->in_features());
    l->B.resize(l->out_features(), cfg.rank);
    const auto& [a, b] = ab[static_cast<size_t>(it - names.begin())];
    copy_into(*a, l->A.data());
    copy_into(*b, l->B.data());
  }
}

}  // namespace ttvla::policy
