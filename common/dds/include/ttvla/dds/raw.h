// Untyped DDS endpoints for the recorder, replay and `ttvla topic`: they carry a topic's samples
// as serialized CDR bytes (the 4-byte encapsulation header included, exactly what crossed the
// wire), under the contract's type name and QoS profile, so a recording stores the bytes the
// services exchanged and replay sends back the same bytes. No validation happens here: the typed
// Reader<T> of the receiving service validates, as it does for any other participant.
//
// A raw endpoint registers its topic's type name with a type support of its own, so a
// Participant used for raw endpoints cannot also hold typed Writer<T>/Reader<T> of that type
// (Participant::Impl::topic throws): give each kind its own Participant.
#pragma once

#include <ttvla/dds/participant.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace ttvla::dds {

// One topic of the contract (topics.h) as the untyped endpoints see it.
struct TopicSpec {
  std::string topic;                 // e.g. "ttvla/observation"
  std::string type_name;             // e.g. "ttvla::msg::Observation" (IDL-qualified)
  std::string profile;               // QoS profile name of both sides (deploy/ttvla_profiles.xml)
  uint32_t max_serialized_bytes = 0; // the generated type's bound (grows at run time if unbounded)
  bool bounded = true;               // every sequence and string of the type has a bound
};

// The contract's topics, in the order of topics.h.
const std::vector<TopicSpec>& contract_topics();
// The spec of `topic`, or nullptr when it is not a ttvla topic.
const TopicSpec* find_contract_topic(const std::string& topic);

// A received sample: its serialized bytes and DDS metadata. `bytes` stays valid during the
// callback only.
struct RawSample {
  const uint8_t* bytes = nullptr;
  size_t size = 0;
  int64_t source_timestamp_ns = 0;     // the writer's clock (CLOCK_REALTIME) at write
  int64_t reception_timestamp_ns = 0;  // this reader's clock at reception
  uint64_t writer_sequence = 0;        // the sample's sequence number in its writer
  // The reader's buffer that holds `bytes` (exactly `size` of them): a callback that keeps the
  // sample may swap it for a vector of its own instead of copying (a camera frame is ~1 MB).
  // The reader reuses whatever vector it finds there; `bytes` is invalid after a swap.
  std::vector<uint8_t>* buffer = nullptr;
};

class RawReader {
 public:
  using Callback = std::function<void(const RawSample&)>;
  // Subscribes to `spec.topic` in the participant's partition with `spec.profile`'s reader QoS
  // (or `profile` when not empty). `callback` runs on a DDS thread for each sample; keep it short.
  RawReader(Participant& participant, const TopicSpec& spec, Callback callback, const std::string& profile = {});
  ~RawReader();
  RawReader(const RawReader&) = delete;
  RawReader& operator=(const RawReader&) = delete;

  size_t matched() const;
  uint64_t received() const;
  uint64_t lost() const;  // samples DDS reports lost (best-effort gaps, history overflow)
  const TopicSpec& spec() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class RawWriter {
 public:
  // Publishes on `spec.topic` with `spec.profile`'s writer QoS (or `profile` when not empty).
  RawWriter(Participant& participant, const TopicSpec& spec, const std::string& profile = {});
  ~RawWriter();
  RawWriter(const RawWriter&) = delete;
  RawWriter& operator=(const RawWriter&) = delete;

  // Publishes `size` serialized bytes (encapsulation header first). Throws std::invalid_argument
  // when they cannot be a CDR sample (shorter than the header, unknown encapsulation, larger than
  // a bounded type's bound); false when DDS refused the sample.
  [[nodiscard]] bool write(const uint8_t* bytes, size_t size);
  // Blocks until every matched reliable reader acknowledged all samples written so far, or
  // `timeout` passes; returns whether they did.
  bool wait_for_acknowledgments(std::chrono::milliseconds timeout);
  bool wait_for_matched(size_t count, std::chrono::milliseconds timeout) const;
  size_t matched() const;
  uint64_t written() const;
  const TopicSpec& spec() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The delivery QoS of the reader profile `profile` as text: reliability ("reliable" |
// "best_effort"), durability ("volatile" | "transient_local"), history ("keep_last" |
// "keep_all"), history_depth. Throws DdsError when the profile does not exist.
std::map<std::string, std::string> describe_qos(const Participant& participant, const std::string& profile);

// What `ttvla topic list` shows: one endpoint another participant announced.
struct DiscoveredEndpoint {
  std::string topic;
  std::string type_name;
  bool is_writer = false;
  std::string participant_name;
  std::string participant_guid_prefix;
  std::vector<std::string> partitions;
  bool reliable = false;
  bool transient_local = false;
};

// Joins `domain_id` with the participant profile (no endpoints of its own), listens to
// discovery for `duration` and returns every endpoint announced by others, sorted by topic.
std::vector<DiscoveredEndpoint> discover_endpoints(uint32_t domain_id, std::chrono::milliseconds duration,
                                                   const std::string& participant_profile = profile::kParticipant);

}  // namespace ttvla::dds
