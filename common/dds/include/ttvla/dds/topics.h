// The topic contract in code: topic names, QoS profile names (deploy/ttvla_profiles.xml) and the
// default topic/profile of each message type (the contract: idl/ttvla.idl, README "Services and topics"). Message types are generated from
// idl/ttvla.idl into <ttvla/msg/ttvla.h>.
#pragma once

#include <ttvla/msg/ttvla.h>

namespace ttvla::dds {

namespace topic {
inline constexpr const char* kObservation = "ttvla/observation";
inline constexpr const char* kAction = "ttvla/action";
inline constexpr const char* kProgress = "ttvla/progress";
inline constexpr const char* kLoraDelta = "ttvla/lora_delta";
inline constexpr const char* kEpisodeCommand = "ttvla/episode_command";
inline constexpr const char* kEpisodeStatus = "ttvla/episode_status";
inline constexpr const char* kSimState = "ttvla/sim_state";
}  // namespace topic

// Profile names in deploy/ttvla_profiles.xml. Each endpoint profile exists as both a
// <data_writer> and a <data_reader> of the same name, so both sides get the same QoS.
namespace profile {
inline constexpr const char* kParticipant = "ttvla_participant";          // SHM 16 MiB + UDPv4
inline constexpr const char* kParticipantUdp = "ttvla_participant_udp";   // UDPv4 only (multi-host)
inline constexpr const char* kObservationLockstep = "observation_lockstep";  // RELIABLE KEEP_LAST 8
inline constexpr const char* kObservationRealtime = "observation_realtime";  // BEST_EFFORT KEEP_LAST 1
inline constexpr const char* kAction = "action";                  // RELIABLE KEEP_LAST 32
inline constexpr const char* kProgress = "progress";              // RELIABLE KEEP_LAST 32
inline constexpr const char* kLoraDelta = "lora_delta";           // RELIABLE TRANSIENT_LOCAL KEEP_LAST 1 (reader 8)
inline constexpr const char* kEpisodeCommand = "episode_command";  // RELIABLE TRANSIENT_LOCAL KEEP_LAST 1
inline constexpr const char* kEpisodeStatus = "episode_status";    // RELIABLE TRANSIENT_LOCAL KEEP_LAST 32
inline constexpr const char* kSimState = "sim_state";              // RELIABLE KEEP_LAST 32
}  // namespace profile

// Default topic and QoS profile per message type; Writer<T>/Reader<T> use them unless told
// otherwise (EndpointOptions).
template <typename T>
struct TopicTraits;

#define TTVLA_DDS_TOPIC_TRAITS(Type, Topic, Profile)          \
  template <>                                                 \
  struct TopicTraits<msg::Type> {                             \
    static constexpr const char* kType = "ttvla::msg::" #Type; \
    static constexpr const char* kTopic = Topic;              \
    static constexpr const char* kProfile = Profile;          \
  };

TTVLA_DDS_TOPIC_TRAITS(Observation, topic::kObservation, profile::kObservationLockstep)
TTVLA_DDS_TOPIC_TRAITS(Action, topic::kAction, profile::kAction)
TTVLA_DDS_TOPIC_TRAITS(Progress, topic::kProgress, profile::kProgress)
TTVLA_DDS_TOPIC_TRAITS(LoraDelta, topic::kLoraDelta, profile::kLoraDelta)
TTVLA_DDS_TOPIC_TRAITS(EpisodeCommand, topic::kEpisodeCommand, profile::kEpisodeCommand)
TTVLA_DDS_TOPIC_TRAITS(EpisodeStatus, topic::kEpisodeStatus, profile::kEpisodeStatus)
TTVLA_DDS_TOPIC_TRAITS(SimState, topic::kSimState, profile::kSimState)
#undef TTVLA_DDS_TOPIC_TRAITS

// A sample with schema_version already set to the current contract version (all other fields
// zero/empty). Generated types start with schema_version 0, which every reader rejects.
template <typename T>
T make_sample() {
  T sample;
  sample.schema_version(msg::CURRENT_SCHEMA_VERSION);
  return sample;
}

// An Action that says why its policy cannot answer (Action.failure, idl/ttvla.idl) instead of
// acting: the sim ends the episode with it, and nobody counts it as an action.
inline bool is_policy_failure(const msg::Action& a) { return a.failure().size() > 0; }

}  // namespace ttvla::dds
