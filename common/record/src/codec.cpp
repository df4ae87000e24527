// The CDR codec of the contract types (fastcdr, as the generated type supports use it), their
// JSON form, the Foxglove camera message and the channel metadata of a recording.
#include "ttvla/record/record.h"

#include <fastcdr/Cdr.h>
#include <fastcdr/FastBuffer.h>
#include <fastcdr/exceptions/Exception.h>
#include <ttvla/common/hash.h>
#include <ttvla/dds/topics.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace ttvla::record {

namespace detail {
extern const char* const kContractIdl;
}

const std::string& contract_idl() {
  static const std::string text = detail::kContractIdl;
  return text;
}

// Foxglove's schemas (foxglove-sdk, schemas/omgidl) with what they include inlined: MCAP schemas
// must be self-contained. Each opens module foxglove with its Time struct.
constexpr const char* kFoxgloveModuleWithTime = R"idl(module foxglove {
struct Time {
  uint32 sec;
  uint32 nsec;
};
)idl";

const std::string& foxglove_raw_image_idl() {
  static const std::string text = std::string(kFoxgloveModuleWithTime) + R"idl(// A raw image
struct RawImage {
  // Timestamp of image
  Time timestamp;
  // Frame of reference for the image
  string frame_id;
  // Image width
  uint32 width;
  // Image height
  uint32 height;
  // Encoding of the raw image data
  string encoding;
  // Byte length of a single row
  uint32 step;
  // Raw image data
  sequence<uint8> data;
};
};
)idl";
  return text;
}

const std::string& foxglove_frame_transforms_idl() {
  // FrameTransforms with FrameTransform, Vector3 and Quaternion.
  static const std::string text = std::string(kFoxgloveModuleWithTime) + R"idl(// A vector in 3D space that represents a direction only
struct Vector3 {
  double x;
  double y;
  double z;
};
// A quaternion representing a rotation in 3D space
struct Quaternion {
  double x;
  double y;
  double z;
  @default(1) double w;
};
// A transform between two reference frames in 3D space
struct FrameTransform {
  // Timestamp of transform
  Time timestamp;
  // Name of the parent frame
  string parent_frame_id;
  // Name of the child frame
  string child_frame_id;
  // Translation component of the transform
  Vector3 translation;
  // Rotation component of the transform
  Quaternion rotation;
};
// An array of FrameTransform messages
struct FrameTransforms {
  // Array of transforms
  sequence<FrameTransform> transforms;
};
};
)idl";
  return text;
}

template <typename T>
bool decode(const uint8_t* bytes, size_t size, T& out, std::string* error) {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  if (size < 4) return fail(std::to_string(size) + " bytes: no room for the CDR encapsulation header");
  if (bytes[0] != 0x00 || bytes[1] > 0x01) return fail("not plain CDR (encapsulation bytes " + std::to_string(bytes[0]) + ", " + std::to_string(bytes[1]) + ")");
  eprosima::fastcdr::FastBuffer buffer(reinterpret_cast<char*>(const_cast<uint8_t*>(bytes)), size);
  eprosima::fastcdr::Cdr cdr(buffer, eprosima::fastcdr::Cdr::DEFAULT_ENDIAN, eprosima::fastcdr::Cdr::DDS_CDR);
  try {
    cdr.read_encapsulation();
    out.deserialize(cdr);
  } catch (const eprosima::fastcdr::exception::Exception& e) {
    return fail(std::string("CDR: ") + e.what());
  }
  return true;
}

template <typename T>
std::vector<uint8_t> encode(const T& sample) {
  std::vector<uint8_t> bytes(4 + T::getCdrSerializedSize(sample));
  eprosima::fastcdr::FastBuffer buffer(reinterpret_cast<char*>(bytes.data()), bytes.size());
  eprosima::fastcdr::Cdr cdr(buffer, eprosima::fastcdr::Cdr::LITTLE_ENDIANNESS, eprosima::fastcdr::Cdr::DDS_CDR);
  cdr.serialize_encapsulation();
  sample.serialize(cdr);
  bytes.resize(cdr.getSerializedDataLength());
  return bytes;
}

#define TTVLA_RECORD_CODEC(Type)                                                                  \
  template bool decode<msg::Type>(const uint8_t*, size_t, msg::Type&, std::string*);            \
  template std::vector<uint8_t> encode<msg::Type>(const msg::Type&);
