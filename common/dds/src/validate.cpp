// Per-type validators of the topic contract and the LoraDelta checksum.
#include "ttvla/dds/validate.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <string_view>

#include "ttvla/common/hash.h"

namespace ttvla::dds {

namespace {

using Result = std::optional<Rejection>;

Result reject(const char* reason, std::string detail) { return Rejection{reason, std::move(detail)}; }

Result check_schema(uint16_t version) {
  if (version == msg::CURRENT_SCHEMA_VERSION) return std::nullopt;
  return reject(reason::kSchemaVersion, "schema_version = " + std::to_string(version) + ", expected " +
                                            std::to_string(msg::CURRENT_SCHEMA_VERSION) +
                                            (version == 0 ? " (set it, e.g. with ttvla::dds::make_sample<T>())" : ""));
}

// Valid UTF-8 without control characters, at most `max_chars` bytes.
Result check_string(std::string_view field, std::string_view text, size_t max_chars, bool required) {
  if (required && text.empty()) return reject(reason::kMissingField, std::string(field) + " is empty");
  if (text.size() > max_chars)
    return reject(reason::kBadString, std::string(field) + " has " + std::to_string(text.size()) +
                                          " bytes, at most " + std::to_string(max_chars) + " allowed");
  size_t i = 0;
  while (i < text.size()) {
    const auto c = static_cast<unsigned char>(text[i]);
    size_t extra = 0;
    uint32_t code = 0;
    if (c < 0x80) {
      if (c < 0x20 || c == 0x7f) {
        char code_text[8];
        std::snprintf(code_text, sizeof code_text, "0x%02x", c);
        return reject(reason::kBadString, std::string(field) + " contains control character " + code_text +
                                              " at byte " + std::to_string(i));
      }
      ++i;
      continue;
    } else if ((c & 0xe0) == 0xc0) {
      extra = 1;
      code = c & 0x1f;
    } else if ((c & 0xf0) == 0xe0) {
      extra = 2;
      code = c & 0x0f;
    } else if ((c & 0xf8) == 0xf0) {
      extra = 3;
      code = c & 0x07;
    } else {
      return reject(reason::kBadString, std::string(field) + " is not valid UTF-8 at byte " + std::to_string(i));
    }
    if (i + extra >= text.size())
      return reject(reason::kBadString, std::string(field) + " ends inside a UTF-8 sequence");
    for (size_t k = 1; k <= extra; ++k) {
      const auto cc = static_cast<unsigned char>(text[i + k]);
      if ((cc & 0xc0) != 0x80)
        return reject(reason::kBadString, std::string(field) + " is not valid UTF-8 at byte " + std::to_string(i + k));
      code = (code << 6) | (cc & 0x3f);
    }
    const bool overlong = (extra == 1 && code < 0x80) || (extra == 2 && code < 0x800) || (extra == 3 && code < 0x10000);
    if (overlong || code > 0x10ffff || (code >= 0xd800 && code <= 0xdfff))
      return reject(reason::kBadString, std::string(field) + " is not valid UTF-8 at byte " + std::to_string(i));
    i += extra + 1;
  }
  return std::nullopt;
}

template <size_t N>
Result check_fixed(std::string_view field, const eprosima::fastrtps::fixed_string<N>& text, bool required) {
  return check_string(field, std::string_view(text.c_str(), text.size()), N, required);
}

Result check_finite(std::string_view field, double value) {
  if (std::isfinite(value)) return std::nullopt;
  std::ostringstream detail;
  detail << field << " = " << value;
  return reject(reason::kNonFinite, detail.str());
}

template <typename Container>
Result check_all_finite(std::string_view field, const Container& values) {
  size_t index = 0;
  for (const auto v : values) {
    if (!std::isfinite(v)) {
      std::ostringstream detail;
      detail << field << "[" << index << "] = " << v;
      return reject(reason::kNonFinite, detail.str());
    }
    ++index;
  }
  return std::nullopt;
}

Result check_vec(std::string_view field, const msg::Vec3& v) {
  if (auto r = check_finite(std::string(field) + ".x", v.x())) return r;
  if (auto r = check_finite(std::string(field) + ".y", v.y())) return r;
  return check_finite(std::string(field) + ".z", v.z());
}

Result check_pose(std::string_view field, const msg::Pose3d& pose) {
  if (auto r = check_vec(std::string(field) + ".position", pose.position())) return r;
  const msg::Quat& q = pose.orientation();
  const std::string qf = std::string(field) + ".orientation";
  for (const auto& [name, value] : {std::pair{".w", q.w()}, {".x", q.x()}, {".y", q.y()}, {".z", q.z()}})
    if (auto r = check_finite(qf + name, value)) return r;
  const double norm = std::sqrt(q.w() * q.w() + q.x() * q.x() + q.y() * q.y() + q.z() * q.z());
  if (std::abs(norm - 1.0) > kQuaternionNormTolerance) {
    std::ostringstream detail;
    detail << qf << " has norm " << norm << ", expected a unit quaternion";
    return reject(reason::kOutOfRange, detail.str());
  }
  return std::nullopt;
}

Result check_bodies(std::string_view field, const std::vector<msg::BodyState>& bodies, size_t bound) {
  if (bodies.size() > bound)
    return reject(reason::kSequenceBound, std::string(field) + " has " + std::to_string(bodies.size()) +
                                              " elements, at most " + std::to_string(bound));
  for (size_t i = 0; i < bodies.size(); ++i) {
    const std::string item = std::string(field) + "[" + std::to_string(i) + "]";
    if (auto r = check_fixed(item + ".id", bodies[i].id(), true)) return r;
    if (auto r = check_pose(item + ".pose", bodies[i].pose())) return r;
  }
  return std::nullopt;
}

// FNV-1a 64 (common/hash.h) over fields in a fixed byte order.
class Fnv1a {
 public:
  void bytes(const void* data, size_t size) { hash_ = fnv1a64(data, size, hash_); }
  template <typename I>
  void integer(I value) {
    unsigned char le[sizeof(I)];
    for (size_t i = 0; i < sizeof(I); ++i) le[i] = static_cast<unsigned char>(static_cast<uint64_t>(value) >> (8 * i));
    bytes(le, sizeof le);
  }
  void real(float value) {
    uint32_t bits;
    std::memcpy(&bits, &value, sizeof bits);
    integer(bits);
  }
  void text(const std::string& s) {
    integer(static_cast<uint64_t>(s.size()));
    bytes(s.data(), s.size());
  }
  void reals(const std::vector<float>& values) {
    integer(static_cast<uint64_t>(values.size()));
    // Little-endian hosts hash the floats' memory directly (the common case, and 4x faster).
    if constexpr (__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__) {
      bytes(values.data(), values.size() * sizeof(float));
    } else {
      for (const float v : values) real(v);
    }
  }
  uint64_t value() const { return hash_; }

