// The openpi policy-server wire format (docs/POLICY.md, "openpi"): msgpack maps whose numpy
// arrays are encoded as openpi's msgpack_numpy does it. An array is a map of four entries whose
// keys are msgpack *bin* (not str): "__ndarray__" -> true, "data" -> bin (the C-order bytes),
// "dtype" -> str (numpy's dtype.str: "|u1", "<f4", "<f8"), "shape" -> array of ints. Top-level
// keys are str. No DDS, no sockets: bytes in, bytes out.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

namespace ttvla::openpi {

// A reply or metadata frame that does not follow the format; the message says what was wrong.
class ProtocolError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A numpy array as msgpack_numpy carries it.
struct Array {
  std::string dtype;           // numpy dtype.str
  std::vector<int64_t> shape;  // C order
  std::vector<uint8_t> data;   // prod(shape) * itemsize bytes
};
Array uint8_array(const uint8_t* bytes, std::vector<int64_t> shape);  // "|u1"
Array float64_array(const std::vector<double>& values);               // "<f8", shape (n,)

// An array whose bytes the caller keeps alive until encode() returns (a frame is not copied).
struct ArrayView {
  std::string dtype;
  std::vector<int64_t> shape;
  const uint8_t* data = nullptr;
  size_t size = 0;
};

// One request: a map with str keys, written in this order.
struct Request {
  using Value =
      std::variant<Array, ArrayView, std::string, double, int64_t, std::vector<double>, std::vector<int64_t>>;
  std::vector<std::pair<std::string, Value>> fields;
  void add(std::string key, Value value) { fields.emplace_back(std::move(key), std::move(value)); }
};
// Encodes into `out` (cleared first; its capacity is kept from call to call).
void encode(const Request& request, std::vector<uint8_t>& out);

// What ttvla reads of an infer reply: "actions" (required), and the documented extras.
struct Reply {
  int rows = 0, dims = 0;           // actions' shape: (rows, dims), or (1, dims) for a 1-D array
  std::vector<double> actions;      // rows * dims, row-major, finite
  std::optional<int64_t> adapter_version;  // "adapter_version": a server-side learner's update count
  std::optional<double> server_infer_ms;   // "server_timing"."infer_ms"
};
Reply decode_reply(const uint8_t* bytes, size_t size);

// The metadata frame the server sends first: must be a map. Returns it as JSON-like text for logs.
std::string decode_metadata(const uint8_t* bytes, size_t size);

}  // namespace ttvla::openpi