TTVLA_RECORD_CODEC(Observation)
TTVLA_RECORD_CODEC(Action)
TTVLA_RECORD_CODEC(Progress)
TTVLA_RECORD_CODEC(LoraDelta)
TTVLA_RECORD_CODEC(EpisodeCommand)
TTVLA_RECORD_CODEC(EpisodeStatus)
TTVLA_RECORD_CODEC(SimState)
#undef TTVLA_RECORD_CODEC

namespace {

template <typename Array>
nlohmann::json floats(const Array& values) {
  nlohmann::json out = nlohmann::json::array();
  for (float v : values) out.push_back(std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(std::to_string(v)));
  return out;
}

template <typename Seq>
double l2_norm(const Seq& values) {
  double sum = 0;
  for (float v : values) sum += double(v) * v;
  return std::sqrt(sum);
}

nlohmann::json pose_json(const msg::Pose3d& p) {
  return {{"position", {p.position().x(), p.position().y(), p.position().z()}},
          {"orientation", {p.orientation().w(), p.orientation().x(), p.orientation().y(), p.orientation().z()}}};
}

nlohmann::json bodies_json(const std::vector<msg::BodyState>& bodies) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& b : bodies) out.push_back({{"id", b.id()}, {"pose", pose_json(b.pose())}, {"is_target", b.is_target()}});
  return out;
}

nlohmann::json json_of(const msg::Observation& m) {
  return {{"schema_version", m.schema_version()}, {"episode_id", m.episode_id()}, {"step", m.step()},
          {"stamp_ns", m.stamp_ns()}, {"instruction", m.instruction()}, {"width", m.width()}, {"height", m.height()},
          {"pixels", {{"bytes", m.pixels().size()}, {"hash", fnv1a64_text(fnv1a64(m.pixels().data(), m.pixels().size()))}}},
          {"proprio", floats(m.proprio())}};
}
nlohmann::json json_of(const msg::Action& m) {
  return {{"schema_version", m.schema_version()}, {"episode_id", m.episode_id()}, {"step", m.step()},
          {"tokens", std::vector<int>(m.tokens().begin(), m.tokens().end())}, {"control", floats(m.control())},
          {"logp", m.logp()}, {"adapter_version", m.adapter_version()}, {"latency_us", m.latency_us()},
          {"failure", m.failure()}};
}
nlohmann::json json_of(const msg::Progress& m) {
  return {{"schema_version", m.schema_version()}, {"episode_id", m.episode_id()}, {"step", m.step()},
          {"estimate", m.estimate()}, {"estimator", m.estimator()}, {"latency_us", m.latency_us()}};
}
nlohmann::json json_of(const msg::LoraDelta& m) {
  nlohmann::json tensors = nlohmann::json::array();
  for (const auto& t : m.tensors())
    tensors.push_back({{"name", t.name()}, {"rows", t.rows()}, {"cols", t.cols()}, {"rank", t.rank()}, {"alpha", t.alpha()},
                       {"A_norm", l2_norm(t.A())}, {"B_norm", l2_norm(t.B())},
                       {"A_hash", fnv1a64_text(fnv1a64(t.A().data(), t.A().size() * sizeof(float)))},
                       {"B_hash", fnv1a64_text(fnv1a64(t.B().data(), t.B().size() * sizeof(float)))}});
  return {{"schema_version", m.schema_version()}, {"base_model_id", m.base_model_id()}, {"version", m.version()},
          {"episode_id", m.episode_id()}, {"after_step", m.after_step()}, {"tensors", tensors},
          {"checksum", fnv1a64_text(m.checksum())}};
}
nlohmann::json json_of(const msg::EpisodeCommand& m) {
  return {{"schema_version", m.schema_version()}, {"episode_id", m.episode_id()}, {"suite", m.suite()},
          {"task", m.task()}, {"seed", m.seed()}, {"mode", m.mode() == msg::LOCKSTEP ? "LOCKSTEP" : "REALTIME"},
          {"horizon_steps", m.horizon_steps()}, {"continual", m.continual()},
          {"kind", m.kind() == msg::START ? "START" : "STOP"}};
}
nlohmann::json json_of(const msg::EpisodeStatus& m) {
  static const char* kStates[] = {"PENDING", "RUNNING", "FINISHED", "FAILED"};
  const auto state = static_cast<size_t>(m.state());
  return {{"schema_version", m.schema_version()}, {"episode_id", m.episode_id()}, {"suite", m.suite()},
          {"task", m.task()}, {"seed", m.seed()}, {"state", state < 4 ? kStates[state] : std::to_string(state)},
          {"step", m.step()}, {"success", m.success()}, {"reason", m.reason()}};
}
nlohmann::json json_of(const msg::SimState& m) {
  return {{"schema_version", m.schema_version()}, {"episode_id", m.episode_id()}, {"step", m.step()},
          {"stamp_ns", m.stamp_ns()}, {"ee_pose", pose_json(m.ee_pose())}, {"ee_target_pose", pose_json(m.ee_target_pose())},
          {"gripper_opening_m", m.gripper_opening_m()}, {"gripper_closed", m.gripper_closed()},
          {"object_grasped", m.object_grasped()}, {"staged_progress", m.staged_progress()},
          {"objects", bodies_json(m.objects())}, {"receptacles", bodies_json(m.receptacles())}};
}

