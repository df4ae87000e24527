// Validators for every topic type: what a receiver checks before a sample reaches user code
// (Reader<T> applies them to each sample; Writer<T> applies them before sending). A rejection
// carries a stable reason key (counted per reason) and a human-readable detail.
//
//   if (auto bad = ttvla::dds::validate(obs)) log(bad->reason, bad->detail);
#pragma once

#include <ttvla/msg/ttvla.h>

#include <cstdint>
#include <optional>
#include <string>

namespace ttvla::dds {

// Stable reason keys (the keys of rejects_by_reason()).
namespace reason {
inline constexpr const char* kSchemaVersion = "schema_version";  // not msg::CURRENT_SCHEMA_VERSION
inline constexpr const char* kImageSize = "image_size";          // width/height zero or too large
inline constexpr const char* kPixelCount = "pixel_count";        // pixels.size() != width*height*3
inline constexpr const char* kNonFinite = "non_finite";          // NaN or infinity in a float field
inline constexpr const char* kOutOfRange = "out_of_range";       // a number outside its domain
inline constexpr const char* kBadString = "bad_string";          // not UTF-8, control chars, too long
inline constexpr const char* kMissingField = "missing_field";    // a required string is empty
inline constexpr const char* kSequenceBound = "sequence_bound";  // more elements than the bound
inline constexpr const char* kTensorShape = "tensor_shape";      // LoRA A/B sizes != rank*cols, rows*rank
inline constexpr const char* kChecksum = "checksum";             // LoraDelta.checksum mismatch
inline constexpr const char* kBadEnum = "bad_enum";              // enum value outside the IDL's list
}  // namespace reason

struct Rejection {
  const char* reason;  // one of reason::k*
  std::string detail;  // e.g. "pixels.size() = 100, expected 640*480*3 = 921600"
};

// Limits of the unbounded LoraDelta (the IDL cannot bound it without preallocating the maximum).
inline constexpr uint32_t kMaxLoraTensors = 1024;
inline constexpr uint32_t kMaxLoraDim = 65536;
inline constexpr uint32_t kMaxLoraRank = 1024;
inline constexpr uint64_t kMaxLoraFloats = 64ull << 20;  // 256 MB of parameters in total
inline constexpr uint32_t kMaxLoraNameChars = 256;
// Unit quaternions in SimState must have a norm within this of 1.
inline constexpr double kQuaternionNormTolerance = 1e-3;

// std::nullopt when the sample is valid.
std::optional<Rejection> validate(const msg::Observation& sample);
std::optional<Rejection> validate(const msg::Action& sample);
std::optional<Rejection> validate(const msg::Progress& sample);
std::optional<Rejection> validate(const msg::LoraDelta& sample);
std::optional<Rejection> validate(const msg::EpisodeCommand& sample);
std::optional<Rejection> validate(const msg::EpisodeStatus& sample);
std::optional<Rejection> validate(const msg::SimState& sample);

// FNV-1a 64 over every field of the LoraDelta except `checksum` (little-endian integers, IEEE
// float bit patterns, strings as length + bytes). The learner must call seal() before writing.
uint64_t lora_checksum(const msg::LoraDelta& delta);
inline void seal(msg::LoraDelta& delta) { delta.checksum(lora_checksum(delta)); }

}  // namespace ttvla::dds
