// Minimal reproduction: Fast DDS 2.9.1 + DDS Security, one-sided participant lease expiry.
//
// One process is a writer, the other a reader, of "ttvla/observation" (a 4-byte counter plus
// padding), each in its own network namespace. The participant is configured the way ttvla
// configures a secured participant across hosts (common/dds/src/network.cpp and
// deploy/ttvla_profiles.xml): UDPv4 only (no SHM, no builtin transports), discovery on one
// unicast port (0.0.0.0, well-known port), initial peers = the peer's address and 127.0.0.1
// with maxInitialPeersRange 32, no multicast, lease 3 s, announcement period 1 s,
// PKI-DH + Access-Permissions + AES-GCM-GMAC from deploy/security/make-security.sh files.
//
//   repro --role writer|reader --peer IP [--sec DIR --id IDENTITY] [--lease S (0: infinite)] [--announce S]
//         [--recreate-after S]   (workaround: see below)
//         [--run S]              (exit after S seconds; default 600)
//
// Output: one line per event, "<unix ms> <role> <EVENT> ...", events:
//   GUID <own guid>   PART <DISCOVERED|CHANGED|REMOVED|DROPPED> <guid>   AUTH <OK|FAIL> <guid>
//   MATCHED <current_count>   DATA <seq>   (reader: each sample)   WROTE <seq> (writer: every 10th)
//   RECREATE <reason>
//
// Workaround (--recreate-after S): if a remote participant that this participant DROPPED (lease
// expiry) is DISCOVERED again but not AUTHORIZED within S seconds, delete this DomainParticipant
// and create it again (new GUID: the participant id counter of RTPSDomain advances), so the
// other side sees a brand-new participant and both start a fresh handshake.
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>

using namespace eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::GUID_t;
using eprosima::fastrtps::rtps::InstanceHandle_t;
using eprosima::fastrtps::rtps::ParticipantAuthenticationInfo;
using eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
using eprosima::fastrtps::rtps::SerializedPayload_t;

static std::string g_role;
static std::mutex g_out;

static long long now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

static void say(const std::string& line) {
  std::lock_guard<std::mutex> _(g_out);
  std::printf("%lld %s %s\n", now_ms(), g_role.c_str(), line.c_str());
  std::fflush(stdout);
}

static std::string str(const GUID_t& g) {
  std::ostringstream s;
  s << g;
  return s.str();
}

// ---- a hand-written type: uint32 seq + 60 bytes padding, plain CDR little endian ----
struct Sample {
  uint32_t seq = 0;
  uint8_t pad[60] = {};
};

class SampleType : public TopicDataType {
 public:
  SampleType() {
    setName("repro::Sample");
    m_typeSize = 4 /*encapsulation*/ + sizeof(Sample);
    m_isGetKeyDefined = false;
  }
  bool serialize(void* data, SerializedPayload_t* payload) override {
    const Sample* s = static_cast<Sample*>(data);
    payload->data[0] = 0x00;
    payload->data[1] = 0x01;  // CDR_LE
    payload->data[2] = 0x00;
    payload->data[3] = 0x00;
    std::memcpy(payload->data + 4, &s->seq, 4);
    std::memcpy(payload->data + 8, s->pad, sizeof(s->pad));
    payload->length = 4 + sizeof(Sample);
    payload->encapsulation = CDR_LE;
    return true;
  }
  bool deserialize(SerializedPayload_t* payload, void* data) override {
    if (payload->length < 8) return false;
    Sample* s = static_cast<Sample*>(data);
    std::memcpy(&s->seq, payload->data + 4, 4);
    return true;
  }
  std::function<uint32_t()> getSerializedSizeProvider(void*) override {
    return []() -> uint32_t { return 4 + sizeof(Sample); };
  }
  void* createData() override { return new Sample(); }
  void deleteData(void* d) override { delete static_cast<Sample*>(d); }
  bool getKey(void*, InstanceHandle_t*, bool) override { return false; }
};

// ---- shared state for the workaround ----
struct PeerState {
  bool dropped = false;                 // we dropped it (lease expiry) at some point
  long long rediscovered_ms = 0;        // DISCOVERED after a drop, not yet AUTHORIZED
};
static std::mutex g_peers_mtx;
static std::map<std::string, PeerState> g_peers;  // keyed by guid prefix text

