// Eigen <-> safetensors helpers (see tensor_io.h).
#include "ttvla/policy/tensor_io.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ttvla::policy {

Tensor to_tensor(const Matrix& m) {
  return {{m.rows(), m.cols()}, std::vector<float>(m.data(), m.data() + m.size())};
}
Tensor to_tensor(const Vector& v) { return {{v.size()}, std::vector<float>(v.data(), v.data() + v.size())}; }

const Tensor& expect_tensor(const Safetensors& st, const std::string& name, std::vector<int64_t> shape,
                            const std::string& source) {
  const auto it = st.tensors.find(name);
  if (it == st.tensors.end()) throw std::invalid_argument(source + ": missing tensor '" + name + "'");
  if (it->second.shape != shape) {
    std::string want, got;
    for (int64_t d : shape) want += (want.empty() ? "" : ",") + std::to_string(d);
    for (int64_t d : it->second.shape) got += (got.empty() ? "" : ",") + std::to_string(d);
    throw std::invalid_argument(source + ": tensor '" + name + "' has shape [" + got + "], expected [" + want + "]");
  }
  for (float v : it->second.data)
    if (!std::isfinite(v)) throw std::invalid_argument(source + ": tensor '" + name + "' has a non-finite value");
  return it->second;
}

void copy_into(const Tensor& t, float* dst) { std::copy(t.data.begin(), t.data.end(), dst); }

std::string metadata(const Safetensors& st, const std::string& key, const std::string& source) {
  const auto it = st.metadata.find(key);
  if (it == st.metadata.end()) throw std::invalid_argument(source + ": missing metadata '" + key + "'");
  return it->second;
}

}  // namespace ttvla::policy
