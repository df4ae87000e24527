// Writer<T> / Reader<T>: typed DDS endpoints with per-topic XML QoS, validation on both sides,
// reject accounting, blocking/non-blocking/callback takes and allocation-free publishing.
#include "ttvla/dds/endpoint.h"

#include "participant_impl.h"

#include <fastdds/dds/core/status/BaseStatus.hpp>
#include <fastdds/dds/core/status/PublicationMatchedStatus.hpp>
#include <fastdds/dds/core/status/SubscriptionMatchedStatus.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <spdlog/spdlog.h>
#include <ttvla/msg/ttvlaPubSubTypes.h>

#include <algorithm>
#include <atomic>
#include <deque>
#include <new>
#include <stdexcept>
#include <type_traits>
#include <utility>

namespace ttvla::dds {

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;

// ---------------------------------------------------------------------------------------------
// RejectStats

struct RejectStats::State {
  mutable std::mutex mutex;
  uint64_t total = 0;
  std::map<std::string, uint64_t> by_reason;
};

RejectStats::RejectStats(std::string where) : where_(std::move(where)), state_(std::make_shared<State>()) {}

void RejectStats::count(const Rejection& rejection) {
  uint64_t n = 0;
  {
    std::lock_guard<std::mutex> lock(state_->mutex);
    ++state_->total;
    n = ++state_->by_reason[rejection.reason];
  }
  if (n < kLoggedPerReason) {
    spdlog::warn("{}: rejected a sample ({}): {}", where_, rejection.reason, rejection.detail);
  } else if (n == kLoggedPerReason) {
    spdlog::warn("{}: rejected a sample ({}): {} [further '{}' rejects are counted, not logged]", where_,
                 rejection.reason, rejection.detail, rejection.reason);
  }
}

uint64_t RejectStats::total() const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  return state_->total;
}

std::map<std::string, uint64_t> RejectStats::by_reason() const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  return state_->by_reason;
}

std::string RejectStats::summary() const {
  std::string s;
  for (const auto& [reason, n] : by_reason()) s += (s.empty() ? "" : ", ") + reason + " " + std::to_string(n);
  return s.empty() ? "none" : s;
}

namespace {

template <typename T>
struct PubSubTypeOf;
#define TTVLA_DDS_PUBSUB(Type)              \
  template <>                               \
  struct PubSubTypeOf<msg::Type> {          \
    using type = msg::Type##PubSubType;     \
  };
TTVLA_DDS_PUBSUB(Observation)
TTVLA_DDS_PUBSUB(Action)
TTVLA_DDS_PUBSUB(Progress)
TTVLA_DDS_PUBSUB(LoraDelta)
TTVLA_DDS_PUBSUB(EpisodeCommand)
TTVLA_DDS_PUBSUB(EpisodeStatus)
TTVLA_DDS_PUBSUB(SimState)
#undef TTVLA_DDS_PUBSUB

template <typename T>
fdds::TypeSupport make_type_support() {
  return fdds::TypeSupport(new typename PubSubTypeOf<T>::type());
}

std::string or_default(const std::string& value, const char* fallback) { return value.empty() ? fallback : value; }

int64_t to_ns(const eprosima::fastrtps::rtps::Time_t& t) { return static_cast<int64_t>(t.to_ns()); }

// The wake-ups of one endpoint: its own (match waits block on it) and the one its owner
// attached (a node's loop), both notified from the DDS listener.
class EndpointWaiters {
 public:
  void notify() {
    own.notify();
    if (Waiter* w = attached.load()) w->notify();
  }
  // Blocks until the matched count reaches `count` (re-read after every match change).
  template <typename CountFn>
  bool wait_matched(CountFn current, size_t count, std::chrono::milliseconds timeout) const {
    return own.wait_until([&] { return current() >= count; }, timeout);
  }
  Waiter own;
  std::atomic<Waiter*> attached{nullptr};
};

// The remote participants an endpoint is matched with, kept from its matched listener (Fast DDS
// 2.9 does not implement get_matched_subscriptions / get_matched_publications). The handle of a
// matched endpoint is its GUID, whose first 12 bytes are its participant's prefix.
class MatchedParticipants {
 public:
  void update(const fdds::InstanceHandle_t& remote, int32_t count_change) {
    if (count_change == 0) return;
    eprosima::fastrtps::rtps::GUID_t guid;
    eprosima::fastrtps::rtps::iHandle2GUID(guid, remote);
    const GuidPrefix prefix = to_guid_prefix(guid.guidPrefix);
    std::lock_guard<std::mutex> lock(mutex_);
    int& n = counts_[prefix];
    n += count_change > 0 ? 1 : -1;
    if (n <= 0) counts_.erase(prefix);
  }
  std::vector<GuidPrefix> list() const {
    std::lock_guard<std::mutex> lock(mutex_);
    std::vector<GuidPrefix> out;
    for (const auto& [prefix, n] : counts_) out.push_back(prefix);
    return out;
  }
  bool contains(const GuidPrefix& prefix) const {
    std::lock_guard<std::mutex> lock(mutex_);
    return counts_.count(prefix) > 0;
  }

