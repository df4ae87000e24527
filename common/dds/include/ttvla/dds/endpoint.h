// Typed DDS endpoints over the topics of the contract (idl/ttvla.idl): Writer<T> and Reader<T>
// for T in ttvla::msg {Observation, Action, Progress, LoraDelta, EpisodeCommand, EpisodeStatus,
// SimState}. QoS comes from the XML profile of the topic (both sides), every sample is validated
// (validate.h) on both sides, and invalid incoming samples are counted per reason, logged (the
// first few per reason) and never handed to user code.
//
//   Writer<msg::Observation> frames(participant);                 // ttvla/observation, lockstep QoS
//   auto& obs = frames.sample();  /* fill obs */  frames.write(obs);  // no per-call allocation
//
//   Reader<msg::Action> actions(participant);
//   msg::Action a;
//   if (actions.take(a, std::chrono::milliseconds(100))) { ... }
//
//   Reader<msg::LoraDelta> deltas(participant, [](const msg::LoraDelta& d) { ... });  // callback
#pragma once

#include <ttvla/dds/participant.h>
#include <ttvla/dds/topics.h>
#include <ttvla/dds/validate.h>
#include <ttvla/dds/waiter.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace ttvla::dds {

struct EndpointOptions {
  std::string topic;          // empty: TopicTraits<T>::kTopic
  std::string profile;        // empty: TopicTraits<T>::kProfile (same name for writer and reader)
  bool data_sharing = true;   // false: turn data sharing off whatever the profile says
};

// Timestamps of a received sample (ns since the Unix epoch, CLOCK_REALTIME).
struct SampleMeta {
  int64_t source_timestamp_ns = 0;     // when the writer wrote it
  int64_t reception_timestamp_ns = 0;  // when this reader received it
  GuidPrefix writer_participant{};     // the participant whose writer wrote it
};

// Reject counters shared by writers and readers (thread-safe).
class RejectStats {
 public:
  explicit RejectStats(std::string where);
  // Counts the rejection and logs it if it is one of the first kLoggedPerReason of its reason.
  void count(const Rejection& rejection);
  uint64_t total() const;
  std::map<std::string, uint64_t> by_reason() const;
  // "reason n, reason n" (by reason), or "none": what a service prints when it shuts down.
  std::string summary() const;

  static constexpr uint64_t kLoggedPerReason = 5;

 private:
  struct State;
  std::string where_;
  std::shared_ptr<State> state_;
};

template <typename T>
class Writer {
 public:
  explicit Writer(Participant& participant, EndpointOptions options = {});
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  // Validates and publishes; false (logged, counted in reject_count()) when the sample is invalid
  // or DDS refused it. Plain types (no strings or sequences) are written through a loan of the
  // writer's pool.
  // Thread-safe (sample() is a single object: fill it from one thread at a time).
  [[nodiscard]] bool write(const T& sample);

  // A reusable sample owned by the writer with schema_version set and, for Observation, pixel
  // storage for the largest frame reserved: fill it and write() it to publish without heap
  // allocation per call.
  T& sample();

  // Blocks until at least `count` readers are matched or `timeout` passes; returns whether they
  // are. Matching is per side: a VOLATILE sample reaches only readers matched by *this writer*
  // when it is written (a reader seeing the writer first is not enough).
  bool wait_for_matched(size_t count, std::chrono::milliseconds timeout) const;
  size_t matched() const;
  // From now on, every match change notifies `waiter` (which must outlive this writer).
  void attach(Waiter& waiter);
  // The participants whose readers this writer has matched, and a wait for one of them.
  std::vector<GuidPrefix> matched_participants() const;
  bool wait_for_match_with(const GuidPrefix& participant, std::chrono::milliseconds timeout) const;

  uint64_t written() const;  // samples accepted by DDS
  uint64_t reject_count() const;
  std::map<std::string, uint64_t> rejects_by_reason() const;
  const std::string& topic() const;
  // Whether data sharing is enabled for this writer (bounded type, not turned off); with
  // AUTOMATIC it is used for readers on this host and the transports serve the others.
  bool data_sharing() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

template <typename T>
class Reader {
 public:
  using Callback = std::function<void(const T&)>;

