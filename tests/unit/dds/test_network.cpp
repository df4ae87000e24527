// The network scope (ttvla/dds/network.h): one host unless told otherwise, and across hosts only
// secured or explicitly open; what the scope does to a participant's transports.
#include <gtest/gtest.h>

#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include "ttvla/dds/network.h"
#include "ttvla/dds/participant.h"
#include "ttvla/dds/topics.h"

using namespace ttvla::dds;

namespace {

std::string error_of(const NetworkEnvironment& env) {
  try {
    resolve_network_scope(env);
  } catch (const DdsError& e) {
    return e.what();
  }
  return "";
}

eprosima::fastdds::dds::DomainParticipantQos profile_qos() {
  load_profiles();
  eprosima::fastdds::dds::DomainParticipantQos qos;
  EXPECT_EQ(eprosima::fastdds::dds::DomainParticipantFactory::get_instance()->get_participant_qos_from_profile(
                profile::kParticipant, qos),
            eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK);
  return qos;
}

const eprosima::fastdds::rtps::UDPv4TransportDescriptor* udp_of(const eprosima::fastdds::dds::DomainParticipantQos& qos) {
  for (const auto& t : qos.transport().user_transports)
    if (auto* udp = dynamic_cast<const eprosima::fastdds::rtps::UDPv4TransportDescriptor*>(t.get())) return udp;
  return nullptr;
}

}  // namespace

TEST(NetworkScope, NothingSetIsThisHostOnly) {
  const NetworkScope scope = resolve_network_scope({});
  EXPECT_FALSE(scope.across_hosts);
  EXPECT_TRUE(scope.peer_ipv4.empty());
}

TEST(NetworkScope, LoopbackServerAndPeersStayOnThisHost) {
  EXPECT_FALSE(resolve_network_scope({.discovery_server = "127.0.0.1:11811"}).across_hosts);
  EXPECT_FALSE(resolve_network_scope({.discovery_server = "localhost:11811;127.0.0.2:11812"}).across_hosts);
  const NetworkScope peers = resolve_network_scope({.network = "local", .peers = "127.0.0.1, localhost"});
  EXPECT_FALSE(peers.across_hosts);
  EXPECT_EQ(peers.peer_ipv4, (std::vector<std::string>{"127.0.0.1", "127.0.0.1"}));
}

TEST(NetworkScope, AcrossHostsWithoutSecurityIsRefusedNamingWhatReachesOut) {
  for (const NetworkEnvironment& env : {NetworkEnvironment{.network = "hosts"},
                                        NetworkEnvironment{.discovery_server = "10.0.0.1:11811"},
                                        NetworkEnvironment{.discovery_server = ";10.0.0.1:11811"},
                                        NetworkEnvironment{.peers = "127.0.0.1,10.0.0.2"}}) {
    const std::string error = error_of(env);
    EXPECT_NE(error.find("DDS Security is off"), std::string::npos) << error;
    EXPECT_NE(error.find("TTVLA_SECURITY_DIR"), std::string::npos) << error;
    EXPECT_NE(error.find("TTVLA_INSECURE=1"), std::string::npos) << error;
    const bool named = error.find("TTVLA_NETWORK=hosts") != std::string::npos ||
                       error.find("ROS_DISCOVERY_SERVER=") != std::string::npos ||
                       error.find("TTVLA_PEERS=127.0.0.1,10.0.0.2") != std::string::npos;
    EXPECT_TRUE(named) << error;
  }
}

TEST(NetworkScope, AcrossHostsRunsSecuredOrWhenToldToRunOpen) {
  const NetworkScope secured = resolve_network_scope({.peers = "10.0.0.2,10.0.0.3", .security_dir = "/secure"});
  EXPECT_TRUE(secured.across_hosts);
  EXPECT_TRUE(secured.secured);
  EXPECT_EQ(secured.peer_ipv4, (std::vector<std::string>{"10.0.0.2", "10.0.0.3"}));
  const NetworkScope open = resolve_network_scope({.discovery_server = "10.0.0.1:11811", .insecure = "1"});
  EXPECT_TRUE(open.across_hosts);
  EXPECT_FALSE(open.secured);
  EXPECT_EQ(open.why, "ROS_DISCOVERY_SERVER=10.0.0.1:11811");
}

