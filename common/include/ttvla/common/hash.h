// FNV-1a 64: the project's one content hash: the weights' content hash (base_model_id,
// policy/safetensors.h), the LoraDelta checksum (dds/validate.h), the recordings' frame digests
// (record/record.h) and the instruction tokenizer's buckets (policy/tokenizer.h). Not
// cryptographic: it detects accidental change and mix-ups, not tampering (DDS Security does that).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace ttvla {

inline constexpr uint64_t kFnv1a64Offset = 0xcbf29ce484222325ULL;
inline constexpr uint64_t kFnv1a64Prime = 0x100000001b3ULL;

// Continues `hash` over `size` bytes (start with kFnv1a64Offset).
inline uint64_t fnv1a64(const void* data, size_t size, uint64_t hash = kFnv1a64Offset) {
  const auto* bytes = static_cast<const uint8_t*>(data);
  for (size_t i = 0; i < size; ++i) hash = (hash ^ bytes[i]) * kFnv1a64Prime;
  return hash;
}

// "fnv1a64:" and the hash as 16 lower-case hex digits: how the project writes a content hash.
inline std::string fnv1a64_text(uint64_t hash) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string text = "fnv1a64:";
  for (int shift = 60; shift >= 0; shift -= 4) text += kHex[(hash >> shift) & 0xf];
  return text;
}

}  // namespace ttvla
