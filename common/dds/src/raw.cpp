// Untyped endpoints (serialized CDR bytes under the contract's type names) and discovery listing.
#include "ttvla/dds/raw.h"

#include "participant_impl.h"
#include "ttvla/dds/network.h"

#include <fastdds/dds/core/status/PublicationMatchedStatus.hpp>
#include <fastdds/dds/core/status/SubscriptionMatchedStatus.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastdds/rtps/attributes/ServerAttributes.h>
#include <fastdds/rtps/builtin/data/ParticipantProxyData.h>
#include <fastdds/rtps/builtin/data/ReaderProxyData.h>
#include <fastdds/rtps/builtin/data/WriterProxyData.h>
#include <spdlog/spdlog.h>
#include <ttvla/msg/ttvlaPubSubTypes.h>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <map>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace ttvla::dds {

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::SerializedPayload_t;
using eprosima::fastrtps::types::ReturnCode_t;

namespace {

template <typename PubSubType>
TopicSpec spec_of(const char* topic, const char* profile) {
  PubSubType type;
  return TopicSpec{topic, type.getName(), profile, type.m_typeSize, type.is_bounded()};
}

// The serialized form of one sample. Data of the raw type support below.
using RawBytes = std::vector<uint8_t>;

// A type support that moves bytes in and out of payloads without looking at them. It takes the
// contract type's name (so it matches the typed endpoints) and its bound (so the writer's
// pool is sized the same way).
class RawTypeSupport : public fdds::TopicDataType {
 public:
  explicit RawTypeSupport(const TopicSpec& spec) : bounded_(spec.bounded) {
    setName(spec.type_name.c_str());
    m_typeSize = spec.max_serialized_bytes;
    m_isGetKeyDefined = false;
  }

  bool serialize(void* data, SerializedPayload_t* payload) override {
    const auto& bytes = *static_cast<const RawBytes*>(data);
    // Unbounded types (LoraDelta) may outgrow the pool's initial size; the pool reallocates.
    if (bytes.size() > payload->max_size) payload->reserve(static_cast<uint32_t>(bytes.size()));
    if (bytes.size() > payload->max_size) return false;
    std::memcpy(payload->data, bytes.data(), bytes.size());
    payload->length = static_cast<uint32_t>(bytes.size());
    // Byte 1 of the encapsulation header says the endianness (RawWriter::write checked it).
    payload->encapsulation = bytes[1] == 0x01 ? CDR_LE : CDR_BE;
    return true;
  }

  bool deserialize(SerializedPayload_t* payload, void* data) override {
    auto& bytes = *static_cast<RawBytes*>(data);
    bytes.assign(payload->data, payload->data + payload->length);
    return true;
  }

  std::function<uint32_t()> getSerializedSizeProvider(void* data) override {
    const size_t size = static_cast<const RawBytes*>(data)->size();
    return [size] { return static_cast<uint32_t>(size); };
  }

  void* createData() override { return new RawBytes(); }
  void deleteData(void* data) override { delete static_cast<RawBytes*>(data); }
  bool getKey(void*, eprosima::fastrtps::rtps::InstanceHandle_t*, bool) override { return false; }
  bool is_bounded() const override { return bounded_; }

