// Replayer: one raw writer per replayed channel, with the QoS profile it was recorded with;
// messages go out in file order, paced by the recorded times, by acknowledgements, or by the
// live services' answers (lockstep).
#include "ttvla/record/record.h"

#include <spdlog/spdlog.h>

#include <condition_variable>
#include <mutex>
#include <set>
#include <thread>
#include <tuple>

namespace ttvla::record {

namespace {

using Clock = std::chrono::steady_clock;
// (answer topic index, episode, step)
using AnswerKey = std::tuple<size_t, uint64_t, uint32_t>;

// The topics whose samples answer an observation, keyed by (episode, step).
const char* const kAnswerTopics[] = {dds::topic::kAction, dds::topic::kProgress};

// (episode_id, step) of an Observation, Action or Progress sample.
bool episode_step(const std::string& topic, const uint8_t* bytes, size_t size, uint64_t& episode, uint32_t& step) {
  auto take = [&](auto sample) {
    if (!decode(bytes, size, sample)) return false;
    episode = sample.episode_id();
    step = sample.step();
    return true;
  };
  if (topic == dds::topic::kObservation) return take(msg::Observation{});
  if (topic == dds::topic::kAction) return take(msg::Action{});
  if (topic == dds::topic::kProgress) return take(msg::Progress{});
  return false;
}

}  // namespace

struct Replayer::Impl {
  ReplayOptions options;
  mcap::Reader reader;
  std::map<uint16_t, std::unique_ptr<dds::RawWriter>> writers;  // by channel id
  std::map<uint16_t, std::string> channel_topics;

  // Lockstep: the answers the recording holds (expected from the live services) and those seen.
  std::vector<std::string> answer_topics;
  std::vector<std::unique_ptr<dds::RawReader>> answer_readers;
  std::set<AnswerKey> expected;
  std::mutex mutex;
  std::condition_variable answered;
  std::set<AnswerKey> seen;

  Impl(const std::string& path, ReplayOptions o) : options(std::move(o)), reader(path) {}

  void on_answer(size_t index, const dds::RawSample& sample) {
    uint64_t episode = 0;
    uint32_t step = 0;
    if (!episode_step(answer_topics[index], sample.bytes, sample.size, episode, step)) return;
    std::lock_guard<std::mutex> lock(mutex);
    seen.emplace(index, episode, step);
    answered.notify_all();
  }

