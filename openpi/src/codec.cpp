// The openpi wire format: see codec.h. msgpack-cxx without Boost (MSGPACK_NO_BOOST, set by CMake).
#include "ttvla/openpi/codec.h"

#include <msgpack.hpp>

#include <cmath>
#include <cstring>
#include <sstream>
#include <string_view>

namespace ttvla::openpi {
namespace {

// msgpack's packer writes through write(const char*, size_t).
struct ByteSink {
  std::vector<uint8_t>& out;
  void write(const char* data, size_t size) { out.insert(out.end(), data, data + size); }
};
using Packer = msgpack::packer<ByteSink>;

void pack_bin_key(Packer& p, const char* key) {
  const size_t n = std::strlen(key);
  p.pack_bin(static_cast<uint32_t>(n));
  p.pack_bin_body(key, static_cast<uint32_t>(n));
}

void pack_str(Packer& p, const std::string& s) {
  p.pack_str(static_cast<uint32_t>(s.size()));
  p.pack_str_body(s.data(), static_cast<uint32_t>(s.size()));
}

void pack_array(Packer& p, const ArrayView& a) {
  p.pack_map(4);
  pack_bin_key(p, "__ndarray__");
  p.pack_true();
  pack_bin_key(p, "data");
  p.pack_bin(static_cast<uint32_t>(a.size));
  p.pack_bin_body(reinterpret_cast<const char*>(a.data), static_cast<uint32_t>(a.size));
  pack_bin_key(p, "dtype");
  pack_str(p, a.dtype);
  pack_bin_key(p, "shape");
  p.pack_array(static_cast<uint32_t>(a.shape.size()));
  for (const int64_t d : a.shape) p.pack(d);
}

void pack_array(Packer& p, const Array& a) { pack_array(p, ArrayView{a.dtype, a.shape, a.data.data(), a.data.size()}); }

struct ValuePacker {
  Packer& p;
  void operator()(const Array& a) const { pack_array(p, a); }
  void operator()(const ArrayView& a) const { pack_array(p, a); }
  void operator()(const std::string& s) const { pack_str(p, s); }
  void operator()(double v) const { p.pack_double(v); }
  void operator()(int64_t v) const { p.pack(v); }
  void operator()(const std::vector<double>& v) const { pack_array(p, float64_array(v)); }
  void operator()(const std::vector<int64_t>& v) const {
    Array a{"<i8", {static_cast<int64_t>(v.size())}, std::vector<uint8_t>(v.size() * 8)};
    std::memcpy(a.data.data(), v.data(), a.data.size());
    pack_array(p, a);
  }
};

// The value of `key` in `map`, whose keys are str (a reply's own) or bin (an array's, as
// msgpack_numpy writes them: openpi's decoder does not recognise an array with str keys).
const msgpack::object* find(const msgpack::object& map, const std::string& key,
                            msgpack::type::object_type key_type = msgpack::type::STR) {
  for (uint32_t i = 0; i < map.via.map.size; ++i) {
    const msgpack::object& k = map.via.map.ptr[i].key;
    if (k.type != key_type) continue;
    const char* text = key_type == msgpack::type::STR ? k.via.str.ptr : k.via.bin.ptr;
    const uint32_t size = key_type == msgpack::type::STR ? k.via.str.size : k.via.bin.size;
    if (std::string_view(text, size) == key) return &map.via.map.ptr[i].val;
  }
  return nullptr;
}

msgpack::object_handle unpack(const uint8_t* bytes, size_t size, const char* what) {
  // msgpack-cxx reserves what a container declares before reading its elements: a 5-byte array
  // header can claim 2^32 of them. No container of a valid frame holds more entries than the
  // frame has bytes, and ours nest at most a few levels.
  const auto n = static_cast<std::size_t>(size);
  const msgpack::unpack_limit limit(/*array=*/n, /*map=*/n / 2, /*str=*/n, /*bin=*/n, /*ext=*/0, /*depth=*/16);
  try {
    return msgpack::unpack(reinterpret_cast<const char*>(bytes), size, nullptr, nullptr, limit);
  } catch (const std::exception& e) {
    throw ProtocolError(std::string(what) + " is not msgpack (" + std::to_string(size) + " bytes): " + e.what());
  }
}

double number(const msgpack::object& o, const std::string& what) {
  switch (o.type) {
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64: return o.via.f64;
    case msgpack::type::POSITIVE_INTEGER: return static_cast<double>(o.via.u64);
    case msgpack::type::NEGATIVE_INTEGER: return static_cast<double>(o.via.i64);
    default: throw ProtocolError(what + " is not a number");
  }
}

// The actions array: msgpack_numpy's map, float32 or float64, 1-D or 2-D, finite.
void read_actions(const msgpack::object& o, Reply& r) {
  constexpr auto kBin = msgpack::type::BIN;
  if (o.type != msgpack::type::MAP || !find(o, "__ndarray__", kBin))
    throw ProtocolError("'actions' is not a numpy array (a map with bin keys __ndarray__, data, dtype, shape)");
  const msgpack::object* data = find(o, "data", kBin);
  const msgpack::object* dtype = find(o, "dtype", kBin);
  const msgpack::object* shape = find(o, "shape", kBin);
  if (!data || data->type != msgpack::type::BIN || !dtype || dtype->type != msgpack::type::STR || !shape ||
      shape->type != msgpack::type::ARRAY)
    throw ProtocolError("'actions' lacks data (bin), dtype (str) or shape (array)");
  const std::string type(dtype->via.str.ptr, dtype->via.str.size);
  const size_t item = type == "<f4" ? 4 : type == "<f8" ? 8 : 0;
  if (item == 0) throw ProtocolError("'actions' has dtype '" + type + "', expected <f4 or <f8");
  std::vector<int64_t> dims;
  for (uint32_t i = 0; i < shape->via.array.size; ++i) {
    const msgpack::object& d = shape->via.array.ptr[i];
    if (d.type != msgpack::type::POSITIVE_INTEGER) throw ProtocolError("'actions' shape holds a non-positive-integer");
    dims.push_back(static_cast<int64_t>(d.via.u64));
  }
  if (dims.size() == 1) dims.insert(dims.begin(), 1);
  if (dims.size() != 2 || dims[0] < 1 || dims[1] < 1 || dims[0] > 4096 || dims[1] > 4096)
    throw ProtocolError("'actions' has shape of rank " + std::to_string(dims.size()) +
                        ", expected (chunk, dims) with both in 1..4096");
  r.rows = static_cast<int>(dims[0]);
  r.dims = static_cast<int>(dims[1]);
  const size_t n = static_cast<size_t>(r.rows) * r.dims;
  if (data->via.bin.size != n * item)
    throw ProtocolError("'actions' data has " + std::to_string(data->via.bin.size) + " bytes, shape (" +
                        std::to_string(r.rows) + ", " + std::to_string(r.dims) + ") of " + type + " needs " +
                        std::to_string(n * item));
  r.actions.resize(n);
  for (size_t i = 0; i < n; ++i) {
    if (item == 4) {
      float f;
      std::memcpy(&f, data->via.bin.ptr + 4 * i, 4);
      r.actions[i] = f;
    } else {
      std::memcpy(&r.actions[i], data->via.bin.ptr + 8 * i, 8);
    }
    if (!std::isfinite(r.actions[i]))
      throw ProtocolError("'actions' element " + std::to_string(i) + " is not finite");
  }
}

}  // namespace

Array uint8_array(const uint8_t* bytes, std::vector<int64_t> shape) {
  size_t n = 1;
  for (const int64_t d : shape) n *= static_cast<size_t>(d);
  return {"|u1", std::move(shape), std::vector<uint8_t>(bytes, bytes + n)};
}

Array float64_array(const std::vector<double>& values) {
  Array a{"<f8", {static_cast<int64_t>(values.size())}, std::vector<uint8_t>(values.size() * 8)};
  std::memcpy(a.data.data(), values.data(), a.data.size());
  return a;
}

void encode(const Request& request, std::vector<uint8_t>& out) {
  out.clear();
  ByteSink sink{out};
  Packer p(sink);
  p.pack_map(static_cast<uint32_t>(request.fields.size()));
  for (const auto& [key, value] : request.fields) {
    pack_str(p, key);
    std::visit(ValuePacker{p}, value);
  }
}

Reply decode_reply(const uint8_t* bytes, size_t size) {
  const msgpack::object_handle handle = unpack(bytes, size, "the reply");
  const msgpack::object& root = handle.get();
  if (root.type != msgpack::type::MAP) throw ProtocolError("the reply is not a map");
  const msgpack::object* actions = find(root, "actions");
  if (!actions) throw ProtocolError("the reply has no 'actions'");
  Reply r;
  read_actions(*actions, r);
  if (const msgpack::object* v = find(root, "adapter_version")) {
    if (v->type != msgpack::type::POSITIVE_INTEGER) throw ProtocolError("'adapter_version' is not a non-negative integer");
    r.adapter_version = static_cast<int64_t>(v->via.u64);
  }
  if (const msgpack::object* timing = find(root, "server_timing"); timing && timing->type == msgpack::type::MAP)
    if (const msgpack::object* ms = find(*timing, "infer_ms")) r.server_infer_ms = number(*ms, "'server_timing.infer_ms'");
  return r;
}

std::string decode_metadata(const uint8_t* bytes, size_t size) {
  const msgpack::object_handle handle = unpack(bytes, size, "the metadata frame");
  if (handle.get().type != msgpack::type::MAP) throw ProtocolError("the metadata frame is not a map");
  std::ostringstream text;
  text << handle.get();
  return text.str();
}

}  // namespace ttvla::openpi