 private:
  bool bounded_;
};

int64_t to_ns(const eprosima::fastrtps::rtps::Time_t& t) { return static_cast<int64_t>(t.to_ns()); }

template <typename CountFn>
bool poll_until(CountFn current, size_t count, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (current() < count) {
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

}  // namespace

const std::vector<TopicSpec>& contract_topics() {
  static const std::vector<TopicSpec> specs = {
      spec_of<msg::ObservationPubSubType>(topic::kObservation, profile::kObservationLockstep),
      spec_of<msg::ActionPubSubType>(topic::kAction, profile::kAction),
      spec_of<msg::ProgressPubSubType>(topic::kProgress, profile::kProgress),
      spec_of<msg::LoraDeltaPubSubType>(topic::kLoraDelta, profile::kLoraDelta),
      spec_of<msg::EpisodeCommandPubSubType>(topic::kEpisodeCommand, profile::kEpisodeCommand),
      spec_of<msg::EpisodeStatusPubSubType>(topic::kEpisodeStatus, profile::kEpisodeStatus),
      spec_of<msg::SimStatePubSubType>(topic::kSimState, profile::kSimState),
  };
  return specs;
}

const TopicSpec* find_contract_topic(const std::string& topic) {
  for (const auto& spec : contract_topics())
    if (spec.topic == topic) return &spec;
  return nullptr;
}

// ---------------------------------------------------------------------------------------------
// RawReader

struct RawReader::Impl : public fdds::DataReaderListener {
  std::shared_ptr<Participant::Impl> participant;
  fdds::DataReader* reader = nullptr;
  TopicSpec spec;
  Callback callback;
  RawBytes scratch;
  std::atomic<uint64_t> received{0};
  std::mutex callback_mutex;
  bool closing = false;

  // Takes from the DataReader it is given, not `reader`: a writer's history (transient local) can
  // arrive before create_datareader() has returned and set `reader` (a data race ThreadSanitizer
  // found in the record tests; `reader` could still be null there).
  void on_data_available(fdds::DataReader* from) override {
    std::lock_guard<std::mutex> lock(callback_mutex);
    if (closing) return;
    fdds::SampleInfo info;
    while (from->take_next_sample(&scratch, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      ++received;
      RawSample sample{scratch.data(), scratch.size(), to_ns(info.source_timestamp), to_ns(info.reception_timestamp),
                       info.sample_identity.sequence_number().to64long(), &scratch};
      try {
        callback(sample);
      } catch (const std::exception& e) {
        spdlog::error("RawReader<{}>: the sample callback threw: {}", spec.topic, e.what());
      }
    }
  }
};

RawReader::RawReader(Participant& participant, const TopicSpec& spec, Callback callback, const std::string& profile)
    : impl_(std::make_unique<Impl>()) {
  if (!callback) throw std::invalid_argument("RawReader<" + spec.topic + ">: no callback");
  impl_->participant = participant.impl();
  impl_->spec = spec;
  impl_->callback = std::move(callback);
  const std::string profile_name = profile.empty() ? spec.profile : profile;
  fdds::Topic* topic = impl_->participant->topic(spec.topic, fdds::TypeSupport(new RawTypeSupport(spec)));
  fdds::DataReaderQos qos;
  if (impl_->participant->subscriber->get_datareader_qos_from_profile(profile_name, qos) != ReturnCode_t::RETCODE_OK)
    throw DdsError("data_reader profile '" + profile_name + "' (topic " + spec.topic + ") not found in the profiles file");
  // Data sharing hands out the writer's typed memory; raw readers need the serialized form.
  qos.data_sharing().off();
  impl_->reader = impl_->participant->subscriber->create_datareader(topic, qos, impl_.get(),
                                                                    fdds::StatusMask::data_available());
  if (!impl_->reader) throw DdsError("cannot create the raw reader of " + spec.topic + " with profile '" + profile_name + "'");
}

RawReader::~RawReader() {
  if (!impl_ || !impl_->reader) return;
  {
    std::lock_guard<std::mutex> lock(impl_->callback_mutex);
    impl_->closing = true;
  }
  impl_->reader->set_listener(nullptr);
  if (impl_->participant->subscriber->delete_datareader(impl_->reader) != ReturnCode_t::RETCODE_OK)
    spdlog::warn("dds: could not delete the raw reader of {}", impl_->spec.topic);
}

size_t RawReader::matched() const {
  fdds::SubscriptionMatchedStatus status;
  if (impl_->reader->get_subscription_matched_status(status) != ReturnCode_t::RETCODE_OK) return 0;
  return static_cast<size_t>(std::max(0, status.current_count));
}
uint64_t RawReader::received() const { return impl_->received.load(); }
uint64_t RawReader::lost() const {
  fdds::SampleLostStatus status;
  if (impl_->reader->get_sample_lost_status(status) != ReturnCode_t::RETCODE_OK) return 0;
  return static_cast<uint64_t>(std::max(0, status.total_count));
}
const TopicSpec& RawReader::spec() const { return impl_->spec; }

// ---------------------------------------------------------------------------------------------
// RawWriter

struct RawWriter::Impl {
  std::shared_ptr<Participant::Impl> participant;
  fdds::DataWriter* writer = nullptr;
  TopicSpec spec;
  RawBytes sample;
  std::mutex mutex;
  std::atomic<uint64_t> written{0};
};

RawWriter::RawWriter(Participant& participant, const TopicSpec& spec, const std::string& profile)
    : impl_(std::make_unique<Impl>()) {
  impl_->participant = participant.impl();
  impl_->spec = spec;
  const std::string profile_name = profile.empty() ? spec.profile : profile;
  fdds::Topic* topic = impl_->participant->topic(spec.topic, fdds::TypeSupport(new RawTypeSupport(spec)));
  fdds::DataWriterQos qos;
  if (impl_->participant->publisher->get_datawriter_qos_from_profile(profile_name, qos) != ReturnCode_t::RETCODE_OK)
    throw DdsError("data_writer profile '" + profile_name + "' (topic " + spec.topic + ") not found in the profiles file");
  qos.data_sharing().off();
  // Readers acknowledge on the writer's heartbeat: a short period makes wait_for_acknowledgments
  // (the pacing of a fast replay) return within milliseconds instead of the default 3 s. The
  // periodic heartbeat only runs while samples are unacknowledged.
  qos.reliable_writer_qos().times.heartbeatPeriod = eprosima::fastrtps::Duration_t(0, 2'000'000);
  impl_->writer = impl_->participant->publisher->create_datawriter(topic, qos);
  if (!impl_->writer) throw DdsError("cannot create the raw writer of " + spec.topic + " with profile '" + profile_name + "'");
}

RawWriter::~RawWriter() {
  if (impl_ && impl_->writer && impl_->participant->publisher->delete_datawriter(impl_->writer) != ReturnCode_t::RETCODE_OK)
    spdlog::warn("dds: could not delete the raw writer of {}", impl_->spec.topic);
}

bool RawWriter::write(const uint8_t* bytes, size_t size) {
  const std::string where = "RawWriter<" + impl_->spec.topic + ">: ";
  if (size < 4) throw std::invalid_argument(where + std::to_string(size) + " bytes cannot hold a CDR encapsulation header");
  // Plain CDR (0x0000 big endian, 0x0001 little endian) is what Fast DDS 2.x writes.
  if (bytes[0] != 0x00 || bytes[1] > 0x01)
    throw std::invalid_argument(where + "unknown CDR encapsulation 0x" +
                                [&] {
                                  std::ostringstream hex;
                                  hex << std::hex << int(bytes[0]) << int(bytes[1]);
                                  return hex.str();
                                }());
  if (impl_->spec.bounded && size > impl_->spec.max_serialized_bytes)
    throw std::invalid_argument(where + std::to_string(size) + " bytes exceed the bound of " + impl_->spec.type_name +
                                " (" + std::to_string(impl_->spec.max_serialized_bytes) + ")");
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->sample.assign(bytes, bytes + size);
  if (!impl_->writer->write(&impl_->sample)) return false;
  ++impl_->written;
  return true;
}

bool RawWriter::wait_for_acknowledgments(std::chrono::milliseconds timeout) {
  const auto ms = timeout.count();
  return impl_->writer->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(
             static_cast<int32_t>(ms / 1000), static_cast<uint32_t>((ms % 1000) * 1000000))) == ReturnCode_t::RETCODE_OK;
}

bool RawWriter::wait_for_matched(size_t count, std::chrono::milliseconds timeout) const {
  return poll_until([this] { return matched(); }, count, timeout);
}

size_t RawWriter::matched() const {
  fdds::PublicationMatchedStatus status;
  if (impl_->writer->get_publication_matched_status(status) != ReturnCode_t::RETCODE_OK) return 0;
  return static_cast<size_t>(std::max(0, status.current_count));
}
uint64_t RawWriter::written() const { return impl_->written.load(); }
const TopicSpec& RawWriter::spec() const { return impl_->spec; }

std::map<std::string, std::string> describe_qos(const Participant& participant, const std::string& profile) {
  fdds::DataReaderQos qos;
  if (participant.impl()->subscriber->get_datareader_qos_from_profile(profile, qos) != ReturnCode_t::RETCODE_OK)
    throw DdsError("data_reader profile '" + profile + "' not found in the profiles file");
  return {
      {"reliability", qos.reliability().kind == fdds::RELIABLE_RELIABILITY_QOS ? "reliable" : "best_effort"},
      {"durability", qos.durability().kind == fdds::TRANSIENT_LOCAL_DURABILITY_QOS ? "transient_local" : "volatile"},
      {"history", qos.history().kind == fdds::KEEP_ALL_HISTORY_QOS ? "keep_all" : "keep_last"},
      {"history_depth", std::to_string(qos.history().depth)},
  };
}

// ---------------------------------------------------------------------------------------------
// Discovery

namespace {

std::string guid_prefix_text(const eprosima::fastrtps::rtps::GuidPrefix_t& prefix) {
  std::ostringstream out;
  for (size_t i = 0; i < prefix.size; ++i) {
    if (i) out << '.';
    out << std::hex << (prefix.value[i] < 16 ? "0" : "") << static_cast<int>(prefix.value[i]);
  }
  return out.str();
}

class DiscoveryListener : public fdds::DomainParticipantListener {
 public:
  void on_participant_discovery(fdds::DomainParticipant*, eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    std::lock_guard<std::mutex> lock(mutex_);
    names_[guid_prefix_text(info.info.m_guid.guidPrefix)] = info.info.m_participantName.to_string();
  }
  void on_publisher_discovery(fdds::DomainParticipant*, eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::WriterDiscoveryInfo::DISCOVERED_WRITER) return;
    const auto& data = info.info;
    add(data.guid(), data.topicName().to_string(), data.typeName().to_string(), true, data.m_qos.m_partition.names(),
        data.m_qos.m_reliability.kind == fdds::RELIABLE_RELIABILITY_QOS,
        data.m_qos.m_durability.kind == fdds::TRANSIENT_LOCAL_DURABILITY_QOS);
  }
  void on_subscriber_discovery(fdds::DomainParticipant*, eprosima::fastrtps::rtps::ReaderDiscoveryInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::ReaderDiscoveryInfo::DISCOVERED_READER) return;
    const auto& data = info.info;
    add(data.guid(), data.topicName().to_string(), data.typeName().to_string(), false, data.m_qos.m_partition.names(),
        data.m_qos.m_reliability.kind == fdds::RELIABLE_RELIABILITY_QOS,
        data.m_qos.m_durability.kind == fdds::TRANSIENT_LOCAL_DURABILITY_QOS);
  }

  std::vector<DiscoveredEndpoint> endpoints() const {
    std::lock_guard<std::mutex> lock(mutex_);
    std::vector<DiscoveredEndpoint> out;
    for (auto e : endpoints_) {
      auto name = names_.find(e.participant_guid_prefix);
      if (name != names_.end()) e.participant_name = name->second;
      out.push_back(std::move(e));
    }
    // By topic, writers before readers, then by participant.
    std::sort(out.begin(), out.end(), [](const DiscoveredEndpoint& a, const DiscoveredEndpoint& b) {
      if (a.topic != b.topic) return a.topic < b.topic;
      if (a.is_writer != b.is_writer) return a.is_writer;
      return a.participant_name < b.participant_name;
    });
    return out;
  }

 private:
  void add(const eprosima::fastrtps::rtps::GUID_t& guid, std::string topic, std::string type, bool is_writer,
           std::vector<std::string> partitions, bool reliable, bool transient_local) {
    std::lock_guard<std::mutex> lock(mutex_);
    std::ostringstream key;
    key << guid;
    DiscoveredEndpoint e;
    e.topic = std::move(topic);
    e.type_name = std::move(type);
    e.is_writer = is_writer;
    e.participant_guid_prefix = guid_prefix_text(guid.guidPrefix);
    e.partitions = std::move(partitions);
    e.reliable = reliable;
    e.transient_local = transient_local;
    // An endpoint announces itself again when its QoS changes: keep the newest announcement.
    auto [it, inserted] = by_guid_.emplace(key.str(), endpoints_.size());
    if (inserted)
      endpoints_.push_back(std::move(e));
    else
      endpoints_[it->second] = std::move(e);
  }

  mutable std::mutex mutex_;
  std::map<std::string, std::string> names_;  // guid prefix -> participant name
  std::map<std::string, size_t> by_guid_;
  std::vector<DiscoveredEndpoint> endpoints_;
};

}  // namespace