 private:
  mutable std::mutex mutex_;
  std::map<GuidPrefix, int> counts_;  // matched endpoints per participant
};

}  // namespace

// ---------------------------------------------------------------------------------------------
// Writer<T>

template <typename T>
struct Writer<T>::Impl : public fdds::DataWriterListener {
  std::shared_ptr<Participant::Impl> participant;
  fdds::DataWriter* writer = nullptr;
  std::string topic_name;
  bool loans = false;
  bool data_sharing = false;
  RejectStats rejects;
  std::atomic<uint64_t> written{0};
  std::atomic<uint64_t> failures{0};
  MatchedParticipants peers;
  EndpointWaiters waiters;
  T sample;

  explicit Impl(std::string where) : rejects(std::move(where)) {}

  void on_publication_matched(fdds::DataWriter*, const fdds::PublicationMatchedStatus& status) override {
    peers.update(status.last_subscription_handle, status.current_count_change);
    waiters.notify();
  }
};

template <typename T>
Writer<T>::Writer(Participant& participant, EndpointOptions options) {
  const std::string topic_name = or_default(options.topic, TopicTraits<T>::kTopic);
  const std::string profile_name = or_default(options.profile, TopicTraits<T>::kProfile);
  impl_ = std::make_unique<Impl>("Writer<" + topic_name + ">");
  impl_->participant = participant.impl();
  impl_->topic_name = topic_name;

  fdds::TypeSupport type = make_type_support<T>();
  fdds::Topic* topic = impl_->participant->topic(topic_name, type);
  fdds::DataWriterQos qos;
  if (impl_->participant->publisher->get_datawriter_qos_from_profile(profile_name, qos) != ReturnCode_t::RETCODE_OK)
    throw DdsError("data_writer profile '" + profile_name + "' (topic " + topic_name + ") not found in the profiles file");
  if (!options.data_sharing || !type->is_bounded()) qos.data_sharing().off();
  impl_->data_sharing = qos.data_sharing().kind() != fdds::OFF;
  impl_->writer = impl_->participant->publisher->create_datawriter(topic, qos, impl_.get(),
                                                                   fdds::StatusMask::publication_matched());
  if (!impl_->writer)
    throw DdsError("cannot create the writer of " + topic_name + " with profile '" + profile_name +
                   "' (see the Fast DDS errors above)");
  impl_->loans = type->is_plain();

  impl_->sample = make_sample<T>();
  if constexpr (std::is_same_v<T, msg::Observation>) impl_->sample.pixels().reserve(msg::MAX_PIXEL_BYTES);
}

template <typename T>
Writer<T>::~Writer() {
  if (impl_ && impl_->writer) {
    impl_->writer->set_listener(nullptr);
    if (impl_->participant->publisher->delete_datawriter(impl_->writer) != ReturnCode_t::RETCODE_OK)
      spdlog::warn("dds: could not delete the writer of {}", impl_->topic_name);
  }
}

template <typename T>
bool Writer<T>::write(const T& sample) {
  if (auto bad = validate(sample)) {
    impl_->rejects.count(*bad);
    return false;
  }
  // DataWriter::write(void*) returns bool (the ReturnCode_t overload needs an instance handle).
  bool ok = false;
  bool done = false;
  if (impl_->loans) {
    // Plain type: copy straight into the writer's (shared) pool; no serialisation step.
    void* loaned = nullptr;
    if (impl_->writer->loan_sample(loaned) == ReturnCode_t::RETCODE_OK) {
      new (loaned) T(sample);
      ok = impl_->writer->write(loaned);
      if (!ok) impl_->writer->discard_loan(loaned);
      done = true;
    }
  }
  if (!done) ok = impl_->writer->write(const_cast<T*>(&sample));
  if (!ok) {
    const uint64_t n = ++impl_->failures;
    if (n <= RejectStats::kLoggedPerReason || n % 1000 == 0)
      spdlog::warn("Writer<{}>: DDS refused a sample ({} so far; see the Fast DDS errors above)", impl_->topic_name, n);
    return false;
  }
  ++impl_->written;
  return true;
}

