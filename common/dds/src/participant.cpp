// Participant: XML profile loading, domain/partition resolution and the DDS entity lifetime.
#include "participant_impl.h"
#include "reauthentication.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/dds/network.h"

#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/publisher/qos/PublisherQos.hpp>
#include <fastdds/dds/subscriber/qos/SubscriberQos.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

namespace ttvla::dds {

using eprosima::fastdds::dds::DomainParticipantFactory;
using eprosima::fastrtps::types::ReturnCode_t;

std::string default_profiles_file() {
  if (auto file = env_or_empty("TTVLA_PROFILES"); !file.empty()) return file;
  if (auto dir = env_or_empty("TTVLA_DEPLOY"); !dir.empty()) return dir + "/ttvla_profiles.xml";
  return TTVLA_SOURCE_DEPLOY_DIR "/ttvla_profiles.xml";
}

void load_profiles(const std::string& file_arg) {
  static std::mutex mutex;
  static std::set<std::string> loaded;
  const std::string file = file_arg.empty() ? default_profiles_file() : file_arg;
  std::lock_guard<std::mutex> lock(mutex);
  // TTVLA_FASTDDS_WARNINGS=1: Fast DDS's own warnings of the transports, discovery and histories
  // (e.g. a shared-memory port of a dead peer recovered in a sender) go to stderr, i.e. the
  // service's log. Fast DDS prints only errors otherwise; for chasing faults (docs/RELIABILITY.md).
  static const bool warnings = [] {
    if (env_or_empty("TTVLA_FASTDDS_WARNINGS").empty()) return false;
    using eprosima::fastdds::dds::Log;
    Log::SetVerbosity(Log::Kind::Warning);
    Log::SetCategoryFilter(std::regex("(RTPS_TRANSPORT_SHM|RTPS_MSG_OUT|RTPS_HISTORY|RTPS_WRITER|RTPS_READER|RTPS_PDP)"));
    return true;
  }();
  (void)warnings;
  if (loaded.count(file)) return;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec))
    throw DdsError("DDS profiles file not found: '" + file + "' (set TTVLA_PROFILES to the path of ttvla_profiles.xml)");
  if (DomainParticipantFactory::get_instance()->load_XML_profiles_file(file) != ReturnCode_t::RETCODE_OK)
    throw DdsError("cannot load the DDS profiles file '" + file + "' (see the Fast DDS XML errors above)");
  loaded.insert(file);
  spdlog::debug("dds: loaded profiles from {}", file);
}

namespace {

// $name as an integer in [min, max], `fallback` when unset; DdsError naming it and `what` otherwise.
long env_integer(const char* name, long fallback, long min, long max, const std::string& what) {
  const std::string text = env_or_empty(name);
  if (text.empty()) return fallback;
  char* end = nullptr;
  const long value = std::strtol(text.c_str(), &end, 10);
  if (end != text.c_str() + text.size() || value < min || value > max)
    throw DdsError(std::string(name) + "='" + text + "' is not " + what + " (" + std::to_string(min) + ".." +
                   std::to_string(max) + ")");
  return value;
}

}  // namespace

uint32_t domain_id_from_env(uint32_t fallback) {
  return static_cast<uint32_t>(env_integer("TTVLA_DOMAIN", fallback, 0, 232, "a DDS domain id"));
}

// A secured participant's listener: its discovery and authentication callbacks feed a
// ReauthenticationWatch, which a thread of its own checks once a second while it watches a peer.
// A peer stuck unauthenticated makes the process exit with kExitStatus (EX_TEMPFAIL).
class SecuredPeers : public eprosima::fastdds::dds::DomainParticipantListener {
 public:
  static constexpr int kExitStatus = 75;

