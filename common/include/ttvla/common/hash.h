// FNV-1a 64: the project's content hash (base_model_id, adapter checksums, frame digests). Not
// cryptographic: it detects accidental change and mix-ups, not tampering (DDS Security does that).
#pragma once

#include <cstddef>
#include <cstdint>

namespace ttvla {

inline constexpr uint64_t kFnv1a64Offset = 0xcbf29ce484222325ULL;
inline constexpr uint64_t kFnv1a64Prime = 0x100000001b3ULL;

// Continues `hash` over `size` bytes (start with kFnv1a64Offset).
inline uint64_t fnv1a64(const void* data, size_t size, uint64_t hash = kFnv1a64Offset) {
  const auto* bytes = static_cast<const uint8_t*>(data);
  for (size_t i = 0; i < size; ++i) hash = (hash ^ bytes[i]) * kFnv1a64Prime;
  return hash;
}

}  // namespace ttvla
