// Network scope: one host by default (UDP on loopback), other hosts only when told, and then
// secured unless TTVLA_INSECURE=1 (ttvla/dds/network.h).
#include "ttvla/dds/network.h"

#include <arpa/inet.h>
#include <netdb.h>

#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include "participant_impl.h"
#include "ttvla/dds/participant.h"

namespace ttvla::dds {

namespace {

constexpr int32_t kAcrossHostsLeaseS = 10;

std::vector<std::string> split(const std::string& text, char separator) {
  std::vector<std::string> parts;
  size_t start = 0;
  while (start <= text.size()) {
    size_t end = text.find(separator, start);
    if (end == std::string::npos) end = text.size();
    std::string part = text.substr(start, end - start);
    const auto first = part.find_first_not_of(" \t");
    const auto last = part.find_last_not_of(" \t");
    parts.push_back(first == std::string::npos ? std::string() : part.substr(first, last - first + 1));
    start = end + 1;
  }
  return parts;
}

bool is_loopback_host(const std::string& host) {
  return host == "localhost" || host.rfind("127.", 0) == 0 || host == "::1" || host == "[::1]";
}

// The host of a discovery server entry "HOST:PORT" (Fast DDS also takes "[v6]:PORT" and "HOST").
std::string server_host(const std::string& entry) {
  if (!entry.empty() && entry.front() == '[') return entry.substr(0, entry.find(']') + 1);
  const auto colon = entry.rfind(':');
  return colon == std::string::npos ? entry : entry.substr(0, colon);
}

std::string resolve_ipv4(const std::string& peer) {
  in_addr literal{};
  if (inet_pton(AF_INET, peer.c_str(), &literal) == 1) return peer;
  addrinfo hints{};
  hints.ai_family = AF_INET;
  addrinfo* found = nullptr;
  const int status = getaddrinfo(peer.c_str(), nullptr, &hints, &found);
  if (status != 0 || !found)
    throw DdsError("TTVLA_PEERS: cannot resolve '" + peer + "' to an IPv4 address (" + gai_strerror(status) + ")");
  char text[INET_ADDRSTRLEN] = {};
  inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(found->ai_addr)->sin_addr, text, sizeof(text));
  freeaddrinfo(found);
  return text;
}

// DDS Security (PKI-DH authentication, Access-Permissions, AES-GCM-GMAC) from the files that
// deploy/security/make-security.sh writes: the identity is $TTVLA_SECURITY_IDENTITY, else the
// participant's name without its "ttvla-" prefix (ttvla-sim -> sim).
void enable_security(eprosima::fastdds::dds::DomainParticipantQos& qos, const std::string& dir, const std::string& name) {
  std::string identity = env_or_empty("TTVLA_SECURITY_IDENTITY");
  if (identity.empty()) identity = name.rfind("ttvla-", 0) == 0 ? name.substr(6) : name;
  const std::string folder = std::filesystem::absolute(dir).string();
  auto file = [&](const std::string& leaf) {
    const std::string path = folder + "/" + leaf;
    if (!std::filesystem::exists(path))
      throw DdsError("TTVLA_SECURITY_DIR=" + dir + ": no " + leaf + " for identity '" + identity +
                     "' (make the files with deploy/security/make-security.sh, or set TTVLA_SECURITY_IDENTITY)");
    return "file://" + path;  // Fast DDS wants file:///absolute/path
  };
  auto& p = qos.properties().properties();
  p.emplace_back("dds.sec.auth.plugin", "builtin.PKI-DH");
  p.emplace_back("dds.sec.auth.builtin.PKI-DH.identity_ca", file("ca.pem"));
  p.emplace_back("dds.sec.auth.builtin.PKI-DH.identity_certificate", file(identity + ".cert.pem"));
  p.emplace_back("dds.sec.auth.builtin.PKI-DH.private_key", file(identity + ".key.pem"));
  p.emplace_back("dds.sec.access.plugin", "builtin.Access-Permissions");
  p.emplace_back("dds.sec.access.builtin.Access-Permissions.permissions_ca", file("ca.pem"));
  p.emplace_back("dds.sec.access.builtin.Access-Permissions.governance", file("governance.p7s"));
  p.emplace_back("dds.sec.access.builtin.Access-Permissions.permissions", file(identity + ".permissions.p7s"));
  p.emplace_back("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
}

}  // namespace

NetworkEnvironment NetworkEnvironment::from_env() {
  return {env_or_empty("TTVLA_NETWORK"), env_or_empty("ROS_DISCOVERY_SERVER"), env_or_empty("TTVLA_PEERS"),
          env_or_empty("TTVLA_INSECURE"), env_or_empty("TTVLA_SECURITY_DIR")};
}

NetworkScope resolve_network_scope(const NetworkEnvironment& env) {
  NetworkScope scope;
  if (!env.network.empty() && env.network != "local" && env.network != "hosts")
    throw DdsError("TTVLA_NETWORK='" + env.network + "': expected 'local' (this host only, the default) or 'hosts'");
  if (!env.insecure.empty() && env.insecure != "0" && env.insecure != "1")
    throw DdsError("TTVLA_INSECURE='" + env.insecure + "': expected 1 (allow other hosts without DDS Security) or 0");
  scope.insecure_allowed = env.insecure == "1";
  scope.secured = !env.security_dir.empty();

  std::vector<std::string> remote;  // what reaches other hosts, for the messages
  if (env.network == "hosts") remote.push_back("TTVLA_NETWORK=hosts");
  for (const std::string& entry : split(env.discovery_server, ';'))
    if (!entry.empty() && !is_loopback_host(server_host(entry))) {
      remote.push_back("ROS_DISCOVERY_SERVER=" + env.discovery_server);
      break;
    }
  if (!env.peers.empty()) {
    bool peers_remote = false;
    for (const std::string& peer : split(env.peers, ',')) {
      if (peer.empty()) throw DdsError("TTVLA_PEERS='" + env.peers + "': an empty entry (expected ADDR[,ADDR...])");
      scope.peer_ipv4.push_back(resolve_ipv4(peer));
      peers_remote = peers_remote || !is_loopback_host(scope.peer_ipv4.back());
    }
    if (peers_remote) remote.push_back("TTVLA_PEERS=" + env.peers);
  }
  if (env.network == "local" && !remote.empty())
    throw DdsError("TTVLA_NETWORK=local contradicts " + remote.front() + ", which is another host");

  // Fast DDS 2.9's discovery server takes no DDS Security, so secured participants never
  // authenticate through it (tried on the multi-host test's hosts: they had not met after 120 s).
  if (scope.secured && !env.discovery_server.empty())
    throw DdsError("ROS_DISCOVERY_SERVER=" + env.discovery_server +
                   " with TTVLA_SECURITY_DIR: secured participants cannot discover each other through a discovery "
                   "server (it takes no DDS Security); unset it and list the hosts in TTVLA_PEERS (docs/DEPLOY.md)");
  scope.across_hosts = !remote.empty();
  scope.why = scope.across_hosts ? remote.front() : "this host only";
  if (scope.across_hosts && !scope.secured && !scope.insecure_allowed)
    throw DdsError("this participant reaches other hosts (" + scope.why +
                   ") but DDS Security is off, so any host on the network could publish actions to the cell and "
                   "adapters to the policy: set TTVLA_SECURITY_DIR to the files of deploy/security/make-security.sh "
                   "(docs/DEPLOY.md, \"Security\"), or TTVLA_INSECURE=1 to run without it");
  return scope;
}

void apply_network_scope(const NetworkScope& scope, const std::string& name,
                         eprosima::fastdds::dds::DomainParticipantQos& qos) {
  using eprosima::fastdds::rtps::UDPv4TransportDescriptor;
  using eprosima::fastrtps::rtps::IPLocator;
  using eprosima::fastrtps::rtps::Locator_t;
  // Secured, discovery comes in on one channel: a UDP unicast port (no multicast, no shared
  // memory), so one receiving thread handles every new participant in turn. Fast DDS 2.9.1
  // matches the handshake endpoints of participants met at the same moment on several channels
  // through one shared temporary, and one of the pairings can hang for good (docs/RELIABILITY.md,
  // "DDS Security pairings that never complete"). Announcements then go to the peers' unicast
  // ports: TTVLA_PEERS, and loopback. Not with TTVLA_NETWORK=hosts alone, whose discovery is
  // multicast by definition.
  const bool one_discovery_channel = scope.secured && (!scope.across_hosts || !scope.peer_ipv4.empty());
  const bool unicast_discovery = one_discovery_channel || !scope.peer_ipv4.empty();

  for (auto& transport : qos.transport().user_transports) {
    const auto* udp = dynamic_cast<const UDPv4TransportDescriptor*>(transport.get());
    if (!udp) continue;
    auto own = std::make_shared<UDPv4TransportDescriptor>(*udp);
    if (!scope.across_hosts) own->interfaceWhiteList = {"127.0.0.1"};
    // A peer address stands for this many participants on its host (their well-known ports).
    if (unicast_discovery) own->maxInitialPeersRange = 32;
    transport = own;
  }
  if (one_discovery_channel) {
    Locator_t own;
    own.kind = LOCATOR_KIND_UDPv4;
    own.port = 0;  // the participant id's well-known port
    IPLocator::setIPv4(own, scope.across_hosts ? "0.0.0.0" : "127.0.0.1");
    qos.wire_protocol().builtin.metatrafficUnicastLocatorList.push_back(own);
  }
  if (unicast_discovery) {
    // Loopback too, so that participants on this host find each other without listing it.
    std::vector<std::string> peers = scope.peer_ipv4;
    if (std::find(peers.begin(), peers.end(), "127.0.0.1") == peers.end()) peers.push_back("127.0.0.1");
    for (const std::string& address : peers) {
      Locator_t peer;
      peer.kind = LOCATOR_KIND_UDPv4;
      peer.port = 0;  // every participant id's unicast discovery port, up to maxInitialPeersRange
      IPLocator::setIPv4(peer, address);
      qos.wire_protocol().builtin.initialPeersList.push_back(peer);
    }
  }
  // Across hosts a link can drop for seconds. With the profiles' 3 s lease such an outage can
  // end the lease on one side only; secured, that side then authenticates the other anew and
  // the pair stayed unmatched for good in 3 of 4 soaks across namespace hosts, against 0 of 1
  // with 10 s (docs/RELIABILITY.md, "Across hosts, links cut"). A dead service across hosts is
  // noticed 10 s on instead of 3.
  if (scope.across_hosts) {
    auto& lease = qos.wire_protocol().builtin.discovery_config.leaseDuration;
    if (lease.seconds < kAcrossHostsLeaseS) lease = eprosima::fastrtps::Duration_t(kAcrossHostsLeaseS, 0);
  }
  if (scope.across_hosts && !scope.secured)
    spdlog::warn("dds: participant '{}' reaches other hosts ({}) WITHOUT DDS Security (TTVLA_INSECURE=1): any host "
                 "on the network can publish on every topic",
                 name, scope.why);
}

bool configure_participant_qos(const std::string& name, eprosima::fastdds::dds::DomainParticipantQos& qos) {
  const NetworkEnvironment environment = NetworkEnvironment::from_env();
  apply_network_scope(resolve_network_scope(environment), name, qos);
  if (environment.security_dir.empty()) return false;
  enable_security(qos, environment.security_dir, name);
  return true;
}

}  // namespace ttvla::dds