template <typename T>
T& Writer<T>::sample() {
  return impl_->sample;
}

template <typename T>
bool Writer<T>::wait_for_matched(size_t count, std::chrono::milliseconds timeout) const {
  return impl_->waiters.wait_matched([this] { return matched(); }, count, timeout);
}

template <typename T>
void Writer<T>::attach(Waiter& waiter) {
  impl_->waiters.attached.store(&waiter);
}

template <typename T>
size_t Writer<T>::matched() const {
  fdds::PublicationMatchedStatus status;
  if (impl_->writer->get_publication_matched_status(status) != ReturnCode_t::RETCODE_OK) return 0;
  return static_cast<size_t>(std::max(0, status.current_count));
}

template <typename T>
std::vector<GuidPrefix> Writer<T>::matched_participants() const {
  return impl_->peers.list();
}

template <typename T>
bool Writer<T>::wait_for_match_with(const GuidPrefix& participant, std::chrono::milliseconds timeout) const {
  return impl_->waiters.wait_matched([&] { return impl_->peers.contains(participant) ? 1u : 0u; }, 1, timeout);
}

template <typename T>
uint64_t Writer<T>::written() const {
  return impl_->written.load();
}
template <typename T>
uint64_t Writer<T>::reject_count() const {
  return impl_->rejects.total();
}
template <typename T>
std::map<std::string, uint64_t> Writer<T>::rejects_by_reason() const {
  return impl_->rejects.by_reason();
}
template <typename T>
const std::string& Writer<T>::topic() const {
  return impl_->topic_name;
}
template <typename T>
bool Writer<T>::data_sharing() const {
  return impl_->data_sharing;
}

// ---------------------------------------------------------------------------------------------
// Reader<T>

template <typename T>
struct Reader<T>::Impl : public fdds::DataReaderListener {
  std::shared_ptr<Participant::Impl> participant;
  fdds::DataReader* reader = nullptr;
  std::string topic_name;
  RejectStats rejects;
  std::atomic<uint64_t> received{0};
  MatchedParticipants peers;
  EndpointWaiters waiters;
  Callback callback;

  std::mutex take_mutex;  // guards `scratch` (deserialisation target) and the take itself
  T scratch;
  T callback_sample;
  std::mutex callback_mutex;  // held while the listener takes or calls back; taken by the destructor
  bool closing = false;

  // Polling mode: the listener takes each sample as it arrives, validates it and queues the
  // valid ones here. Invalid samples (a flood of them) then never sit in the DDS history, where
  // they would push valid ones out while the owner is busy. Bounded like the history it stands
  // for (the QoS's KEEP_LAST depth): beyond it the oldest is dropped and counted in lost().
  // Entries circulate between the queue and `spare`, so a warm reader allocates nothing.
  struct Queued {
    T sample;
    SampleMeta meta;
  };
  std::mutex queue_mutex;
  std::deque<std::unique_ptr<Queued>> queue;
  std::vector<std::unique_ptr<Queued>> spare;
  size_t capacity = 1;
  std::atomic<uint64_t> dropped{0};

  explicit Impl(std::string where) : rejects(std::move(where)) {}

  std::unique_ptr<Queued> spare_entry() {
    std::lock_guard<std::mutex> lock(queue_mutex);
    if (spare.empty()) {
      auto entry = std::make_unique<Queued>();
      if constexpr (std::is_same_v<T, msg::Observation>) entry->sample.pixels().reserve(msg::MAX_PIXEL_BYTES);
      return entry;
    }
    auto entry = std::move(spare.back());
    spare.pop_back();
    return entry;
  }

  // Moves every valid sample DDS holds into the queue (the caller holds callback_mutex);
  // returns whether there was one.
  bool drain(fdds::DataReader* from) {
    for (bool queued = false;; queued = true) {
      std::unique_ptr<Queued> entry = spare_entry();
      const bool taken = take_one(from, entry->sample, &entry->meta);
      std::lock_guard<std::mutex> lock(queue_mutex);
      if (!taken) {
        spare.push_back(std::move(entry));
        return queued;
      }
      queue.push_back(std::move(entry));
      if (queue.size() > capacity) {
        spare.push_back(std::move(queue.front()));
        queue.pop_front();
        ++dropped;
      }
    }
  }