class PartListener : public DomainParticipantListener {
 public:
  void on_participant_discovery(DomainParticipant*, ParticipantDiscoveryInfo&& info) override {
    const char* s = "?";
    switch (info.status) {
      case ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT: s = "DISCOVERED"; break;
      case ParticipantDiscoveryInfo::CHANGED_QOS_PARTICIPANT: return;  // every announcement: too chatty
      case ParticipantDiscoveryInfo::REMOVED_PARTICIPANT: s = "REMOVED"; break;
      case ParticipantDiscoveryInfo::DROPPED_PARTICIPANT: s = "DROPPED"; break;
    }
    const std::string g = str(info.info.m_guid);
    say(std::string("PART ") + s + " " + g);
    std::lock_guard<std::mutex> _(g_peers_mtx);
    auto& p = g_peers[g];
    if (info.status == ParticipantDiscoveryInfo::DROPPED_PARTICIPANT) p.dropped = true;
    if (info.status == ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT && p.dropped) p.rediscovered_ms = now_ms();
  }
  void onParticipantAuthentication(DomainParticipant*, ParticipantAuthenticationInfo&& info) override {
    const bool ok = info.status == ParticipantAuthenticationInfo::AUTHORIZED_PARTICIPANT;
    const std::string g = str(info.guid);
    say(std::string("AUTH ") + (ok ? "OK " : "FAIL ") + g);
    if (ok) {
      std::lock_guard<std::mutex> _(g_peers_mtx);
      auto& p = g_peers[g];
      p.dropped = false;
      p.rediscovered_ms = 0;
    }
  }
  void on_publication_matched(DataWriter*, const PublicationMatchedStatus& st) override {
    say("MATCHED " + std::to_string(st.current_count));
  }
  void on_subscription_matched(DataReader*, const SubscriptionMatchedStatus& st) override {
    say("MATCHED " + std::to_string(st.current_count));
  }
  void on_data_available(DataReader* r) override {
    Sample s;
    SampleInfo si;
    while (r->take_next_sample(&s, &si) == ReturnCode_t::RETCODE_OK)
      if (si.valid_data) say("DATA " + std::to_string(s.seq));
  }
};

struct Options {
  std::string role, peer, sec_dir, id;
  int lease = 3, announce = 1, run_s = 600;
  double recreate_after = -1;
};

struct Entities {
  DomainParticipant* dp = nullptr;
  Topic* topic = nullptr;
  Publisher* pub = nullptr;
  Subscriber* sub = nullptr;
  DataWriter* writer = nullptr;
  DataReader* reader = nullptr;
};

static PartListener g_listener;