  SecuredPeers(std::string name, std::chrono::seconds timeout)
      : name_(std::move(name)), timeout_(timeout), watch_(timeout), thread_([this] { check(); }) {}
  ~SecuredPeers() override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      done_ = true;
    }
    wake_.notify_all();
    thread_.join();
  }

  void on_participant_discovery(eprosima::fastdds::dds::DomainParticipant*,
                                eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    using Info = eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
    const GuidPrefix peer = to_guid_prefix(info.info.m_guid.guidPrefix);
    std::lock_guard<std::mutex> lock(mutex_);
    switch (info.status) {
      case Info::DROPPED_PARTICIPANT:
        watch_.dropped(peer);
        spdlog::info("dds: participant '{}': peer {} ({}) dropped at the end of its lease", name_, to_string(peer),
                     info.info.m_participantName.to_string());
        break;
      case Info::DISCOVERED_PARTICIPANT: watch_.discovered(peer, ReauthenticationWatch::Clock::now()); break;
      case Info::REMOVED_PARTICIPANT: watch_.removed(peer); break;
      default: break;
    }
    wake_.notify_all();
  }
  void onParticipantAuthentication(eprosima::fastdds::dds::DomainParticipant*,
                                   eprosima::fastrtps::rtps::ParticipantAuthenticationInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::ParticipantAuthenticationInfo::AUTHORIZED_PARTICIPANT) return;
    std::lock_guard<std::mutex> lock(mutex_);
    watch_.authorized(to_guid_prefix(info.guid.guidPrefix));
  }

 private:
  void check() {
    std::unique_lock<std::mutex> lock(mutex_);
    while (!done_) {
      if (!watch_.watching()) {
        wake_.wait(lock, [this] { return done_ || watch_.watching(); });  // no timer while there is nothing to watch
        continue;
      }
      wake_.wait_for(lock, std::chrono::seconds(1));
      if (const auto peer = watch_.stuck(ReauthenticationWatch::Clock::now())) {
        spdlog::error("dds: participant '{}': peer {}, dropped at the end of its lease, is back but not authenticated "
                      "after {} s; Fast DDS 2.9.1 cannot authenticate a pair again when the lease ended on one side "
                      "only (docs/RELIABILITY.md); exiting with status {} so that the service starts again with a "
                      "new participant",
                      name_, to_string(*peer), timeout_.count(), kExitStatus);
        request_exit(kExitStatus);
        return;
      }
    }
  }

  const std::string name_;
  const std::chrono::seconds timeout_;
  std::mutex mutex_;
  std::condition_variable wake_;
  ReauthenticationWatch watch_;
  bool done_ = false;
  std::thread thread_;  // last: started once the rest is made
};

// TTVLA_REAUTHENTICATION_TIMEOUT_S: how long a dropped peer may be back unauthenticated (30 s).
static std::chrono::seconds reauthentication_timeout() {
  return std::chrono::seconds(env_integer("TTVLA_REAUTHENTICATION_TIMEOUT_S", 30, 1, 3600, "a number of seconds"));
}

eprosima::fastdds::dds::Topic* Participant::Impl::topic(const std::string& topic_name,
                                                        eprosima::fastdds::dds::TypeSupport type) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto found = topics_.find(topic_name);
  if (found != topics_.end()) {
    if (found->second->get_type_name() != type.get_type_name())
      throw DdsError("topic '" + topic_name + "' is already used with type " + found->second->get_type_name() +
                     ", not " + type.get_type_name());
    return found->second;
  }
  // Registering the same type again is harmless (RETCODE_OK); a clash would be a programming error.
  if (type.register_type(participant) != ReturnCode_t::RETCODE_OK)
    throw DdsError("cannot register type " + type.get_type_name());
  auto* created = participant->create_topic(topic_name, type.get_type_name(), eprosima::fastdds::dds::TOPIC_QOS_DEFAULT);
  if (!created) throw DdsError("cannot create topic '" + topic_name + "'");
  topics_.emplace(topic_name, created);
  return created;
}

Participant::Impl::~Impl() {
  if (!participant) return;
  // Endpoints are gone (they hold this Impl); topics, publisher and subscriber go with the participant.
  if (participant->delete_contained_entities() != ReturnCode_t::RETCODE_OK)
    spdlog::warn("dds: participant '{}': could not delete all its entities", name);
  if (DomainParticipantFactory::get_instance()->delete_participant(participant) != ReturnCode_t::RETCODE_OK)
    spdlog::warn("dds: could not delete participant '{}'", name);
}