  // The oldest queued sample into `out`; false when none is queued.
  bool pop(T& out, SampleMeta* meta) {
    std::lock_guard<std::mutex> lock(queue_mutex);
    if (queue.empty()) return false;
    std::unique_ptr<Queued> entry = std::move(queue.front());
    queue.pop_front();
    std::swap(out, entry->sample);
    if (meta) *meta = entry->meta;
    spare.push_back(std::move(entry));
    return true;
  }

  // Takes the next valid sample of `from` into `out` (swap with the scratch, so buffers are
  // reused). The listener passes the DataReader it is given: it can run before
  // create_datareader() has returned and set `reader`.
  bool take_one(fdds::DataReader* from, T& out, SampleMeta* meta) {
    std::lock_guard<std::mutex> lock(take_mutex);
    fdds::SampleInfo info;
    while (true) {
      const ReturnCode_t rc = from->take_next_sample(&scratch, &info);
      if (rc == ReturnCode_t::RETCODE_NO_DATA) return false;
      if (rc != ReturnCode_t::RETCODE_OK) {
        spdlog::warn("Reader<{}>: take failed (return code {})", topic_name, rc());
        return false;
      }
      if (!info.valid_data) continue;  // a dispose/unregister notification, no data
      if (auto bad = validate(scratch)) {
        rejects.count(*bad);
        continue;
      }
      std::swap(out, scratch);
      if (meta) {
        meta->source_timestamp_ns = to_ns(info.source_timestamp);
        meta->reception_timestamp_ns = to_ns(info.reception_timestamp);
        eprosima::fastrtps::rtps::GUID_t writer;
        eprosima::fastrtps::rtps::iHandle2GUID(writer, info.publication_handle);
        meta->writer_participant = to_guid_prefix(writer.guidPrefix);
      }
      return true;
    }
  }

  void on_subscription_matched(fdds::DataReader*, const fdds::SubscriptionMatchedStatus& status) override {
    peers.update(status.last_publication_handle, status.current_count_change);
    waiters.notify();
  }

  void on_data_available(fdds::DataReader* from) override {
    {
      std::lock_guard<std::mutex> lock(callback_mutex);
      if (closing) return;
      if (!callback) {
        // Rejected samples wake nobody: a flood of them costs the owner nothing.
        if (!drain(from)) return;
      } else {
        bool delivered = false;
        while (take_one(from, callback_sample, nullptr)) {
          ++received;
          delivered = true;
          try {
            callback(callback_sample);
          } catch (const std::exception& e) {
            spdlog::error("Reader<{}>: the sample callback threw: {}", topic_name, e.what());
          } catch (...) {
            spdlog::error("Reader<{}>: the sample callback threw a non-standard exception", topic_name);
          }
        }
        if (!delivered) return;
      }
    }
    waiters.notify();  // after the take or the callbacks: a waiting owner sees what they did
  }
};

template <typename T>
Reader<T>::Reader(Participant& participant, EndpointOptions options) : Reader(participant, Callback{}, std::move(options)) {}

template <typename T>
Reader<T>::Reader(Participant& participant, Callback callback, EndpointOptions options) {
  const std::string topic_name = or_default(options.topic, TopicTraits<T>::kTopic);
  const std::string profile_name = or_default(options.profile, TopicTraits<T>::kProfile);
  impl_ = std::make_unique<Impl>("Reader<" + topic_name + ">");
  impl_->participant = participant.impl();
  impl_->topic_name = topic_name;
  impl_->callback = std::move(callback);

  fdds::TypeSupport type = make_type_support<T>();
  fdds::Topic* topic = impl_->participant->topic(topic_name, type);
  fdds::DataReaderQos qos;
  if (impl_->participant->subscriber->get_datareader_qos_from_profile(profile_name, qos) != ReturnCode_t::RETCODE_OK)
    throw DdsError("data_reader profile '" + profile_name + "' (topic " + topic_name + ") not found in the profiles file");
  if (!options.data_sharing || !type->is_bounded()) qos.data_sharing().off();
  // The queue keeps what the history would, and for the small types at least kMinQueued: a
  // flood of valid but useless samples (stale progress) must not push the useful ones out while
  // the owner is busy for tens of milliseconds (an update). Frames and adapters are large.
  constexpr int32_t kMinQueued = 1024;
  const int32_t depth = qos.history().kind == fdds::KEEP_LAST_HISTORY_QOS ? qos.history().depth
                                                                           : qos.resource_limits().max_samples;
  const bool large = std::is_same_v<T, msg::Observation> || std::is_same_v<T, msg::LoraDelta>;
  impl_->capacity = static_cast<size_t>(std::max<int32_t>(large ? 1 : kMinQueued, depth));
  if constexpr (std::is_same_v<T, msg::Observation>) {
    impl_->scratch.pixels().reserve(msg::MAX_PIXEL_BYTES);
    impl_->callback_sample.pixels().reserve(msg::MAX_PIXEL_BYTES);
  }
  // The listener is attached at creation so no match and no sample slips past it.
  fdds::StatusMask mask = fdds::StatusMask::subscription_matched() << fdds::StatusMask::data_available();
  impl_->reader = impl_->participant->subscriber->create_datareader(topic, qos, impl_.get(), mask);
  if (!impl_->reader)
    throw DdsError("cannot create the reader of " + topic_name + " with profile '" + profile_name +
                   "' (see the Fast DDS errors above)");
}