static bool create(const Options& o, Entities& e) {
  DomainParticipantQos qos = PARTICIPANT_QOS_DEFAULT;
  qos.name("repro-" + o.role);
  qos.transport().use_builtin_transports = false;
  auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
  udp->sendBufferSize = 4194304;
  udp->receiveBufferSize = 4194304;
  udp->maxInitialPeersRange = 32;
  qos.transport().user_transports.push_back(udp);

  auto& b = qos.wire_protocol().builtin;
  eprosima::fastrtps::rtps::Locator_t own;
  own.kind = LOCATOR_KIND_UDPv4;
  own.port = 0;
  eprosima::fastrtps::rtps::IPLocator::setIPv4(own, "0.0.0.0");
  b.metatrafficUnicastLocatorList.push_back(own);
  for (const std::string& a : {o.peer, std::string("127.0.0.1")}) {
    eprosima::fastrtps::rtps::Locator_t p;
    p.kind = LOCATOR_KIND_UDPv4;
    p.port = 0;
    eprosima::fastrtps::rtps::IPLocator::setIPv4(p, a);
    b.initialPeersList.push_back(p);
  }
  // --lease 0: infinite (the remote never expires this participant by lease).
  b.discovery_config.leaseDuration =
      o.lease > 0 ? eprosima::fastrtps::Duration_t(o.lease, 0) : eprosima::fastrtps::c_TimeInfinite;
  b.discovery_config.leaseDuration_announcementperiod = eprosima::fastrtps::Duration_t(o.announce, 0);

  if (!o.sec_dir.empty()) {
    auto f = [&](const std::string& leaf) { return "file://" + o.sec_dir + "/" + leaf; };
    auto& p = qos.properties().properties();
    p.emplace_back("dds.sec.auth.plugin", "builtin.PKI-DH");
    p.emplace_back("dds.sec.auth.builtin.PKI-DH.identity_ca", f("ca.pem"));
    p.emplace_back("dds.sec.auth.builtin.PKI-DH.identity_certificate", f(o.id + ".cert.pem"));
    p.emplace_back("dds.sec.auth.builtin.PKI-DH.private_key", f(o.id + ".key.pem"));
    p.emplace_back("dds.sec.access.plugin", "builtin.Access-Permissions");
    p.emplace_back("dds.sec.access.builtin.Access-Permissions.permissions_ca", f("ca.pem"));
    p.emplace_back("dds.sec.access.builtin.Access-Permissions.governance", f("governance.p7s"));
    p.emplace_back("dds.sec.access.builtin.Access-Permissions.permissions", f(o.id + ".permissions.p7s"));
    p.emplace_back("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
  }

  StatusMask mask = StatusMask::none();
  mask << StatusMask::publication_matched() << StatusMask::subscription_matched() << StatusMask::data_available();
  e.dp = DomainParticipantFactory::get_instance()->create_participant(0, qos, &g_listener, mask);
  if (!e.dp) return false;
  say("GUID " + str(e.dp->guid()));
  TypeSupport type(new SampleType());
  type.register_type(e.dp);
  e.topic = e.dp->create_topic("ttvla/observation", type.get_type_name(), TOPIC_QOS_DEFAULT);
  if (!e.topic) return false;
  if (o.role == "writer") {
    e.pub = e.dp->create_publisher(PUBLISHER_QOS_DEFAULT);
    DataWriterQos wq = DATAWRITER_QOS_DEFAULT;
    wq.reliability().kind = RELIABLE_RELIABILITY_QOS;
    wq.durability().kind = VOLATILE_DURABILITY_QOS;
    wq.history().kind = KEEP_LAST_HISTORY_QOS;
    wq.history().depth = 8;
    wq.data_sharing().off();
    e.writer = e.pub ? e.pub->create_datawriter(e.topic, wq, &g_listener) : nullptr;
    return e.writer != nullptr;
  }
  e.sub = e.dp->create_subscriber(SUBSCRIBER_QOS_DEFAULT);
  DataReaderQos rq = DATAREADER_QOS_DEFAULT;
  rq.reliability().kind = RELIABLE_RELIABILITY_QOS;
  rq.durability().kind = VOLATILE_DURABILITY_QOS;
  rq.history().kind = KEEP_LAST_HISTORY_QOS;
  rq.history().depth = 8;
  rq.data_sharing().off();
  e.reader = e.sub ? e.sub->create_datareader(e.topic, rq, &g_listener) : nullptr;
  return e.reader != nullptr;
}

static void destroy(Entities& e) {
  if (!e.dp) return;
  e.dp->delete_contained_entities();
  DomainParticipantFactory::get_instance()->delete_participant(e.dp);
  e = Entities{};
}

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i + 1 < argc; i += 2) {
    std::string k = argv[i], v = argv[i + 1];
    if (k == "--role") o.role = v;
    else if (k == "--peer") o.peer = v;
    else if (k == "--sec") o.sec_dir = v;
    else if (k == "--id") o.id = v;
    else if (k == "--lease") o.lease = std::atoi(v.c_str());
    else if (k == "--announce") o.announce = std::atoi(v.c_str());
    else if (k == "--recreate-after") o.recreate_after = std::atof(v.c_str());
    else if (k == "--run") o.run_s = std::atoi(v.c_str());
    else { std::fprintf(stderr, "unknown option %s\n", k.c_str()); return 2; }
  }
  if ((o.role != "writer" && o.role != "reader") || o.peer.empty()) {
    std::fprintf(stderr, "usage: repro --role writer|reader --peer IP [--sec DIR --id ID] [--lease S] "
                         "[--announce S] [--recreate-after S] [--run S]\n");
    return 2;
  }
  g_role = o.role;
  Entities e;
  if (!create(o, e)) { say("ERROR create failed"); return 1; }
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(o.run_s);
  uint32_t seq = 0;
  while (std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (e.writer) {
      Sample s;
      s.seq = ++seq;
      e.writer->write(&s);
      if (seq % 10 == 0) say("WROTE " + std::to_string(seq));
    }
    if (o.recreate_after >= 0) {
      bool due = false;
      {
        std::lock_guard<std::mutex> _(g_peers_mtx);
        for (auto& kv : g_peers)
          if (kv.second.rediscovered_ms && now_ms() - kv.second.rediscovered_ms > o.recreate_after * 1000) due = true;
        if (due) g_peers.clear();
      }
      if (due) {
        say("RECREATE peer rediscovered after a lease drop but not authorized");
        destroy(e);
        if (!create(o, e)) { say("ERROR re-create failed"); return 1; }
      }
    }
  }
  destroy(e);
  return 0;
}