  // Waits until every key of `pending` was seen (each within the answer timeout); returns how
  // many timed out.
  uint64_t wait_answers(std::vector<AnswerKey>& pending) {
    uint64_t missing = 0;
    std::unique_lock<std::mutex> lock(mutex);
    for (const AnswerKey& key : pending) {
      if (!answered.wait_for(lock, options.answer_timeout, [&] { return seen.count(key) > 0; })) {
        ++missing;
        spdlog::warn("replay: no {} for episode {} step {} within {} ms", answer_topics[std::get<0>(key)],
                     std::get<1>(key), std::get<2>(key), options.answer_timeout.count());
      }
      seen.erase(key);
    }
    pending.clear();
    return missing;
  }
};

Replayer::Replayer(dds::Participant& participant, const std::string& path, ReplayOptions options)
    : impl_(std::make_unique<Impl>(path, std::move(options))) {
  Impl& s = *impl_;
  const std::vector<dds::TopicSpec> selected = select_topics(s.options.topics);
  auto is_selected = [&](const std::string& topic) {
    for (const auto& spec : selected)
      if (spec.topic == topic) return true;
    return false;
  };
  for (const auto& [id, channel] : s.reader.channels()) {
    const dds::TopicSpec* spec = dds::find_contract_topic(channel.topic);
    if (!spec || !is_selected(channel.topic)) continue;  // the camera view, other topics, not selected
    if (channel.message_encoding != "cdr")
      throw mcap::McapError(path + ": channel " + channel.topic + " has message encoding '" + channel.message_encoding +
                            "', not cdr");
    auto profile = channel.metadata.find("qos_profile");
    s.writers[id] = std::make_unique<dds::RawWriter>(participant, *spec,
                                                     profile != channel.metadata.end() ? profile->second : "");
    s.channel_topics[id] = channel.topic;
  }
  if (s.writers.empty()) spdlog::warn("replay: {} has no channel of the selected topics", path);

  if (s.options.mode == ReplayMode::kLockstep) {
    for (const char* topic : kAnswerTopics) {
      bool replayed = false;
      for (const auto& [id, name] : s.channel_topics) replayed |= name == topic;
      if (replayed) continue;
      const size_t index = s.answer_topics.size();
      s.answer_topics.push_back(topic);
      s.answer_readers.push_back(std::make_unique<dds::RawReader>(
          participant, *dds::find_contract_topic(topic),
          [this, index](const dds::RawSample& sample) { impl_->on_answer(index, sample); }));
    }
    // The answers to expect are the ones the recording holds.
    mcap::MessageView m;
    while (s.reader.next(m)) {
      const auto channel = s.reader.channels().find(m.channel_id);
      if (channel == s.reader.channels().end()) continue;
      for (size_t i = 0; i < s.answer_topics.size(); ++i) {
        uint64_t episode = 0;
        uint32_t step = 0;
        if (channel->second.topic == s.answer_topics[i] && episode_step(s.answer_topics[i], m.data, m.size, episode, step))
          s.expected.emplace(i, episode, step);
      }
    }
    s.reader.rewind();
  }
}

Replayer::~Replayer() = default;

ReplayReport Replayer::run(const std::atomic<bool>* stop) {
  Impl& s = *impl_;
  ReplayReport report;
  for (auto& [id, writer] : s.writers)
    if (s.options.wait_for_readers > 0 && !writer->wait_for_matched(s.options.wait_for_readers, s.options.match_timeout))
      spdlog::warn("replay: {} has {} of {} readers after {} ms; replaying anyway", writer->spec().topic,
                   writer->matched(), s.options.wait_for_readers, s.options.match_timeout.count());
  // Lockstep waits only for answers of services that are there.
  for (size_t i = 0; i < s.answer_readers.size(); ++i)
    if (!s.answer_readers[i]->matched())
      spdlog::info("replay: no live publisher of {}: not waiting for its answers", s.answer_topics[i]);

  const uint64_t first_ns = s.reader.statistics().message_start_time_ns;
  const uint64_t start_ns = first_ns + static_cast<uint64_t>(s.options.start_s.value_or(0.0) * 1e9);
  const uint64_t end_ns = s.options.end_s ? first_ns + static_cast<uint64_t>(*s.options.end_s * 1e9) : UINT64_MAX;
  const Clock::time_point wall_start = Clock::now();
  std::optional<uint64_t> replay_first_ns, replay_last_ns;
  std::vector<AnswerKey> pending;

  mcap::MessageView m;
  while (s.reader.next(m)) {
    if (stop && stop->load()) break;
    auto writer = s.writers.find(m.channel_id);
    if (writer == s.writers.end() || m.log_time_ns < start_ns || m.log_time_ns > end_ns) continue;
    const std::string& topic = s.channel_topics[m.channel_id];
    if (!replay_first_ns) replay_first_ns = m.log_time_ns;
    replay_last_ns = m.log_time_ns;

    if (s.options.mode == ReplayMode::kRecorded) {
      const double offset_s = double(m.log_time_ns - *replay_first_ns) * 1e-9 / s.options.rate;
      std::this_thread::sleep_until(wall_start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(offset_s)));
    }
    uint64_t episode = 0;
    uint32_t step = 0;
    const bool is_observation = topic == dds::topic::kObservation && episode_step(topic, m.data, m.size, episode, step);
    if (s.options.mode == ReplayMode::kLockstep && is_observation) {
      // The previous observation's answers come first: a service may need messages that follow
      // that observation in the file (an adapter) before it can answer.
      report.answers_missing += s.wait_answers(pending);
      for (size_t i = 0; i < s.answer_topics.size(); ++i)
        if (s.answer_readers[i]->matched() && s.expected.count({i, episode, step})) pending.emplace_back(i, episode, step);
    }
    if (!writer->second->write(m.data, m.size)) spdlog::warn("replay: DDS refused a {} sample", topic);
    ++report.published[topic];
    if (s.options.mode != ReplayMode::kRecorded) writer->second->wait_for_acknowledgments(s.options.match_timeout);
  }
  if (s.options.mode == ReplayMode::kLockstep) report.answers_missing += s.wait_answers(pending);
  for (auto& [id, writer] : s.writers) writer->wait_for_acknowledgments(s.options.match_timeout);
  report.wall_s = std::chrono::duration<double>(Clock::now() - wall_start).count();
  if (replay_first_ns) report.recorded_s = double(*replay_last_ns - *replay_first_ns) * 1e-9;
  return report;
}

}  // namespace ttvla::record