  // Polling mode: take() / try_take(). The listener takes every sample as it arrives, validates
  // it and queues the valid ones (as many as the QoS history depth; at least 1,024 of a type
  // other than Observation and LoraDelta), so invalid or useless samples do not crowd useful
  // ones out while the owner is busy.
  explicit Reader(Participant& participant, EndpointOptions options = {});
  // Callback mode: `callback` runs on a DDS thread for each valid sample (keep it short; an
  // exception it throws is logged and swallowed). take()/try_take() throw std::logic_error.
  Reader(Participant& participant, Callback callback, EndpointOptions options = {});
  ~Reader();
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  // Blocks until a valid sample is available or `timeout` passes. `out` is only assigned when
  // the call returns true (reuse one `out` to avoid allocation).
  bool take(T& out, std::chrono::milliseconds timeout, SampleMeta* meta = nullptr);
  // Non-blocking take of the next valid sample.
  bool try_take(T& out, SampleMeta* meta = nullptr);

  bool wait_for_matched(size_t count, std::chrono::milliseconds timeout) const;
  size_t matched() const;
  // From now on, every arriving sample (polling mode) and match change notifies `waiter`, which
  // must outlive this reader: a thread serving several endpoints blocks in it (waiter.h).
  void attach(Waiter& waiter);
  // The participants whose writers this reader has matched.
  std::vector<GuidPrefix> matched_participants() const;

  uint64_t received() const;      // valid samples handed to user code
  // Samples DDS reports lost (best effort gaps, overwritten) and, polling, valid samples dropped
  // beyond the reader's queue (its QoS history depth) while the owner did not take them.
  uint64_t lost() const;
  uint64_t reject_count() const;  // invalid samples dropped
  std::map<std::string, uint64_t> rejects_by_reason() const;
  const std::string& topic() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The answering side of a lockstep request/answer pair: a policy's actions answering the sim's
// observations or states. Each side sees only its own half of a match, and a VOLATILE sample
// written before the receiving half exists never arrives. So the answer writer is created only
// once our reader of requests has matched a writer: a requester that waits until one
// participant has both a reader of its requests and a writer of answers matched then knows our
// reader is ready. An answer waits, bounded, until our writer has matched the requester's own
// reader (another reader of answers, a learner or a recorder, says nothing about the requester).
template <typename Answer>
class AnswerWriter {
 public:
  explicit AnswerWriter(Participant& participant) : participant_(participant) {}

  // The writer, once open, notifies `waiter` of its matches (see Writer::attach).
  void attach(Waiter& waiter) {
    waiter_ = &waiter;
    if (writer_) writer_->attach(waiter);
  }

  // Call from the request loop before each take: opens the writer once `requests` has matched.
  template <typename Request>
  void open_once_matched(const Reader<Request>& requests) {
    if (!writer_ && requests.matched() > 0) open();
  }
  bool is_open() const { return writer_ != nullptr; }

  // The writer for the answer to a request just taken from `requester` (SampleMeta's
  // writer_participant), opened now if the take matched and received within one wait, after
  // waiting up to `timeout` for it to match the requester: a write before that is lost to it,
  // and the requester's own timeout then names the missing answer.
  Writer<Answer>& ready(const GuidPrefix& requester, std::chrono::milliseconds timeout) {
    if (!writer_) open();
    writer_->wait_for_match_with(requester, timeout);
    return *writer_;
  }

 private:
  void open() {
    writer_ = std::make_unique<Writer<Answer>>(participant_);
    if (waiter_) writer_->attach(*waiter_);
  }

  Participant& participant_;
  Waiter* waiter_ = nullptr;
  std::unique_ptr<Writer<Answer>> writer_;
};

#define TTVLA_DDS_DECLARE_ENDPOINTS(Type) \
  extern template class Writer<msg::Type>; \
  extern template class Reader<msg::Type>;
TTVLA_DDS_DECLARE_ENDPOINTS(Observation)
TTVLA_DDS_DECLARE_ENDPOINTS(Action)
TTVLA_DDS_DECLARE_ENDPOINTS(Progress)
TTVLA_DDS_DECLARE_ENDPOINTS(LoraDelta)
TTVLA_DDS_DECLARE_ENDPOINTS(EpisodeCommand)
TTVLA_DDS_DECLARE_ENDPOINTS(EpisodeStatus)
TTVLA_DDS_DECLARE_ENDPOINTS(SimState)
#undef TTVLA_DDS_DECLARE_ENDPOINTS

}  // namespace ttvla::dds