Participant::Participant(ParticipantOptions options) : impl_(std::make_shared<Impl>()) {
  load_profiles(options.profiles_file);
  // Deployment picks the transport for every service at once (e.g. UDP only across hosts).
  if (options.profile == profile::kParticipant)
    if (auto chosen = env_or_empty("TTVLA_PARTICIPANT_PROFILE"); !chosen.empty()) options.profile = chosen;
  auto* factory = DomainParticipantFactory::get_instance();
  eprosima::fastdds::dds::DomainParticipantQos qos;
  if (factory->get_participant_qos_from_profile(options.profile, qos) != ReturnCode_t::RETCODE_OK)
    throw DdsError("participant profile '" + options.profile + "' not found in " +
                   (options.profiles_file.empty() ? default_profiles_file() : options.profiles_file));
  qos.name(options.name);
  const bool secured = configure_participant_qos(options.name, qos);

  impl_->name = options.name;
  impl_->profile = options.profile;
  impl_->domain_id = options.domain_id ? *options.domain_id : domain_id_from_env(0);
  impl_->partition = options.partition ? *options.partition : env_or_empty("TTVLA_PARTITION");

  // A secured participant watches the peers it dropped (reauthentication.h).
  if (secured)
    impl_->secured_peers = std::make_shared<SecuredPeers>(options.name, reauthentication_timeout());
  impl_->participant = factory->create_participant(impl_->domain_id, qos, impl_->secured_peers.get(),
                                                   eprosima::fastdds::dds::StatusMask::none());
  if (!impl_->participant)
    throw DdsError("cannot create DDS participant '" + options.name + "' on domain " + std::to_string(impl_->domain_id) +
                   " with profile '" + options.profile + "' (see the Fast DDS errors above)");

  eprosima::fastdds::dds::PublisherQos publisher_qos = eprosima::fastdds::dds::PUBLISHER_QOS_DEFAULT;
  eprosima::fastdds::dds::SubscriberQos subscriber_qos = eprosima::fastdds::dds::SUBSCRIBER_QOS_DEFAULT;
  if (!impl_->partition.empty()) {
    publisher_qos.partition().push_back(impl_->partition.c_str());
    subscriber_qos.partition().push_back(impl_->partition.c_str());
  }
  impl_->publisher = impl_->participant->create_publisher(publisher_qos);
  impl_->subscriber = impl_->participant->create_subscriber(subscriber_qos);
  if (!impl_->publisher || !impl_->subscriber)
    throw DdsError("cannot create the publisher/subscriber of participant '" + options.name + "'");
  spdlog::debug("dds: participant '{}' ({}) on domain {}, partition '{}'", impl_->name, to_string(guid_prefix()),
                impl_->domain_id, impl_->partition);
}

Participant::~Participant() = default;

uint32_t Participant::domain_id() const { return impl_->domain_id; }
const std::string& Participant::name() const { return impl_->name; }
const std::string& Participant::partition() const { return impl_->partition; }
const std::string& Participant::profile() const { return impl_->profile; }

GuidPrefix Participant::guid_prefix() const { return to_guid_prefix(impl_->participant->guid().guidPrefix); }

GuidPrefix to_guid_prefix(const eprosima::fastrtps::rtps::GuidPrefix_t& prefix) {
  GuidPrefix out;
  static_assert(sizeof(out) == eprosima::fastrtps::rtps::GuidPrefix_t::size);
  std::copy(prefix.value, prefix.value + prefix.size, out.begin());
  return out;
}

std::string to_string(const GuidPrefix& prefix) {
  std::ostringstream out;
  for (size_t i = 0; i < prefix.size(); ++i) {
    if (i) out << '.';
    out << std::hex << std::setw(2) << std::setfill('0') << static_cast<int>(prefix[i]);
  }
  return out.str();
}

}  // namespace ttvla::dds
