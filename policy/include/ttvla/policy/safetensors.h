// safetensors weights I/O (the Hugging Face format), float32 only, and the content hash that
// names a base model (base_model_id).
//
// File layout (all integers little-endian):
//
//   offset 0        u64  N            length of the JSON header in bytes
//   offset 8        N bytes           UTF-8 JSON object, padded with spaces to a multiple of 8:
//                                       { "__metadata__": { "key": "value", ... },   (optional,
//                                                                                    strings only)
//                     "<tensor name>": { "dtype": "F32", "shape": [d0, d1, ...],
//                                        "data_offsets": [begin, end] }, ... }
//   offset 8 + N    byte buffer       the tensors' data, each contiguous and row-major
//                                     (C order), at [begin, end) relative to the buffer start.
//
// Invariants checked on read (each error names the file and, where it applies, the tensor):
// N fits in the file; the header is a JSON object; dtype is "F32"; end - begin equals
// 4 * prod(shape); offsets lie inside the buffer, do not overlap, and cover it without holes.
// The writer emits tensors in name order, so equal contents give byte-identical files.
#pragma once

#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace ttvla::policy {

struct Tensor {
  std::vector<int64_t> shape;  // empty: a scalar (one element)
  std::vector<float> data;     // row-major, prod(shape) elements
  size_t numel() const;
};

struct Safetensors {
  std::map<std::string, Tensor> tensors;
  std::map<std::string, std::string> metadata;  // "__metadata__"
};

class SafetensorsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Serialise to / parse from bytes (the LoraDelta message carries these); `source` names the
// input in error messages. Throws SafetensorsError.
std::string to_safetensors_bytes(const Safetensors& st);
Safetensors from_safetensors_bytes(const std::string& bytes, const std::string& source = "<bytes>");

// Files. Throws SafetensorsError naming `path` (I/O failures included).
void save_safetensors(const std::string& path, const Safetensors& st);
Safetensors load_safetensors(const std::string& path);

// Content hash over tensor names, shapes and data bytes, in name order (metadata excluded):
// FNV-1a 64 of, per tensor, name bytes, 0x00, u64 rank, u64 dims..., float32 little-endian
// data; returned as "fnv1a64:" + 16 lower-case hex digits.
std::string content_hash(const std::map<std::string, Tensor>& tensors);

}  // namespace ttvla::policy
