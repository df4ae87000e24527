// deploy/ttvla_profiles.xml against the topic contract (common/dds/include/ttvla/dds/topics.h): transports, lease, and
// the same reliability/durability/history on the writer and reader side of every topic; plus the
// profile-file and environment resolution of Participant.
#include <gtest/gtest.h>

#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastdds/rtps/transport/shared_mem/SharedMemTransportDescriptor.h>
#include <fastrtps/attributes/ParticipantAttributes.h>
#include <fastrtps/attributes/PublisherAttributes.h>
#include <fastrtps/attributes/SubscriberAttributes.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>

#include <cstdlib>
#include <unistd.h>

#include "ttvla/dds/participant.h"
#include "ttvla/dds/shm.h"
#include "ttvla/dds/topics.h"
#include "../../support/domain.h"

using namespace ttvla::dds;
using eprosima::fastrtps::xmlparser::XMLP_ret;
using eprosima::fastrtps::xmlparser::XMLProfileManager;
namespace fdds = eprosima::fastdds::dds;

namespace {

const std::string kProfiles = std::string(TTVLA_SOURCE_DIR) + "/deploy/ttvla_profiles.xml";

struct Expected {
  const char* profile;
  fdds::ReliabilityQosPolicyKind reliability;
  fdds::DurabilityQosPolicyKind durability;
  int32_t depth;             // the reader's KEEP_LAST depth
  int32_t writer_depth = 0;  // the writer's, where it keeps fewer (0: at least the reader's)
};

// The contract of topics.h, as the XML must implement it.
const Expected kTopics[] = {
    {profile::kObservationLockstep, fdds::RELIABLE_RELIABILITY_QOS, fdds::VOLATILE_DURABILITY_QOS, 8},
    {profile::kObservationRealtime, fdds::BEST_EFFORT_RELIABILITY_QOS, fdds::VOLATILE_DURABILITY_QOS, 1},
    {profile::kAction, fdds::RELIABLE_RELIABILITY_QOS, fdds::VOLATILE_DURABILITY_QOS, 32},
    {profile::kProgress, fdds::RELIABLE_RELIABILITY_QOS, fdds::VOLATILE_DURABILITY_QOS, 32},
    // Only the newest adapter matters to a late joiner; the reader keeps 8 because every
    // writer's samples share its one history (a flood's adapters replaced the learner's).
    {profile::kLoraDelta, fdds::RELIABLE_RELIABILITY_QOS, fdds::TRANSIENT_LOCAL_DURABILITY_QOS, 8, 1},
    {profile::kEpisodeCommand, fdds::RELIABLE_RELIABILITY_QOS, fdds::TRANSIENT_LOCAL_DURABILITY_QOS, 1},
    {profile::kEpisodeStatus, fdds::RELIABLE_RELIABILITY_QOS, fdds::TRANSIENT_LOCAL_DURABILITY_QOS, 32},
    {profile::kSimState, fdds::RELIABLE_RELIABILITY_QOS, fdds::VOLATILE_DURABILITY_QOS, 32},
};

class Profiles : public ::testing::Test {
 protected:
  void SetUp() override { load_profiles(kProfiles); }
};

}  // namespace

TEST_F(Profiles, ParticipantUsesLargeShmSegmentUdpAndShortLease) {
  eprosima::fastrtps::ParticipantAttributes atts;
  ASSERT_EQ(XMLProfileManager::fillParticipantAttributes(profile::kParticipant, atts), XMLP_ret::XML_OK);
  EXPECT_FALSE(atts.rtps.useBuiltinTransports);  // else the 512 KiB builtin SHM comes back
  EXPECT_EQ(atts.rtps.builtin.discovery_config.leaseDuration, eprosima::fastrtps::Duration_t(3, 0));
  EXPECT_LT(atts.rtps.builtin.discovery_config.leaseDuration_announcementperiod,
            atts.rtps.builtin.discovery_config.leaseDuration);
  bool shm = false;
  bool udp = false;
  for (const auto& transport : atts.rtps.userTransports) {
    if (auto s = std::dynamic_pointer_cast<eprosima::fastdds::rtps::SharedMemTransportDescriptor>(transport)) {
      shm = true;
      EXPECT_GE(s->segment_size(), 16u << 20);
      EXPECT_LE(s->segment_size(), 32u << 20);
    }
    if (std::dynamic_pointer_cast<eprosima::fastdds::rtps::UDPv4TransportDescriptor>(transport)) udp = true;
  }
  EXPECT_TRUE(shm);
  EXPECT_TRUE(udp);
}

TEST_F(Profiles, UdpParticipantHasNoShm) {
  eprosima::fastrtps::ParticipantAttributes atts;
  ASSERT_EQ(XMLProfileManager::fillParticipantAttributes(profile::kParticipantUdp, atts), XMLP_ret::XML_OK);
  EXPECT_FALSE(atts.rtps.useBuiltinTransports);
  ASSERT_EQ(atts.rtps.userTransports.size(), 1u);
  EXPECT_TRUE(std::dynamic_pointer_cast<eprosima::fastdds::rtps::UDPv4TransportDescriptor>(atts.rtps.userTransports[0]));
}