TEST(NetworkScope, BadValuesAndContradictionsNameTheVariable) {
  EXPECT_NE(error_of({.network = "lan"}).find("TTVLA_NETWORK='lan'"), std::string::npos);
  EXPECT_NE(error_of({.insecure = "yes"}).find("TTVLA_INSECURE='yes'"), std::string::npos);
  EXPECT_NE(error_of({.peers = "10.0.0.2,,10.0.0.3", .insecure = "1"}).find("an empty entry"), std::string::npos);
  EXPECT_NE(error_of({.peers = "no-such-host.invalid", .insecure = "1"}).find("cannot resolve 'no-such-host.invalid'"),
            std::string::npos);
  EXPECT_NE(error_of({.network = "local", .discovery_server = "10.0.0.1:11811"}).find("contradicts"), std::string::npos);
  // A discovery server cannot carry secured discovery: refused at once, not a silent 120 s wait.
  const std::string server = error_of({.discovery_server = "10.0.0.1:11811", .security_dir = "/secure"});
  EXPECT_NE(server.find("TTVLA_PEERS"), std::string::npos) << server;
}

TEST(NetworkScope, ThisHostBindsUdpToLoopbackWithoutTouchingTheProfile) {
  auto qos = profile_qos();
  const auto* before = udp_of(qos);
  ASSERT_NE(before, nullptr);
  ASSERT_TRUE(before->interfaceWhiteList.empty());
  apply_network_scope(resolve_network_scope({}), "test", qos);
  const auto* after = udp_of(qos);
  ASSERT_NE(after, nullptr);
  EXPECT_EQ(after->interfaceWhiteList, (std::vector<std::string>{"127.0.0.1"}));
  EXPECT_EQ(after->sendBufferSize, before->sendBufferSize);  // a copy of the profile's descriptor
  EXPECT_TRUE(udp_of(profile_qos())->interfaceWhiteList.empty()) << "the profile's shared descriptor was changed";
}

TEST(NetworkScope, PeersBecomeInitialPeersOnEveryInterface) {
  auto qos = profile_qos();
  apply_network_scope(resolve_network_scope({.peers = "10.0.0.2", .insecure = "1"}), "test", qos);
  const auto* udp = udp_of(qos);
  ASSERT_NE(udp, nullptr);
  EXPECT_TRUE(udp->interfaceWhiteList.empty());
  EXPECT_EQ(udp->maxInitialPeersRange, 32u);
  std::vector<std::string> peers;
  for (const auto& locator : qos.wire_protocol().builtin.initialPeersList) {
    EXPECT_EQ(locator.port, 0u);  // Fast DDS expands it to each participant id's port
    peers.push_back(std::to_string(locator.address[12]) + "." + std::to_string(locator.address[13]) + "." +
                    std::to_string(locator.address[14]) + "." + std::to_string(locator.address[15]));
  }
  EXPECT_EQ(peers, (std::vector<std::string>{"10.0.0.2", "127.0.0.1"}));
  // Across hosts a few seconds of link down must not end the lease (3 s in the profile).
  EXPECT_EQ(qos.wire_protocol().builtin.discovery_config.leaseDuration.seconds, 10);
  auto local = profile_qos();
  apply_network_scope(resolve_network_scope({}), "test", local);
  EXPECT_EQ(local.wire_protocol().builtin.discovery_config.leaseDuration.seconds, 3);
}

// Secured, discovery comes in on one UDP unicast port (one receiving thread), announced to
// loopback: the fix for Fast DDS 2.9.1's handshake race (docs/RELIABILITY.md).
TEST(NetworkScope, SecuredDiscoveryComesInOnOneUnicastPort) {
  auto qos = profile_qos();
  apply_network_scope(resolve_network_scope({.security_dir = "/secure"}), "test", qos);
  const auto& meta = qos.wire_protocol().builtin.metatrafficUnicastLocatorList;
  ASSERT_EQ(meta.size(), 1u);
  EXPECT_EQ(meta.begin()->kind, LOCATOR_KIND_UDPv4);
  EXPECT_EQ(eprosima::fastrtps::rtps::IPLocator::ip_to_string(*meta.begin()), "127.0.0.1");
  EXPECT_TRUE(qos.wire_protocol().builtin.metatrafficMulticastLocatorList.empty());
  ASSERT_EQ(qos.wire_protocol().builtin.initialPeersList.size(), 1u);
  EXPECT_EQ(eprosima::fastrtps::rtps::IPLocator::ip_to_string(*qos.wire_protocol().builtin.initialPeersList.begin()),
            "127.0.0.1");
  // Open on one host, discovery stays as the profile has it (multicast and shared memory).
  auto open = profile_qos();
  apply_network_scope(resolve_network_scope({}), "test", open);
  EXPECT_TRUE(open.wire_protocol().builtin.metatrafficUnicastLocatorList.empty());
  EXPECT_TRUE(open.wire_protocol().builtin.initialPeersList.empty());
}
