// Where a participant's traffic may go, and whether it must be secured, from the environment.
//
// One host is the default and needs no settings: UDP is bound to the loopback interface (plus
// shared memory), so nothing on another host can reach a service. A participant reaches other
// hosts when it is told so:
//   TTVLA_NETWORK=hosts             UDP on every interface (multicast discovery on the LAN)
//   ROS_DISCOVERY_SERVER=ADDR:PORT  Fast DDS's discovery server, at a non-loopback address
//                                   (unsecured only: the server takes no DDS Security)
//   TTVLA_PEERS=ADDR[,ADDR...]      unicast discovery with these hosts (no multicast, no server;
//                                   what secured deployments across hosts use)
// TTVLA_NETWORK=local pins the loopback-only default (a non-loopback server or peer is then an
// error). Across hosts a participant refuses to start without DDS Security (TTVLA_SECURITY_DIR):
// any host on the network could otherwise publish actions to the cell and adapters to the policy.
// TTVLA_INSECURE=1 allows it, and the participant's log says so.
#pragma once

#include <string>
#include <vector>

namespace eprosima::fastdds::dds {
class DomainParticipantQos;
}

namespace ttvla::dds {

// The variables above, as read (empty: unset).
struct NetworkEnvironment {
  std::string network;           // TTVLA_NETWORK
  std::string discovery_server;  // ROS_DISCOVERY_SERVER
  std::string peers;             // TTVLA_PEERS
  std::string insecure;          // TTVLA_INSECURE
  std::string security_dir;      // TTVLA_SECURITY_DIR
  static NetworkEnvironment from_env();
};

struct NetworkScope {
  bool across_hosts = false;
  std::string why;                       // what made it across hosts, e.g. "TTVLA_PEERS=10.0.0.2"
  std::vector<std::string> peer_ipv4;    // TTVLA_PEERS resolved to dotted IPv4 addresses
  bool secured = false;                  // TTVLA_SECURITY_DIR is set
  bool insecure_allowed = false;         // TTVLA_INSECURE=1
};

// Resolves the scope; throws DdsError naming the variable for a bad value, an unresolvable peer,
// a contradiction (TTVLA_NETWORK=local with a remote server; a discovery server with security,
// which it cannot carry), or across hosts without security when TTVLA_INSECURE is not 1.
NetworkScope resolve_network_scope(const NetworkEnvironment& env);

// Applies a scope to a participant's QoS (from its profile): the UDP transports are copied (the
// profile's own descriptors are shared by every participant of the process) and bound to
// loopback on one host; TTVLA_PEERS become initial peers, each standing for the first 32
// participants of that host. A secured participant (unless TTVLA_NETWORK=hosts without peers)
// takes discovery on one UDP unicast port, announcing itself to its peers and to loopback: Fast
// DDS 2.9.1 can leave a security handshake hanging when participants are met at once on several
// channels (docs/RELIABILITY.md). Across hosts the participant lease is at least 10 s (3 s in the
// profiles), so that a link down for seconds does not end it. Logs a warning for `name` when
// across hosts without security.
void apply_network_scope(const NetworkScope& scope, const std::string& name,
                         eprosima::fastdds::dds::DomainParticipantQos& qos);

// All of it for a participant named `name` (whose profile QoS is `qos`): the scope above from the
// environment, then DDS Security from TTVLA_SECURITY_DIR (PKI-DH, Access-Permissions, AES-GCM-GMAC;
// the identity is $TTVLA_SECURITY_IDENTITY, else the name without "ttvla-"). Every participant of
// the project is made through this. Returns whether it is secured.
bool configure_participant_qos(const std::string& name, eprosima::fastdds::dds::DomainParticipantQos& qos);

}  // namespace ttvla::dds
