// Tokenizers of the compact VLA.
// InstructionTokenizer: text -> hashed token ids that never fail on unseen words or phrasings
//   (fastText-style: each lower-cased word contributes a whole-word hash and the hashes of its
//   character n-grams of "<word>", so an unseen word still shares n-grams with known ones).
// ActionTokenizer: the OpenVLA scheme. Each continuous dimension is normalised to [-1, 1] with
//   the training data's 1st/99th percentiles (values outside are clamped), then cut into 256
//   uniform bins; a token decodes to its bin centre. The gripper (dimension 6; >= 0 opens,
//   < 0 closes) is binarised: token 255 = open (+1), token 0 = close (-1).
#pragma once

#include <array>
#include <cstdint>
#include <set>
#include <string>
#include <vector>

namespace ttvla::policy {

struct InstructionTokenizerConfig {
  int buckets = 4096;     // token ids are in [0, buckets)
  int min_ngram = 3;      // character n-gram lengths, on "<word>"
  int max_ngram = 4;
  int max_tokens = 512;   // longer instructions are truncated (bounds the encoder's work)
  uint64_t seed = 0;      // mixed into every hash (a different seed is a different vocabulary)
};

class InstructionTokenizer {
 public:
  explicit InstructionTokenizer(const InstructionTokenizerConfig& config = {});
  const InstructionTokenizerConfig& config() const { return config_; }

  // Lower-cased words: ASCII letters and digits, and any UTF-8 byte >= 0x80, form words;
  // everything else separates them.
  static std::vector<std::string> words(const std::string& text);
  // Always at least one token (a start token), so an empty instruction still has an embedding.
  std::vector<int32_t> encode(const std::string& text) const;
  void encode(const std::string& text, std::vector<int32_t>& tokens) const;

  // Words seen in training, kept only to report unseen ones (encoding does not depend on them).
  void add_known_words(const std::string& text);
  const std::set<std::string>& known_words() const { return known_; }
  std::vector<std::string> unknown_words(const std::string& text) const;

  // JSON (config and known words) for the weights' metadata; from_json throws
  // std::invalid_argument naming `source` on malformed input.
  std::string to_json() const;
  static InstructionTokenizer from_json(const std::string& json, const std::string& source);

 private:
  int32_t bucket(const char* data, size_t size, uint64_t kind) const;
  InstructionTokenizerConfig config_;
  std::set<std::string> known_;
};

class ActionTokenizer {
 public:
  static constexpr int kDims = 7;
  static constexpr int kBins = 256;
  static constexpr int kGripperDim = 6;
  using Action = std::array<float, kDims>;
  using Tokens = std::array<int32_t, kDims>;

  // Identity normalisation ([-1, 1] on every dimension).
  ActionTokenizer();
  ActionTokenizer(const Action& low, const Action& high);
  // low/high = the q_low and q_high percentiles of each dimension over the actions that move it
  // (|value| > kStillEpsilon), widened to contain 0; a dimension that never moves is the constant
  // 0; the gripper is [-1, 1].
  static constexpr float kStillEpsilon = 1e-6f;
  static ActionTokenizer fit(const std::vector<Action>& actions, double q_low = 0.01, double q_high = 0.99);

  int32_t encode(int dim, float value) const;
  float decode(int dim, int32_t token) const;
  Tokens encode(const Action& action) const;
  Action decode(const Tokens& tokens) const;
  // Normalised value in [-1, 1] (clamped), and the width of one bin in action units.
  float normalise(int dim, float value) const;
  float bin_width(int dim) const;

  const Action& low() const { return low_; }
  const Action& high() const { return high_; }
  std::string to_json() const;
  static ActionTokenizer from_json(const std::string& json, const std::string& source);

 private:
  Action low_{}, high_{};
};

}  // namespace ttvla::policy