template <typename T>
nlohmann::json decode_json(const dds::TopicSpec& spec, const uint8_t* bytes, size_t size) {
  T sample;
  std::string error;
  if (!decode(bytes, size, sample, &error))
    throw std::invalid_argument(std::to_string(size) + " bytes on " + spec.topic + " are no " + spec.type_name + ": " + error);
  return json_of(sample);
}

}  // namespace

nlohmann::json to_json(const dds::TopicSpec& spec, const uint8_t* bytes, size_t size) {
  const std::string& type = spec.type_name;
  if (type == dds::TopicTraits<msg::Observation>::kType) return decode_json<msg::Observation>(spec, bytes, size);
  if (type == dds::TopicTraits<msg::Action>::kType) return decode_json<msg::Action>(spec, bytes, size);
  if (type == dds::TopicTraits<msg::Progress>::kType) return decode_json<msg::Progress>(spec, bytes, size);
  if (type == dds::TopicTraits<msg::LoraDelta>::kType) return decode_json<msg::LoraDelta>(spec, bytes, size);
  if (type == dds::TopicTraits<msg::EpisodeCommand>::kType) return decode_json<msg::EpisodeCommand>(spec, bytes, size);
  if (type == dds::TopicTraits<msg::EpisodeStatus>::kType) return decode_json<msg::EpisodeStatus>(spec, bytes, size);
  if (type == dds::TopicTraits<msg::SimState>::kType) return decode_json<msg::SimState>(spec, bytes, size);
  throw std::invalid_argument("no JSON form for type " + type + " (topic " + spec.topic + ")");
}

bool raw_image_header(const uint8_t* observation_cdr, size_t size, uint64_t stamp_ns, std::vector<uint8_t>& header,
                      const uint8_t** pixels, size_t* pixel_bytes) {
  // Reads the Observation's fields up to its pixels in IDL order (no copy of the frame), then
  // writes RawImage's fields up to its pixels; the pixel sequence is the last field of both.
  uint16_t schema_version = 0;
  uint64_t episode_id = 0, capture_ns = 0;
  uint32_t step = 0, width = 0, height = 0, count = 0;
  std::string instruction;
  try {
    eprosima::fastcdr::FastBuffer in(reinterpret_cast<char*>(const_cast<uint8_t*>(observation_cdr)), size);
    eprosima::fastcdr::Cdr cdr(in, eprosima::fastcdr::Cdr::DEFAULT_ENDIAN, eprosima::fastcdr::Cdr::DDS_CDR);
    cdr.read_encapsulation();
    cdr >> schema_version >> episode_id >> step >> capture_ns >> instruction >> width >> height >> count;
    const auto* first = reinterpret_cast<const uint8_t*>(cdr.getCurrentPosition());
    if (count != uint64_t{width} * height * 3 || count > size - static_cast<size_t>(first - observation_cdr)) return false;
    *pixels = first;
    *pixel_bytes = count;
  } catch (const eprosima::fastcdr::exception::Exception&) {
    return false;
  }
  header.resize(128);  // the fields below take ~56 bytes
  eprosima::fastcdr::FastBuffer buffer(reinterpret_cast<char*>(header.data()), header.size());
  eprosima::fastcdr::Cdr cdr(buffer, eprosima::fastcdr::Cdr::LITTLE_ENDIANNESS, eprosima::fastcdr::Cdr::DDS_CDR);
  cdr.serialize_encapsulation();
  cdr << static_cast<uint32_t>(stamp_ns / 1000000000ULL) << static_cast<uint32_t>(stamp_ns % 1000000000ULL);
  cdr << std::string("camera") << width << height << std::string("rgb8") << width * 3 << count;
  header.resize(cdr.getSerializedDataLength());
  return true;
}

