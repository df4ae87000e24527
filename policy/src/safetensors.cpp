// safetensors reader/writer with boundary validation (see the header for the byte layout).
#include "ttvla/policy/safetensors.h"

#include <algorithm>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ttvla/common/hash.h"

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "safetensors I/O assumes a little-endian host");

namespace ttvla::policy {

size_t Tensor::numel() const {
  size_t n = 1;
  for (int64_t d : shape) n *= static_cast<size_t>(d);
  return n;
}

namespace {

[[noreturn]] void fail(const std::string& source, const std::string& what) {
  throw SafetensorsError(source + ": " + what);
}

// The writer's invariants, checked before anything is serialised.
void check_tensor(const std::string& name, const Tensor& t) {
  for (int64_t d : t.shape)
    if (d < 0) throw SafetensorsError("tensor '" + name + "': negative dimension");
  if (t.numel() != t.data.size())
    throw SafetensorsError("tensor '" + name + "': shape has " + std::to_string(t.numel()) + " elements, data " +
                           std::to_string(t.data.size()));
  if (name.empty() || name == "__metadata__") throw SafetensorsError("invalid tensor name '" + name + "'");
}

}  // namespace

std::string to_safetensors_bytes(const Safetensors& st) {
  nlohmann::json header = nlohmann::json::object();
  if (!st.metadata.empty()) header["__metadata__"] = st.metadata;
  size_t offset = 0;
  for (const auto& [name, t] : st.tensors) {
    check_tensor(name, t);
    const size_t bytes = t.data.size() * sizeof(float);
    header[name] = {{"dtype", "F32"}, {"shape", t.shape}, {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
  }
  std::string json = header.dump();
  json.append((8 - json.size() % 8) % 8, ' ');
  std::string out;
  out.reserve(8 + json.size() + offset);
  const uint64_t n = json.size();
  out.append(reinterpret_cast<const char*>(&n), 8);
  out += json;
  for (const auto& [name, t] : st.tensors)
    out.append(reinterpret_cast<const char*>(t.data.data()), t.data.size() * sizeof(float));
  return out;
}

Safetensors from_safetensors_bytes(const std::string& bytes, const std::string& source) {
  if (bytes.size() < 8) fail(source, "shorter than the 8-byte header length (" + std::to_string(bytes.size()) + " bytes)");
  uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  if (n > bytes.size() - 8)
    fail(source, "header length " + std::to_string(n) + " exceeds the file (" + std::to_string(bytes.size()) + " bytes)");
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(bytes.begin() + 8, bytes.begin() + 8 + static_cast<std::ptrdiff_t>(n));
  } catch (const nlohmann::json::exception& e) {
    fail(source, std::string("header is not valid JSON: ") + e.what());
  }
  if (!header.is_object()) fail(source, "header is not a JSON object");

  const size_t buffer_size = bytes.size() - 8 - n;
  const char* buffer = bytes.data() + 8 + n;
  Safetensors st;
  struct Span {
    size_t begin, end;
    std::string name;
  };
  std::vector<Span> spans;
  for (const auto& [name, entry] : header.items()) {
    if (name == "__metadata__") {
      if (!entry.is_object()) fail(source, "__metadata__ is not an object");
      for (const auto& [key, value] : entry.items()) {
        if (!value.is_string()) fail(source, "__metadata__ '" + key + "' is not a string");
        st.metadata[key] = value.get<std::string>();
      }
      continue;
    }
    const std::string where = "tensor '" + name + "': ";
    if (!entry.is_object() || !entry.contains("dtype") || !entry.contains("shape") || !entry.contains("data_offsets"))
      fail(source, where + "needs dtype, shape and data_offsets");
    if (!entry.at("dtype").is_string()) fail(source, where + "dtype is not a string");
    const std::string dtype = entry.at("dtype").get<std::string>();
    if (dtype != "F32") fail(source, where + "unsupported dtype '" + dtype + "' (only F32)");
    Tensor t;
    const auto& shape = entry.at("shape");
    if (!shape.is_array()) fail(source, where + "shape is not an array");
    for (const auto& d : shape) {
      if (!d.is_number_unsigned()) fail(source, where + "shape has a non-integer or negative dimension");
      t.shape.push_back(d.get<int64_t>());
    }
    const auto& offsets = entry.at("data_offsets");
    if (!offsets.is_array() || offsets.size() != 2 || !offsets[0].is_number_unsigned() ||
        !offsets[1].is_number_unsigned())
      fail(source, where + "data_offsets is not [begin, end]");
    const uint64_t begin = offsets[0].get<uint64_t>(), end = offsets[1].get<uint64_t>();
    if (begin > end || end > buffer_size)
      fail(source, where + "data_offsets [" + std::to_string(begin) + ", " + std::to_string(end) +
                       "] out of range (buffer " + std::to_string(buffer_size) + " bytes)");
    // Checked without overflow: numel * 4 must equal end - begin.
    uint64_t numel = 1;
    for (int64_t d : t.shape) {
      if (d != 0 && numel > (end - begin) / static_cast<uint64_t>(d)) fail(source, where + "shape does not match data size");
      numel *= static_cast<uint64_t>(d);
    }
    if (numel * sizeof(float) != end - begin)
      fail(source, where + "shape has " + std::to_string(numel) + " elements but data_offsets span " +
                       std::to_string(end - begin) + " bytes");
    t.data.resize(numel);
    if (numel) std::memcpy(t.data.data(), buffer + begin, end - begin);
    spans.push_back({begin, end, name});
    st.tensors.emplace(name, std::move(t));
  }
  std::sort(spans.begin(), spans.end(), [](const Span& a, const Span& b) {
    return a.begin != b.begin ? a.begin < b.begin : a.end < b.end;
  });
  size_t covered = 0;
  for (const Span& s : spans) {
    if (s.begin < covered) fail(source, "tensor '" + s.name + "': data_offsets overlap another tensor");
    if (s.begin > covered) fail(source, "tensor '" + s.name + "': hole in the byte buffer before its data");
    covered = s.end;
  }
  if (covered != buffer_size)
    fail(source, std::to_string(buffer_size - covered) + " trailing bytes after the last tensor");
  return st;
}

void save_safetensors(const std::string& path, const Safetensors& st) {
  std::string bytes;
  try {
    bytes = to_safetensors_bytes(st);
  } catch (const SafetensorsError& e) {
    fail(path, e.what());
  }
  // Write to a temporary and rename, so a reader never sees a half-written file.
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) fail(path, "cannot open " + tmp + " for writing");
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) fail(path, "write failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) fail(path, "cannot rename " + tmp);
}

Safetensors load_safetensors(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) fail(path, "read failed");
  return from_safetensors_bytes(ss.str(), path);
}

std::string content_hash(const std::map<std::string, Tensor>& tensors) {
  uint64_t h = kFnv1a64Offset;
  auto feed = [&h](const void* data, size_t size) { h = fnv1a64(data, size, h); };
  for (const auto& [name, t] : tensors) {
    feed(name.data(), name.size());
    const unsigned char zero = 0;
    feed(&zero, 1);
    const uint64_t rank = t.shape.size();
    feed(&rank, 8);
    for (int64_t d : t.shape) {
      const uint64_t u = static_cast<uint64_t>(d);
      feed(&u, 8);
    }
    feed(t.data.data(), t.data.size() * sizeof(float));
  }
  return fnv1a64_text(h);
}

}  // namespace ttvla::policy
