// safetensors: round trip, rejection of corrupt files (errors name the file and tensor),
// and the content hash's stability and sensitivity.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "ttvla/policy/safetensors.h"

namespace ttvla::policy {
namespace {

Safetensors sample() {
  Safetensors st;
  st.tensors["fc.weight"] = {{2, 3}, {1, 2, 3, 4, 5, 6}};
  st.tensors["fc.bias"] = {{2}, {-0.5f, 0.25f}};
  st.tensors["scalar"] = {{}, {3.5f}};
  st.metadata["architecture"] = "{\"kind\":\"test\"}";
  st.metadata["base_model_id"] = "abc";
  return st;
}

std::string temp_path(const std::string& name) {
  return (std::filesystem::path(TTVLA_BINARY_DIR) / ("test_safetensors_" + name)).string();
}

// Builds a file from a raw JSON header and a buffer of `buffer_bytes` zero bytes.
std::string raw_file(const std::string& json, size_t buffer_bytes) {
  std::string out(8, '\0');
  const uint64_t n = json.size();
  std::memcpy(out.data(), &n, 8);
  return out + json + std::string(buffer_bytes, '\0');
}

void expect_error(const std::string& bytes, const std::string& fragment) {
  try {
    from_safetensors_bytes(bytes, "weights.safetensors");
    ADD_FAILURE() << "accepted; expected an error containing '" << fragment << "'";
  } catch (const SafetensorsError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("weights.safetensors"), std::string::npos) << what;
    EXPECT_NE(what.find(fragment), std::string::npos) << what;
  }
}

TEST(Safetensors, RoundTripThroughFile) {
  const Safetensors st = sample();
  const std::string path = temp_path("roundtrip.safetensors");
  save_safetensors(path, st);
  const Safetensors back = load_safetensors(path);
  ASSERT_EQ(back.tensors.size(), 3u);
  for (const auto& [name, t] : st.tensors) {
    ASSERT_TRUE(back.tensors.count(name)) << name;
    EXPECT_EQ(back.tensors.at(name).shape, t.shape) << name;
    EXPECT_EQ(back.tensors.at(name).data, t.data) << name;
  }
  EXPECT_EQ(back.metadata, st.metadata);
  // Deterministic bytes, header aligned to 8.
  const std::string bytes = to_safetensors_bytes(st);
  EXPECT_EQ(bytes, to_safetensors_bytes(back));
  uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  EXPECT_EQ(n % 8, 0u);
  EXPECT_EQ(bytes.size(), 8 + n + (6 + 2 + 1) * 4);
  std::filesystem::remove(path);
}

TEST(Safetensors, RejectsCorruptFiles) {
  const std::string good = to_safetensors_bytes(sample());
  expect_error(good.substr(0, 5), "shorter than");
  std::string huge = good;
  const uint64_t n = 1u << 30;
  std::memcpy(huge.data(), &n, 8);
  expect_error(huge, "header length");
  expect_error(good.substr(0, good.size() - 4), "out of range");
  expect_error(raw_file("[1, 2]", 0), "not a JSON object");
  expect_error(raw_file("{\"x\": {\"dtype\": \"F32\", \"shape\": [2], \"data_offsets\": [0, 8]", 8), "not valid JSON");
  expect_error(raw_file(R"({"w": {"dtype": "F16", "shape": [2], "data_offsets": [0, 4]}})", 4), "tensor 'w': unsupported dtype 'F16'");
  expect_error(raw_file(R"({"w": {"dtype": "F32", "shape": [3], "data_offsets": [0, 8]}})", 8), "tensor 'w': shape has 3 elements");
  expect_error(raw_file(R"({"w": {"dtype": "F32", "shape": [2], "data_offsets": [0, 8]}})", 4), "tensor 'w': data_offsets [0, 8] out of range");
  expect_error(raw_file(R"({"a": {"dtype": "F32", "shape": [2], "data_offsets": [0, 8]},)"
                        R"( "b": {"dtype": "F32", "shape": [2], "data_offsets": [4, 12]}})",
                        12),
               "tensor 'b': data_offsets overlap");
  expect_error(raw_file(R"({"a": {"dtype": "F32", "shape": [1], "data_offsets": [4, 8]}})", 8), "tensor 'a': hole");
  expect_error(raw_file(R"({"a": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}})", 8), "trailing bytes");
  expect_error(raw_file(R"({"a": {"dtype": "F32", "shape": [-1], "data_offsets": [0, 4]}})", 4), "tensor 'a': shape");
  expect_error(raw_file(R"({"a": {"dtype": "F32", "shape": [1]}})", 4), "tensor 'a': needs");
  expect_error(raw_file(R"({"__metadata__": {"k": 1}})", 0), "__metadata__ 'k'");
}

TEST(Safetensors, LoadNamesTheMissingFile) {
  try {
    load_safetensors(temp_path("does_not_exist.safetensors"));
    FAIL() << "no error";
  } catch (const SafetensorsError& e) {
    EXPECT_NE(std::string(e.what()).find("does_not_exist.safetensors"), std::string::npos);
  }
}

TEST(Safetensors, WriterRejectsShapeMismatch) {
  Safetensors st;
  st.tensors["w"] = {{2, 2}, {1, 2, 3}};
  EXPECT_THROW(to_safetensors_bytes(st), SafetensorsError);
}

TEST(Safetensors, ContentHashStableAndSensitive) {
  const Safetensors st = sample();
  const std::string h = content_hash(st.tensors);
  EXPECT_EQ(h.rfind("fnv1a64:", 0), 0u);
  EXPECT_EQ(h.size(), 8u + 16u);
  EXPECT_EQ(h, content_hash(sample().tensors));
  // Independent of metadata and of the order tensors were inserted in; equal to the hash after a round trip.
  Safetensors other = sample();
  other.metadata["extra"] = "x";
  EXPECT_EQ(h, content_hash(from_safetensors_bytes(to_safetensors_bytes(other)).tensors));

  Safetensors changed = sample();
  changed.tensors["fc.bias"].data[1] = std::nextafter(0.25f, 1.0f);  // one ulp
  EXPECT_NE(h, content_hash(changed.tensors));
  Safetensors reshaped = sample();
  reshaped.tensors["fc.weight"].shape = {3, 2};
  EXPECT_NE(h, content_hash(reshaped.tensors));
  Safetensors renamed = sample();
  renamed.tensors["fc.weights"] = renamed.tensors["fc.weight"];
  renamed.tensors.erase("fc.weight");
  EXPECT_NE(h, content_hash(renamed.tensors));
  // Pinned value: the hash is an identifier stored in files, so its definition must not drift.
  Safetensors tiny;
  tiny.tensors["a"] = {{1}, {1.0f}};
  EXPECT_EQ(content_hash(tiny.tensors), "fnv1a64:07271368b29fdc49");
}

}  // namespace
}  // namespace ttvla::policy