bool frame_transforms_from_sim_state(const uint8_t* sim_state_cdr, size_t size, uint64_t stamp_ns,
                                     std::vector<uint8_t>& out) {
  thread_local msg::SimState s;
  if (!decode(sim_state_cdr, size, s, nullptr)) return false;
  struct Child {
    std::string id;
    const msg::Pose3d* pose;
  };
  std::vector<Child> children = {{"ee", &s.ee_pose()}, {"ee_target", &s.ee_target_pose()}};
  for (const auto& b : s.objects()) children.push_back({"object/" + b.id().to_string(), &b.pose()});
  for (const auto& b : s.receptacles()) children.push_back({"receptacle/" + b.id().to_string(), &b.pose()});
  // A bound on the size: the encapsulation and the sequence length, then per transform 8 bytes
  // of time, two strings (4-byte length, text, NUL; up to 3 bytes of padding before the second
  // length and 7 before the doubles) and 7 doubles.
  size_t bound = 8;
  for (const Child& c : children) bound += 8 + (4 + 6) + 3 + (4 + c.id.size() + 1) + 7 + 56;
  out.resize(bound);
  eprosima::fastcdr::FastBuffer buffer(reinterpret_cast<char*>(out.data()), out.size());
  eprosima::fastcdr::Cdr cdr(buffer, eprosima::fastcdr::Cdr::LITTLE_ENDIANNESS, eprosima::fastcdr::Cdr::DDS_CDR);
  cdr.serialize_encapsulation();
  cdr << static_cast<uint32_t>(children.size());
  const auto sec = static_cast<uint32_t>(stamp_ns / 1000000000ULL), nsec = static_cast<uint32_t>(stamp_ns % 1000000000ULL);
  for (const Child& c : children) {
    const msg::Vec3& p = c.pose->position();
    const msg::Quat& q = c.pose->orientation();
    cdr << sec << nsec << std::string("world") << c.id;
    cdr << p.x() << p.y() << p.z() << q.x() << q.y() << q.z() << q.w();
  }
  out.resize(cdr.getSerializedDataLength());
  return true;
}

bool write_camera_view(mcap::Writer& writer, uint16_t image_channel, uint32_t sequence, uint64_t log_time_ns,
                       uint64_t publish_time_ns, const uint8_t* observation_cdr, size_t size,
                       std::vector<uint8_t>& header_scratch) {
  const uint8_t* pixels = nullptr;
  size_t pixel_bytes = 0;
  if (!raw_image_header(observation_cdr, size, publish_time_ns, header_scratch, &pixels, &pixel_bytes)) return false;
  writer.write(image_channel, sequence, log_time_ns, publish_time_ns, header_scratch.data(), header_scratch.size(),
               pixels, pixel_bytes);
  return true;
}

std::vector<uint8_t> raw_image_from_observation(const uint8_t* observation_cdr, size_t size, uint64_t stamp_ns) {
  std::vector<uint8_t> bytes;
  const uint8_t* pixels = nullptr;
  size_t pixel_bytes = 0;
  if (!raw_image_header(observation_cdr, size, stamp_ns, bytes, &pixels, &pixel_bytes)) return {};
  bytes.insert(bytes.end(), pixels, pixels + pixel_bytes);
  return bytes;
}

std::map<std::string, std::string> channel_metadata(const dds::Participant& participant, const dds::TopicSpec& spec) {
  std::map<std::string, std::string> meta = dds::describe_qos(participant, spec.profile);
  meta["dds_type"] = spec.type_name;
  meta["qos_profile"] = spec.profile;
  meta["partition"] = participant.partition();
  meta["domain_id"] = std::to_string(participant.domain_id());
  return meta;
}

std::vector<dds::TopicSpec> select_topics(const std::vector<std::string>& names) {
  const auto& all = dds::contract_topics();
  if (names.empty()) return all;
  std::vector<dds::TopicSpec> out;
  for (const auto& name : names) {
    const dds::TopicSpec* spec = dds::find_contract_topic(name);
    if (!spec) spec = dds::find_contract_topic("ttvla/" + name);
    if (!spec) {
      std::string known;
      for (const auto& s : all) known += (known.empty() ? "" : ", ") + s.topic.substr(6);
      throw std::invalid_argument("unknown topic '" + name + "' (known: " + known + ", with or without 'ttvla/')");
    }
    bool seen = false;
    for (const auto& s : out) seen |= s.topic == spec->topic;
    if (!seen) out.push_back(*spec);
  }
  return out;
}

}  // namespace ttvla::record
