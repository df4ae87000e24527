// Eigen <-> safetensors helpers shared by the models' weight files: copies out, and checked
// copies in (name, shape and finiteness validated, errors naming the file).
#pragma once

#include <string>
#include <vector>

#include "ttvla/policy/lora_linear.h"
#include "ttvla/policy/safetensors.h"

namespace ttvla::policy {

Tensor to_tensor(const Matrix& m);
Tensor to_tensor(const Vector& v);
// The tensor `name` of `st`, which must have `shape` and finite values; otherwise
// std::invalid_argument naming `source`, the tensor and what is wrong.
const Tensor& expect_tensor(const Safetensors& st, const std::string& name, std::vector<int64_t> shape,
                            const std::string& source);
void copy_into(const Tensor& t, float* dst);
// The metadata value `key`; std::invalid_argument naming `source` when it is missing.
std::string metadata(const Safetensors& st, const std::string& key, const std::string& source);

}  // namespace ttvla::policy