TEST_F(Profiles, EveryTopicSetsTheContractQosOnBothSides) {
  for (const Expected& e : kTopics) {
    SCOPED_TRACE(e.profile);
    eprosima::fastrtps::PublisherAttributes w;
    eprosima::fastrtps::SubscriberAttributes r;
    ASSERT_EQ(XMLProfileManager::fillPublisherAttributes(e.profile, w), XMLP_ret::XML_OK);
    ASSERT_EQ(XMLProfileManager::fillSubscriberAttributes(e.profile, r), XMLP_ret::XML_OK);
    EXPECT_EQ(r.qos.m_reliability.kind, e.reliability);
    EXPECT_EQ(r.qos.m_durability.kind, e.durability);
    EXPECT_EQ(r.topic.historyQos.kind, fdds::KEEP_LAST_HISTORY_QOS);
    EXPECT_EQ(r.topic.historyQos.depth, e.depth);
    // The writer offers at least what the reader asks (else they never match).
    EXPECT_EQ(w.qos.m_durability.kind, e.durability);
    if (e.reliability == fdds::RELIABLE_RELIABILITY_QOS) {
      EXPECT_EQ(w.qos.m_reliability.kind, fdds::RELIABLE_RELIABILITY_QOS);
    }
    EXPECT_EQ(w.topic.historyQos.kind, fdds::KEEP_LAST_HISTORY_QOS);
    if (e.writer_depth > 0)
      EXPECT_EQ(w.topic.historyQos.depth, e.writer_depth);
    else
      EXPECT_GE(w.topic.historyQos.depth, e.depth);
    // Preallocation is bounded by the depth (the default of 100 frames would be 92 MB).
    if (w.topic.resourceLimitsQos.max_samples > 0) {
      EXPECT_LE(w.topic.resourceLimitsQos.allocated_samples, w.topic.historyQos.depth);
    }
  }
}

// Data sharing lost lockstep samples with Fast DDS 2.9.1 (deploy/ttvla_profiles.xml): it is
// off on every topic, the hot path ones included.
TEST_F(Profiles, DataSharingIsOffOnHotPathTopics) {
  for (const char* name : {profile::kObservationLockstep, profile::kObservationRealtime, profile::kAction,
                           profile::kProgress, profile::kSimState}) {
    SCOPED_TRACE(name);
    eprosima::fastrtps::PublisherAttributes w;
    ASSERT_EQ(XMLProfileManager::fillPublisherAttributes(name, w), XMLP_ret::XML_OK);
    EXPECT_EQ(w.qos.data_sharing.kind(), fdds::OFF);
  }
}

TEST(ParticipantSetup, MissingProfilesFileIsAClearError) {
  try {
    load_profiles("/nonexistent/ttvla_profiles.xml");
    FAIL() << "no error";
  } catch (const DdsError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/ttvla_profiles.xml"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("TTVLA_PROFILES"), std::string::npos);
  }
}

TEST(ParticipantSetup, ProfilesFileComesFromEnvironment) {
  ::setenv("TTVLA_PROFILES", "/somewhere/p.xml", 1);
  EXPECT_EQ(default_profiles_file(), "/somewhere/p.xml");
  ::unsetenv("TTVLA_PROFILES");
  ::setenv("TTVLA_DEPLOY", "/opt/ttvla/deploy", 1);
  EXPECT_EQ(default_profiles_file(), "/opt/ttvla/deploy/ttvla_profiles.xml");
  ::unsetenv("TTVLA_DEPLOY");
  EXPECT_EQ(default_profiles_file(), kProfiles);
}

TEST(ParticipantSetup, DomainIdComesFromEnvironmentAndIsChecked) {
  ::setenv("TTVLA_DOMAIN", "17", 1);
  EXPECT_EQ(domain_id_from_env(), 17u);
  ::setenv("TTVLA_DOMAIN", "300", 1);
  EXPECT_THROW(domain_id_from_env(), DdsError);
  ::setenv("TTVLA_DOMAIN", "x1", 1);
  EXPECT_THROW(domain_id_from_env(), DdsError);
  ::unsetenv("TTVLA_DOMAIN");
  EXPECT_EQ(domain_id_from_env(5), 5u);
}

TEST(ParticipantSetup, UnknownParticipantProfileThrows) {
  ParticipantOptions options;
  options.profile = "no_such_profile";
  options.domain_id = 200;
  EXPECT_THROW(Participant{options}, DdsError);
}

TEST(ParticipantSetup, CreatesWithDomainPartitionAndName) {
  clean_shared_memory();
  ::setenv("TTVLA_PARTITION", "from-env", 1);
  ParticipantOptions options;
  options.name = "ttvla-unit";
  options.domain_id = static_cast<uint32_t>(ttvla::testing::test_domain());
  Participant participant(options);
  ::unsetenv("TTVLA_PARTITION");
  EXPECT_EQ(participant.domain_id(), *options.domain_id);
  EXPECT_EQ(participant.partition(), "from-env");
  EXPECT_EQ(participant.name(), "ttvla-unit");
  EXPECT_EQ(to_string(participant.guid_prefix()).substr(0, 5), "01.0f");  // eProsima vendor id
}
