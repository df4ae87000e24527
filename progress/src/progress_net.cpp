// ProgressNet: forward, exact backward, weights; ProgressEstimator: per-episode scoring.
#include "ttvla/progress/progress_net.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "ttvla/policy/tensor_io.h"

namespace ttvla::progress {

using policy::Safetensors;

namespace {
constexpr const char* kFormat = "ttvla.progress.v1";
const char* const kConvNames[3] = {"conv1", "conv2", "conv3"};
const char* const kFilmNames[2] = {"film1", "film2"};
}  // namespace

// ---------------------------------------------------------------- config

std::string ProgressNetConfig::to_json() const {
  return nlohmann::json{{"format", kFormat},
                        {"image_w", image_w},
                        {"image_h", image_h},
                        {"channels", channels},
                        {"embed_dim", embed_dim},
                        {"hidden", hidden},
                        {"keypoint_temperature", keypoint_temperature}}
      .dump();
}

ProgressNetConfig ProgressNetConfig::from_json(const std::string& json, const std::string& source) {
  try {
    const nlohmann::json j = nlohmann::json::parse(json);
    if (j.at("format").get<std::string>() != kFormat)
      throw std::invalid_argument("format '" + j.at("format").get<std::string>() + "', expected " + kFormat);
    ProgressNetConfig c;
    c.image_w = j.at("image_w").get<int>();
    c.image_h = j.at("image_h").get<int>();
    c.channels = j.at("channels").get<std::array<int, 3>>();
    c.embed_dim = j.at("embed_dim").get<int>();
    c.hidden = j.at("hidden").get<int>();
    c.keypoint_temperature = j.at("keypoint_temperature").get<float>();
    if (c.image_w < 16 || c.image_h < 16 || c.embed_dim < 1 || c.hidden < 1 || !(c.keypoint_temperature > 0))
      throw std::invalid_argument("sizes out of range");
    for (int ch : c.channels)
      if (ch < 1 || ch > 512) throw std::invalid_argument("channel count out of range");
    return c;
  } catch (const std::exception& e) {  // JSON errors and the range checks above
    throw std::invalid_argument(source + ": architecture: " + e.what());
  }
}

// ---------------------------------------------------------------- gradients

void ProgressNetGrad::set_zero() {
  for (auto& g : conv) g.set_zero();
  for (auto& g : film) g.set_zero();
  fc1.set_zero();
  fc2.set_zero();
  embedding.setZero();
}

void ProgressNetGrad::add(const ProgressNetGrad& o) {
  for (int i = 0; i < 3; ++i) conv[i].add(o.conv[i]);
  for (int i = 0; i < 2; ++i) film[i].add(o.film[i]);
  fc1.add(o.fc1);
  fc2.add(o.fc2);
  embedding += o.embedding;
}

// ---------------------------------------------------------------- model

ProgressNet::ProgressNet(const ProgressNetConfig& config) : tokenizer(config.tokenizer), config_(config) {
  const auto& c = config.channels;
  conv[0] = policy::Conv2d("conv1", {3, c[0], 5, 2, 2});
  conv[1] = policy::Conv2d("conv2", {c[0], c[1], 3, 2, 1});
  conv[2] = policy::Conv2d("conv3", {c[1], c[2], 3, 1, 1});
  film[0] = policy::Film("film1", config.embed_dim, c[1]);
  film[1] = policy::Film("film2", config.embed_dim, c[2]);
  fc1 = LoraLinear("fc1", head_inputs(), config.hidden);
  fc2 = LoraLinear("fc2", config.hidden, 1);
  embedding = Matrix::Zero(config.tokenizer.buckets, config.embed_dim);
}

void ProgressNet::init_base(Rng& rng) {
  for (auto& cv : conv) cv.init_base(rng);
  for (auto& f : film) {  // zero: FiLM starts as the identity
    f.linear.W.setZero();
    f.linear.b.setZero();
  }
  fc1.init_base(rng);
  fc2.init_base(rng);
  for (Eigen::Index i = 0; i < embedding.size(); ++i) embedding.data()[i] = static_cast<float>(rng.normal());
}

std::string ProgressNet::check_input(const FrameInput& in) const {
  if (!in.rgb) return "no pixels";
  if (in.width < config_.image_w || in.height < config_.image_h)
    return "frame " + std::to_string(in.width) + "x" + std::to_string(in.height) + " is smaller than the model's " +
           std::to_string(config_.image_w) + "x" + std::to_string(config_.image_h);
  if (!in.instruction || in.instruction->empty()) return "no instruction tokens";
  for (int32_t t : *in.instruction)
    if (t < 0 || t >= embedding.rows()) return "instruction token " + std::to_string(t) + " out of range";
  return "";
}

void ProgressNet::preprocess(const std::vector<FrameInput>& batch, TrunkWorkspace& ws, const ProgressAugmentation* aug,
                             Rng* rng) const {
  const int n = static_cast<int>(batch.size()), w = config_.image_w, h = config_.image_h;
  const size_t plane = static_cast<size_t>(w) * h * 3;
  ws.image.resize(static_cast<Eigen::Index>(n) * w * h, 3);
  ws.resized.resize(plane);
  for (int s = 0; s < n; ++s) {
    const FrameInput& in = batch[s];
    const uint8_t* src = in.rgb;
    if (in.width != w || in.height != h) {  // the camera frame: OpenCV's area filter, as `ttvla collect` stores it
      const cv::Mat full(in.height, in.width, CV_8UC3, const_cast<uint8_t*>(in.rgb));
      cv::Mat small(h, w, CV_8UC3, ws.resized.data());
      cv::resize(full, small, small.size(), 0, 0, cv::INTER_AREA);
      src = ws.resized.data();
    }
    float* img = ws.image.data() + s * plane;
    for (size_t i = 0; i < plane; ++i) img[i] = static_cast<float>(src[i]) * (2.0f / 255.0f) - 1.0f;
    if (aug) policy::augment_image(img, w, h, *aug, *rng, ws.shifted);
  }
}

void ProgressNet::trunk(const std::vector<FrameInput>& batch, TrunkWorkspace& ws, const ProgressAugmentation* aug,
                        Rng* rng) const {
  assert(!aug || rng);
  const int n = static_cast<int>(batch.size());
  ws.batch = n;
  preprocess(batch, ws, aug, rng);

  ws.instruction_tokens.resize(n);
  for (int s = 0; s < n; ++s)  // copies for the backward; capacity reused
    ws.instruction_tokens[s].assign(batch[s].instruction->begin(), batch[s].instruction->end());
  policy::embedding_bag_forward(embedding, ws.instruction_tokens, ws.embedding);

  ws.shape[0] = {n, config_.image_h, config_.image_w, 3};
  const Matrix* x = &ws.image;
  for (int i = 0; i < 3; ++i) {
    ws.shape[i + 1] = conv[i].output_shape(ws.shape[i]);
    if (i == 0) {
      conv[0].forward(*x, ws.shape[0], ws.conv_out[0], ws.conv_ws[0]);
    } else {
      conv[i].forward(*x, ws.shape[i], ws.film_in[i - 1], ws.conv_ws[i]);
      film[i - 1].forward(ws.film_in[i - 1], ws.shape[i + 1], ws.embedding, ws.conv_out[i], ws.film_ws[i - 1]);
    }
    policy::relu_forward(ws.conv_out[i], ws.act[i]);
    x = &ws.act[i];
  }
  const policy::SpatialSoftmax keypoints(config_.keypoint_temperature);
  keypoints.forward(ws.act[2], ws.shape[3], ws.keypoints, ws.softmax);
  const int c3 = config_.channels[2], hw = ws.shape[3].pixels();
  ws.features.resize(n, feature_dim());
  for (int s = 0; s < n; ++s) {
    ws.features.row(s).head(2 * c3) = ws.keypoints.row(s);
    ws.features.row(s).tail(c3) = ws.act[2].middleRows(static_cast<Eigen::Index>(s) * hw, hw).colwise().mean();
  }
}

void ProgressNet::head(const Matrix& current, const Matrix& first, const Matrix& emb, HeadWorkspace& hs) const {
  const Eigen::Index n = current.rows(), fd = feature_dim();
  assert(first.rows() == n && emb.rows() == n && current.cols() == fd && first.cols() == fd);
  hs.input.resize(n, head_inputs());
  hs.input.leftCols(fd) = current;
  hs.input.middleCols(fd, fd) = first;
  hs.input.rightCols(config_.embed_dim) = emb;
  fc1.forward(hs.input, hs.h1, hs.xa1);
  policy::relu_inplace(hs.h1);
  fc2.forward(hs.h1, hs.logit, hs.xa2);
}

void ProgressNet::backward(const Vector& dlogit, HeadWorkspace& hs, TrunkWorkspace& ws, ProgressNetGrad& grad) const {
  const int n = ws.batch, ed = config_.embed_dim, c3 = config_.channels[2];
  assert(dlogit.size() == n && hs.logit.rows() == n);
  hs.dlogit = dlogit;
  fc2.backward(hs.h1, hs.xa2, hs.dlogit, grad.fc2, &hs.dh1, true);
  policy::relu_backward(hs.h1, hs.dh1, hs.dh1);
  fc1.backward(hs.input, hs.xa1, hs.dh1, grad.fc1, &hs.dinput, true);
  ws.dembedding = hs.dinput.rightCols(ed);

  // Features of the current frames: keypoints and channel means of conv3's activations.
  ws.dkeypoints = hs.dinput.leftCols(2 * c3);
  const policy::SpatialSoftmax keypoints(config_.keypoint_temperature);
  keypoints.backward(ws.shape[3], ws.softmax, ws.keypoints, ws.dkeypoints, ws.dact[2]);
  const int hw = ws.shape[3].pixels();
  const float inv_hw = 1.0f / static_cast<float>(hw);
  for (int s = 0; s < n; ++s)
    ws.dact[2].middleRows(static_cast<Eigen::Index>(s) * hw, hw).rowwise() +=
        hs.dinput.row(s).segment(2 * c3, c3) * inv_hw;

  for (int i = 2; i >= 0; --i) {
    policy::relu_backward(ws.act[i], ws.dact[i], ws.dpre[i]);
    const Matrix* dconv = &ws.dpre[i];
    if (i >= 1) {
      film[i - 1].backward(ws.film_in[i - 1], ws.shape[i + 1], ws.embedding, ws.dpre[i], ws.film_ws[i - 1],
                           grad.film[i - 1], &ws.dfilm_in[i - 1], &ws.dcond, true);
      ws.dembedding += ws.dcond;
      dconv = &ws.dfilm_in[i - 1];
    }
    const Matrix& conv_in = i == 0 ? ws.image : ws.act[i - 1];
    conv[i].backward(conv_in, ws.shape[i], *dconv, ws.conv_ws[i], grad.conv[i], i > 0 ? &ws.dact[i - 1] : nullptr, true);
  }
  policy::embedding_bag_backward(ws.instruction_tokens, ws.dembedding, grad.embedding);
}

void ProgressNet::init_grad(ProgressNetGrad& grad) const {
  for (int i = 0; i < 3; ++i) conv[i].linear.init_grad(grad.conv[i]);
  for (int i = 0; i < 2; ++i) film[i].linear.init_grad(grad.film[i]);
  fc1.init_grad(grad.fc1);
  fc2.init_grad(grad.fc2);
  grad.embedding = Matrix::Zero(embedding.rows(), embedding.cols());
}

std::vector<ParamRef> ProgressNet::params(ProgressNetGrad& grad) {
  std::vector<ParamRef> out;
  for (int i = 0; i < 3; ++i) conv[i].linear.append_base_params(grad.conv[i], out);
  for (int i = 0; i < 2; ++i) film[i].linear.append_base_params(grad.film[i], out);
  fc1.append_base_params(grad.fc1, out);
  fc2.append_base_params(grad.fc2, out);
  out.push_back({"embedding.weight", embedding.data(), grad.embedding.data(), static_cast<size_t>(embedding.size())});
  return out;
}

// ---------------------------------------------------------------- weights

Safetensors ProgressNet::to_safetensors() const {
  Safetensors st;
  auto put = [&](const LoraLinear& l) {
    st.tensors[l.name() + ".weight"] = policy::to_tensor(l.W);
    st.tensors[l.name() + ".bias"] = policy::to_tensor(l.b);
  };
  for (const auto& c : conv) put(c.linear);
  for (const auto& f : film) put(f.linear);
  put(fc1);
  put(fc2);
  st.tensors["embedding.weight"] = policy::to_tensor(embedding);
  st.metadata["format"] = kFormat;
  st.metadata["kind"] = "ttvla-progress";
  st.metadata["architecture"] = config_.to_json();
  st.metadata["vocabulary"] = tokenizer.to_json();
  st.metadata["model_id"] = policy::content_hash(st.tensors);
  if (!training_summary.empty()) st.metadata["training"] = training_summary;
  return st;
}

std::string ProgressNet::model_id() const { return policy::content_hash(to_safetensors().tensors); }

ProgressNet ProgressNet::from_safetensors(const Safetensors& st, const std::string& source) {
  const std::string format = policy::metadata(st, "format", source);
  if (format != kFormat)
    throw std::invalid_argument(source + ": format '" + format + "', expected " + kFormat +
                                " (is this a policy's weights file?)");
  // The vocabulary carries the tokenizer's configuration; the architecture the rest.
  policy::InstructionTokenizer tokenizer =
      policy::InstructionTokenizer::from_json(policy::metadata(st, "vocabulary", source), source);
  ProgressNetConfig config = ProgressNetConfig::from_json(policy::metadata(st, "architecture", source), source);
  config.tokenizer = tokenizer.config();
  ProgressNet net(config);
  net.tokenizer = std::move(tokenizer);
  auto get = [&](LoraLinear& l) {
    policy::copy_into(policy::expect_tensor(st, l.name() + ".weight", {l.W.rows(), l.W.cols()}, source), l.W.data());
    policy::copy_into(policy::expect_tensor(st, l.name() + ".bias", {l.b.size()}, source), l.b.data());
  };
  for (auto& c : net.conv) get(c.linear);
  for (auto& f : net.film) get(f.linear);
  get(net.fc1);
  get(net.fc2);
  policy::copy_into(policy::expect_tensor(st, "embedding.weight", {net.embedding.rows(), net.embedding.cols()}, source),
                    net.embedding.data());
  if (st.tensors.size() != 2 * 7 + 1)
    throw std::invalid_argument(source + ": " + std::to_string(st.tensors.size()) + " tensors, expected 15");
  const std::string id = policy::metadata(st, "model_id", source);
  if (id != policy::content_hash(st.tensors))
    throw std::invalid_argument(source + ": model_id " + id + " does not match the tensors' content hash " +
                                policy::content_hash(st.tensors));
  if (const auto it = st.metadata.find("training"); it != st.metadata.end()) net.training_summary = it->second;
  return net;
}

// ---------------------------------------------------------------- per-episode scoring

void ProgressEstimator::reset(const std::string& instruction) {
  if (instruction.empty()) throw std::invalid_argument("instruction: empty");
  net_.tokenizer.encode(instruction, tokens_);
  frames_ = 0;
}

float ProgressEstimator::score(const uint8_t* rgb, int width, int height) {
  if (tokens_.empty()) throw std::logic_error("ProgressEstimator::score before reset()");
  batch_.assign(1, FrameInput{rgb, width, height, &tokens_});
  const std::string why = net_.check_input(batch_[0]);
  if (!why.empty()) throw std::invalid_argument("frame: " + why);
  net_.trunk(batch_, ws_);
  if (frames_ == 0) first_ = ws_.features;
  net_.head(ws_.features, first_, ws_.embedding, hs_);
  ++frames_;
  return sigmoid(hs_.logit(0, 0));
}

}  // namespace ttvla::progress
