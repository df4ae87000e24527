// A ttvla DDS participant: one per process, created from the XML profile file
// (deploy/ttvla_profiles.xml) and a named participant profile. It owns the publisher and the
// subscriber (with the partition) that Writer<T>/Reader<T> use; the DDS entities go away when the
// Participant and every endpoint created from it are destroyed (in any order).
//
//   ttvla::dds::Participant participant({.name = "ttvla-sim"});
//   ttvla::dds::Writer<ttvla::msg::Observation> frames(participant);
//
// Resolution of the settings, first match wins:
//   profiles file: options.profiles_file, $TTVLA_PROFILES, $TTVLA_DEPLOY/ttvla_profiles.xml,
//                  TTVLA_SOURCE_DEPLOY_DIR/ttvla_profiles.xml (the source tree)
//   domain id:     options.domain_id, $TTVLA_DOMAIN, 0
//   partition:     options.partition, $TTVLA_PARTITION, none (the default partition)
//   profile:       options.profile; the default one can be replaced by $TTVLA_PARTICIPANT_PROFILE
//                  (ttvla_participant_udp: UDP only, for services on different hosts)
#pragma once

#include <ttvla/dds/topics.h>

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

namespace ttvla::dds {

// The RTPS GUID prefix that names a participant on the graph: all its endpoints share it, so it
// tells which endpoints (and which samples) come from the same process.
using GuidPrefix = std::array<uint8_t, 12>;
std::string to_string(const GuidPrefix& prefix);  // "01.0f.3c.2a..."

// DDS set-up failures (missing profile file or profile, participant/endpoint creation).
class DdsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ParticipantOptions {
  std::string name = "ttvla";                          // shown in discovery (and `ttvla topic list`)
  std::string profile = profile::kParticipant;         // participant profile in the XML file
  std::optional<uint32_t> domain_id;                   // see the resolution order above
  std::optional<std::string> partition;                // "" = the default partition
  std::string profiles_file;                           // empty: see the resolution order above
};

// The profile file this process uses when none is given.
std::string default_profiles_file();

// Loads an XML profile file into Fast DDS (once per file; later calls return at once). Fast DDS
// loads XML lazily and a plain DomainParticipantQos{} ignores it, so every participant calls this
// first. Throws DdsError when the file is missing or does not parse.
void load_profiles(const std::string& file = {});

// Domain id from $TTVLA_DOMAIN (0..232), else `fallback`. Throws DdsError on a bad value.
uint32_t domain_id_from_env(uint32_t fallback = 0);

class Participant {
 public:
  explicit Participant(ParticipantOptions options = {});
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  uint32_t domain_id() const;
  const std::string& name() const;
  const std::string& partition() const;
  const std::string& profile() const;
  GuidPrefix guid_prefix() const;

  struct Impl;  // defined in the library; shared with the endpoints
  const std::shared_ptr<Impl>& impl() const { return impl_; }

 private:
  std::shared_ptr<Impl> impl_;
};

}  // namespace ttvla::dds