std::vector<DiscoveredEndpoint> discover_endpoints(uint32_t domain_id, std::chrono::milliseconds duration,
                                                   const std::string& participant_profile) {
  load_profiles();
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  fdds::DomainParticipantQos qos;
  if (factory->get_participant_qos_from_profile(participant_profile, qos) != ReturnCode_t::RETCODE_OK)
    throw DdsError("participant profile '" + participant_profile + "' not found in " + default_profiles_file());
  qos.name("ttvla-topic");
  configure_participant_qos("ttvla-topic", qos);
  // Through a Discovery Server a client hears of the endpoints its own endpoints match, and this
  // participant has none: as a super client it is sent every participant's endpoints.
  if (const std::string servers = env_or_empty("ROS_DISCOVERY_SERVER"); !servers.empty()) {
    auto& discovery = qos.wire_protocol().builtin.discovery_config;
    if (!eprosima::fastdds::rtps::load_environment_server_info(servers, discovery.m_DiscoveryServers))
      throw DdsError("ROS_DISCOVERY_SERVER=" + servers + ": expected ADDR:PORT[;ADDR:PORT...]");
    discovery.discoveryProtocol = eprosima::fastrtps::rtps::DiscoveryProtocol_t::SUPER_CLIENT;
  }
  DiscoveryListener listener;
  fdds::DomainParticipant* participant = factory->create_participant(domain_id, qos, &listener, fdds::StatusMask::none());
  if (!participant) throw DdsError("cannot join DDS domain " + std::to_string(domain_id));
  std::this_thread::sleep_for(duration);
  participant->set_listener(nullptr);
  std::vector<DiscoveredEndpoint> endpoints = listener.endpoints();
  factory->delete_participant(participant);
  return endpoints;
}

}  // namespace ttvla::dds
