// Instruction and action tokenizers (see tokenizer.h).
#include "ttvla/policy/tokenizer.h"

#include <algorithm>
#include <cassert>
#include <cctype>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "ttvla/common/hash.h"
#include "ttvla/common/stats.h"

namespace ttvla::policy {

// ---------------------------------------------------------------- instructions

namespace {

// splitmix64 finaliser: FNV's low bits are weak for small bucket counts.
uint64_t mix(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

constexpr uint64_t kStartToken = 1, kWordToken = 2, kNgramToken = 3;

}  // namespace

InstructionTokenizer::InstructionTokenizer(const InstructionTokenizerConfig& config) : config_(config) {
  if (config.buckets < 1 || config.min_ngram < 1 || config.max_ngram < config.min_ngram || config.max_tokens < 1)
    throw std::invalid_argument("InstructionTokenizerConfig: need buckets >= 1, 1 <= min_ngram <= max_ngram, max_tokens >= 1");
}

int32_t InstructionTokenizer::bucket(const char* data, size_t size, uint64_t kind) const {
  const uint64_t h = fnv1a64(data, size, kFnv1a64Offset ^ mix(config_.seed * 4 + kind));
  return static_cast<int32_t>(mix(h) % static_cast<uint64_t>(config_.buckets));
}

std::vector<std::string> InstructionTokenizer::words(const std::string& text) {
  std::vector<std::string> out;
  std::string word;
  for (char ch : text) {
    const unsigned char u = static_cast<unsigned char>(ch);
    if (std::isalnum(u) && u < 0x80) {
      word += static_cast<char>(std::tolower(u));
    } else if (u >= 0x80) {
      word += ch;
    } else if (!word.empty()) {
      out.push_back(std::move(word));
      word.clear();
    }
  }
  if (!word.empty()) out.push_back(std::move(word));
  return out;
}

void InstructionTokenizer::encode(const std::string& text, std::vector<int32_t>& tokens) const {
  tokens.clear();
  tokens.push_back(bucket("<s>", 3, kStartToken));
  const size_t limit = static_cast<size_t>(config_.max_tokens);
  for (const std::string& w : words(text)) {
    if (tokens.size() >= limit) break;
    tokens.push_back(bucket(w.data(), w.size(), kWordToken));
    const std::string padded = "<" + w + ">";
    for (int n = config_.min_ngram; n <= config_.max_ngram; ++n)
      for (size_t i = 0; i + static_cast<size_t>(n) <= padded.size() && tokens.size() < limit; ++i)
        tokens.push_back(bucket(padded.data() + i, static_cast<size_t>(n), kNgramToken));
  }
}

std::vector<int32_t> InstructionTokenizer::encode(const std::string& text) const {
  std::vector<int32_t> tokens;
  encode(text, tokens);
  return tokens;
}

void InstructionTokenizer::add_known_words(const std::string& text) {
  for (std::string& w : words(text)) known_.insert(std::move(w));
}

std::vector<std::string> InstructionTokenizer::unknown_words(const std::string& text) const {
  std::vector<std::string> out;
  for (std::string& w : words(text))
    if (!known_.count(w)) out.push_back(std::move(w));
  return out;
}

std::string InstructionTokenizer::to_json() const {
  nlohmann::json j = {{"kind", "hashed_ngrams"},
                      {"buckets", config_.buckets},
                      {"min_ngram", config_.min_ngram},
                      {"max_ngram", config_.max_ngram},
                      {"max_tokens", config_.max_tokens},
                      {"seed", config_.seed},
                      {"known_words", known_}};
  return j.dump();
}

InstructionTokenizer InstructionTokenizer::from_json(const std::string& json, const std::string& source) {
  try {
    const nlohmann::json j = nlohmann::json::parse(json);
    if (j.at("kind").get<std::string>() != "hashed_ngrams")
      throw std::invalid_argument("unknown tokenizer kind '" + j.at("kind").get<std::string>() + "'");
    InstructionTokenizerConfig c;
    c.buckets = j.at("buckets").get<int>();
    c.min_ngram = j.at("min_ngram").get<int>();
    c.max_ngram = j.at("max_ngram").get<int>();
    c.max_tokens = j.at("max_tokens").get<int>();
    c.seed = j.at("seed").get<uint64_t>();
    InstructionTokenizer t(c);
    for (const auto& w : j.at("known_words")) t.known_.insert(w.get<std::string>());
    return t;
  } catch (const std::exception& e) {
    throw std::invalid_argument(source + ": instruction tokenizer: " + e.what());
  }
}

// ---------------------------------------------------------------- actions

ActionTokenizer::ActionTokenizer() {
  low_.fill(-1.0f);
  high_.fill(1.0f);
}

ActionTokenizer::ActionTokenizer(const Action& low, const Action& high) : low_(low), high_(high) {
  for (int d = 0; d < kDims; ++d)
    if (!(std::isfinite(low[d]) && std::isfinite(high[d]) && low[d] <= high[d]))
      throw std::invalid_argument("ActionTokenizer: dimension " + std::to_string(d) + " needs finite low <= high");
}

ActionTokenizer ActionTokenizer::fit(const std::vector<Action>& actions, double q_low, double q_high) {
  if (actions.empty()) throw std::invalid_argument("ActionTokenizer::fit: no actions");
  Action low, high;
  std::vector<double> column;
  column.reserve(actions.size());
  for (int d = 0; d < kDims; ++d) {
    if (d == kGripperDim) {
      low[d] = -1.0f;
      high[d] = 1.0f;
      continue;
    }
    // Percentiles over the steps that move this dimension. Over all steps, a dimension the
    // expert moves rarely (yaw turns in < 1% of steps; the others are mostly idle zeros) would
    // collapse to a point and the policy could never move it. The range always contains 0.
    column.clear();
    for (const Action& a : actions)
      if (std::abs(a[d]) > kStillEpsilon) column.push_back(a[d]);
    if (column.empty()) {
      low[d] = high[d] = 0.0f;  // never moves: a constant 0
      continue;
    }
    low[d] = std::min(0.0f, static_cast<float>(stats::percentile(column, q_low)));
    high[d] = std::max(0.0f, static_cast<float>(stats::percentile(column, q_high)));
  }
  return ActionTokenizer(low, high);
}

float ActionTokenizer::normalise(int dim, float value) const {
  assert(dim >= 0 && dim < kDims);
  // A constant dimension (high == low) normalises to 0: every value decodes back to the constant.
  const float range = high_[dim] - low_[dim];
  if (!(range > 0.0f)) return 0.0f;
  const float v = 2.0f * (value - low_[dim]) / range - 1.0f;
  return std::isnan(v) ? 0.0f : std::clamp(v, -1.0f, 1.0f);
}

float ActionTokenizer::bin_width(int dim) const { return (high_[dim] - low_[dim]) / static_cast<float>(kBins); }

int32_t ActionTokenizer::encode(int dim, float value) const {
  if (dim == kGripperDim) return value >= 0.0f ? kBins - 1 : 0;
  const float u = (normalise(dim, value) + 1.0f) * 0.5f * static_cast<float>(kBins);
  return std::clamp(static_cast<int32_t>(std::floor(u)), 0, kBins - 1);
}

float ActionTokenizer::decode(int dim, int32_t token) const {
  assert(dim >= 0 && dim < kDims && token >= 0 && token < kBins);
  if (dim == kGripperDim) return token >= kBins / 2 ? 1.0f : -1.0f;
  const float centre = -1.0f + (static_cast<float>(token) + 0.5f) * 2.0f / static_cast<float>(kBins);
  return low_[dim] + (centre + 1.0f) * 0.5f * (high_[dim] - low_[dim]);
}

ActionTokenizer::Tokens ActionTokenizer::encode(const Action& action) const {
  Tokens t;
  for (int d = 0; d < kDims; ++d) t[d] = encode(d, action[d]);
  return t;
}

ActionTokenizer::Action ActionTokenizer::decode(const Tokens& tokens) const {
  Action a;
  for (int d = 0; d < kDims; ++d) a[d] = decode(d, tokens[d]);
  return a;
}

std::string ActionTokenizer::to_json() const {
  nlohmann::json j = {{"scheme", "openvla_percentile_bins"}, {"bins", kBins},      {"gripper_dim", kGripperDim},
                      {"q_low", low_},                       {"q_high", high_}};
  return j.dump();
}

ActionTokenizer ActionTokenizer::from_json(const std::string& json, const std::string& source) {
  try {
    const nlohmann::json j = nlohmann::json::parse(json);
    if (j.at("bins").get<int>() != kBins || j.at("gripper_dim").get<int>() != kGripperDim)
      throw std::invalid_argument("bins/gripper_dim differ from this build's (256, 6)");
    return ActionTokenizer(j.at("q_low").get<Action>(), j.at("q_high").get<Action>());
  } catch (const std::exception& e) {
    throw std::invalid_argument(source + ": action normalisation: " + e.what());
  }
}

}  // namespace ttvla::policy
