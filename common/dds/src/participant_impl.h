// Internals shared by participant.cpp and endpoint.cpp (not installed).
#pragma once

#include "ttvla/dds/participant.h"

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/common/Guid.h>

#include <cstdlib>
#include <map>
#include <memory>
#include <mutex>
#include <string>

namespace ttvla::dds {

// $name, or "" when unset.
inline std::string env_or_empty(const char* name) {
  const char* value = std::getenv(name);
  return value ? std::string(value) : std::string();
}

class SecuredPeers;  // participant.cpp: the ReauthenticationWatch of a secured participant

struct Participant::Impl {
  eprosima::fastdds::dds::DomainParticipant* participant = nullptr;
  std::shared_ptr<SecuredPeers> secured_peers;  // its listener; outlives `participant` (~Impl)
  eprosima::fastdds::dds::Publisher* publisher = nullptr;
  eprosima::fastdds::dds::Subscriber* subscriber = nullptr;
  std::string name;
  std::string partition;
  std::string profile;
  uint32_t domain_id = 0;

  // The topic `topic_name` of `type` (created on first use; one per name in a participant).
  // Throws DdsError when the name is already used with another type.
  eprosima::fastdds::dds::Topic* topic(const std::string& topic_name, eprosima::fastdds::dds::TypeSupport type);

  ~Impl();

 private:
  std::mutex mutex_;
  std::map<std::string, eprosima::fastdds::dds::Topic*> topics_;
};

GuidPrefix to_guid_prefix(const eprosima::fastrtps::rtps::GuidPrefix_t& prefix);

}  // namespace ttvla::dds