 private:
  uint64_t hash_ = kFnv1a64Offset;
};

}  // namespace

std::optional<Rejection> validate(const msg::Observation& s) {
  if (auto r = check_schema(s.schema_version())) return r;
  if (s.width() == 0 || s.height() == 0 || s.width() > msg::MAX_IMAGE_WIDTH || s.height() > msg::MAX_IMAGE_HEIGHT)
    return reject(reason::kImageSize, "image is " + std::to_string(s.width()) + "x" + std::to_string(s.height()) +
                                          ", expected 1..." + std::to_string(msg::MAX_IMAGE_WIDTH) + " x 1..." +
                                          std::to_string(msg::MAX_IMAGE_HEIGHT));
  const uint64_t expected = uint64_t{s.width()} * s.height() * 3;
  if (s.pixels().size() != expected)
    return reject(reason::kPixelCount, "pixels.size() = " + std::to_string(s.pixels().size()) + ", expected " +
                                           std::to_string(s.width()) + "*" + std::to_string(s.height()) +
                                           "*3 = " + std::to_string(expected));
  if (auto r = check_fixed("instruction", s.instruction(), false)) return r;
  return check_all_finite("proprio", s.proprio());
}

std::optional<Rejection> validate(const msg::Action& s) {
  if (auto r = check_schema(s.schema_version())) return r;
  if (auto r = check_all_finite("control", s.control())) return r;
  if (auto r = check_finite("logp", s.logp())) return r;
  // A log-probability of a discrete choice is <= 0 (a little slack for float rounding).
  if (s.logp() > 1e-4f) return reject(reason::kOutOfRange, "logp = " + std::to_string(s.logp()) + ", expected <= 0");
  return check_fixed("failure", s.failure(), false);
}

std::optional<Rejection> validate(const msg::Progress& s) {
  if (auto r = check_schema(s.schema_version())) return r;
  if (auto r = check_finite("estimate", s.estimate())) return r;
  if (s.estimate() < 0.0f || s.estimate() > 1.0f)
    return reject(reason::kOutOfRange, "estimate = " + std::to_string(s.estimate()) + ", expected [0, 1]");
  return check_fixed("estimator", s.estimator(), true);
}

std::optional<Rejection> validate(const msg::LoraDelta& s) {
  if (auto r = check_schema(s.schema_version())) return r;
  if (auto r = check_string("base_model_id", s.base_model_id(), 256, true)) return r;
  if (s.tensors().size() > kMaxLoraTensors)
    return reject(reason::kSequenceBound, "tensors has " + std::to_string(s.tensors().size()) + " elements, at most " +
                                              std::to_string(kMaxLoraTensors));
  uint64_t floats = 0;
  for (size_t i = 0; i < s.tensors().size(); ++i) {
    const msg::LoraTensor& t = s.tensors()[i];
    const std::string item = "tensors[" + std::to_string(i) + "]";
    if (auto r = check_string(item + ".name", t.name(), kMaxLoraNameChars, true)) return r;
    if (t.rows() == 0 || t.cols() == 0 || t.rows() > kMaxLoraDim || t.cols() > kMaxLoraDim)
      return reject(reason::kTensorShape, item + " (" + t.name() + ") is " + std::to_string(t.rows()) + "x" +
                                              std::to_string(t.cols()) + ", expected 1..." + std::to_string(kMaxLoraDim));
    if (t.rank() == 0 || t.rank() > kMaxLoraRank)
      return reject(reason::kTensorShape, item + " (" + t.name() + ") has rank " + std::to_string(t.rank()) +
                                              ", expected 1..." + std::to_string(kMaxLoraRank));
    const uint64_t a_size = uint64_t{t.rank()} * t.cols();
    const uint64_t b_size = uint64_t{t.rows()} * t.rank();
    if (t.A().size() != a_size)
      return reject(reason::kTensorShape, item + " (" + t.name() + ") A.size() = " + std::to_string(t.A().size()) +
                                              ", expected rank*cols = " + std::to_string(a_size));
    if (t.B().size() != b_size)
      return reject(reason::kTensorShape, item + " (" + t.name() + ") B.size() = " + std::to_string(t.B().size()) +
                                              ", expected rows*rank = " + std::to_string(b_size));
    floats += a_size + b_size;
    if (floats > kMaxLoraFloats)
      return reject(reason::kSequenceBound, "the adapter has more than " + std::to_string(kMaxLoraFloats) + " parameters");
    if (auto r = check_finite(item + ".alpha", t.alpha())) return r;
    if (auto r = check_all_finite(item + ".A", t.A())) return r;
    if (auto r = check_all_finite(item + ".B", t.B())) return r;
  }
  const uint64_t expected = lora_checksum(s);
  if (s.checksum() != expected) {
    std::ostringstream detail;
    detail << "checksum = 0x" << std::hex << s.checksum() << ", computed 0x" << expected
           << " (the writer must call ttvla::dds::seal() after filling the adapter)";
    return reject(reason::kChecksum, detail.str());
  }
  return std::nullopt;
}

std::optional<Rejection> validate(const msg::EpisodeCommand& s) {
  if (auto r = check_schema(s.schema_version())) return r;
  if (s.mode() != msg::LOCKSTEP && s.mode() != msg::REALTIME)
    return reject(reason::kBadEnum, "mode = " + std::to_string(static_cast<uint32_t>(s.mode())));
  if (s.kind() != msg::START && s.kind() != msg::STOP)
    return reject(reason::kBadEnum, "kind = " + std::to_string(static_cast<uint32_t>(s.kind())));
  const bool start = s.kind() == msg::START;
  if (auto r = check_fixed("suite", s.suite(), false)) return r;
  if (auto r = check_fixed("task", s.task(), start)) return r;
  if (start && s.horizon_steps() == 0) return reject(reason::kOutOfRange, "horizon_steps = 0 in a START command");
  return std::nullopt;
}

std::optional<Rejection> validate(const msg::EpisodeStatus& s) {
  if (auto r = check_schema(s.schema_version())) return r;
  const auto state = s.state();
  if (state != msg::PENDING && state != msg::RUNNING && state != msg::FINISHED && state != msg::FAILED)
    return reject(reason::kBadEnum, "state = " + std::to_string(static_cast<uint32_t>(state)));
  if (auto r = check_fixed("suite", s.suite(), false)) return r;
  if (auto r = check_fixed("task", s.task(), false)) return r;
  return check_fixed("reason", s.reason(), false);
}

std::optional<Rejection> validate(const msg::SimState& s) {
  if (auto r = check_schema(s.schema_version())) return r;
  if (auto r = check_pose("ee_pose", s.ee_pose())) return r;
  if (auto r = check_pose("ee_target_pose", s.ee_target_pose())) return r;
  if (auto r = check_finite("gripper_opening_m", s.gripper_opening_m())) return r;
  if (s.gripper_opening_m() < -1e-3 || s.gripper_opening_m() > 1.0)
    return reject(reason::kOutOfRange, "gripper_opening_m = " + std::to_string(s.gripper_opening_m()) +
                                           ", expected [0, 1] m");
  if (auto r = check_finite("staged_progress", s.staged_progress())) return r;
  if (s.staged_progress() < 0.0f || s.staged_progress() > 1.0f)
    return reject(reason::kOutOfRange, "staged_progress = " + std::to_string(s.staged_progress()) + ", expected [0, 1]");
  if (auto r = check_bodies("objects", s.objects(), msg::MAX_SIM_OBJECTS)) return r;
  return check_bodies("receptacles", s.receptacles(), msg::MAX_SIM_RECEPTACLES);
}

uint64_t lora_checksum(const msg::LoraDelta& d) {
  Fnv1a h;
  h.integer(d.schema_version());
  h.text(d.base_model_id());
  h.integer(d.version());
  h.integer(d.episode_id());
  h.integer(d.after_step());
  h.integer(static_cast<uint64_t>(d.tensors().size()));
  for (const msg::LoraTensor& t : d.tensors()) {
    h.text(t.name());
    h.integer(t.rows());
    h.integer(t.cols());
    h.integer(t.rank());
    h.real(t.alpha());
    h.reals(t.A());
    h.reals(t.B());
  }
  return h.value();
}

}  // namespace ttvla::dds