template <typename T>
Reader<T>::~Reader() {
  if (!impl_ || !impl_->reader) return;
  {
    // Waits for a running callback; later notifications return at once.
    std::lock_guard<std::mutex> lock(impl_->callback_mutex);
    impl_->closing = true;
  }
  impl_->reader->set_listener(nullptr);
  if (impl_->participant->subscriber->delete_datareader(impl_->reader) != ReturnCode_t::RETCODE_OK)
    spdlog::warn("dds: could not delete the reader of {}", impl_->topic_name);
}

template <typename T>
bool Reader<T>::try_take(T& out, SampleMeta* meta) {
  if (impl_->callback) throw std::logic_error("Reader<" + impl_->topic_name + ">: take in callback mode");
  // Only the listener takes from DDS: it runs with the DataReader's own lock held, so a take
  // here under our locks could deadlock against it.
  if (!impl_->pop(out, meta)) return false;
  ++impl_->received;
  return true;
}

template <typename T>
bool Reader<T>::take(T& out, std::chrono::milliseconds timeout, SampleMeta* meta) {
  if (impl_->callback) throw std::logic_error("Reader<" + impl_->topic_name + ">: take in callback mode");
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (true) {
    const uint64_t seen = impl_->waiters.own.count();
    if (try_take(out, meta)) return true;
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return false;
    // Wakes when the listener queued a sample (or a match changed).
    impl_->waiters.own.wait(seen, left);
  }
}

template <typename T>
bool Reader<T>::wait_for_matched(size_t count, std::chrono::milliseconds timeout) const {
  return impl_->waiters.wait_matched([this] { return matched(); }, count, timeout);
}

template <typename T>
void Reader<T>::attach(Waiter& waiter) {
  impl_->waiters.attached.store(&waiter);
}

template <typename T>
size_t Reader<T>::matched() const {
  fdds::SubscriptionMatchedStatus status;
  if (impl_->reader->get_subscription_matched_status(status) != ReturnCode_t::RETCODE_OK) return 0;
  return static_cast<size_t>(std::max(0, status.current_count));
}

template <typename T>
std::vector<GuidPrefix> Reader<T>::matched_participants() const {
  return impl_->peers.list();
}

template <typename T>
uint64_t Reader<T>::received() const {
  return impl_->received.load();
}
template <typename T>
uint64_t Reader<T>::lost() const {
  fdds::SampleLostStatus status;
  const uint64_t dropped = impl_->dropped.load();  // beyond the polling queue's depth
  if (impl_->reader->get_sample_lost_status(status) != ReturnCode_t::RETCODE_OK) return dropped;
  return static_cast<uint64_t>(std::max(0, status.total_count)) + dropped;
}
template <typename T>
uint64_t Reader<T>::reject_count() const {
  return impl_->rejects.total();
}
template <typename T>
std::map<std::string, uint64_t> Reader<T>::rejects_by_reason() const {
  return impl_->rejects.by_reason();
}
template <typename T>
const std::string& Reader<T>::topic() const {
  return impl_->topic_name;
}

#define TTVLA_DDS_DEFINE_ENDPOINTS(Type) \
  template class Writer<msg::Type>;      \
  template class Reader<msg::Type>;
TTVLA_DDS_DEFINE_ENDPOINTS(Observation)
TTVLA_DDS_DEFINE_ENDPOINTS(Action)
TTVLA_DDS_DEFINE_ENDPOINTS(Progress)
TTVLA_DDS_DEFINE_ENDPOINTS(LoraDelta)
TTVLA_DDS_DEFINE_ENDPOINTS(EpisodeCommand)
TTVLA_DDS_DEFINE_ENDPOINTS(EpisodeStatus)
TTVLA_DDS_DEFINE_ENDPOINTS(SimState)
#undef TTVLA_DDS_DEFINE_ENDPOINTS

}  // namespace ttvla::dds
