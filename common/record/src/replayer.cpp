// Replayer: one raw writer per replayed channel, with the QoS profile it was recorded with.
// kRecorded and kFast publish in file order, paced by the recorded times or by acknowledgements.
// kLockstep publishes in causal order and waits for the live services' answers:
//
// The recorder receives each topic on its own path, so its file order can put an answer before
// its cause (progress of step 3 logged before the sim state of step 3 that produced it). Lockstep
// therefore orders messages by their place in the loop instead: each message gets a key (episode
// rank by first appearance in the file, step, topic order within a step), and a window of a few
// steps is sorted by it as the file is read. Per step the order is: observation, sim state,
// progress, adapter, action, status (an episode's command comes before its step 0; an adapter
// learned from steps up to s belongs to step s + 1, where the inference service must act with it).
// Before each pacing message (observation, or sim state when observations are not replayed) at
// (episode, step), every recorded answer of an earlier step must have come from the live services.
#include "ttvla/record/record.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <condition_variable>
#include <mutex>
#include <set>
#include <thread>
#include <tuple>
#include <type_traits>

namespace ttvla::record {

namespace {

using Clock = std::chrono::steady_clock;
// (episode rank, step): where a message belongs in the loop; compared lexicographically.
using LoopKey = std::pair<int64_t, int64_t>;
// (answer topic index, episode id, step or adapter version): identifies one answer.
using AnswerKey = std::tuple<size_t, uint64_t, uint32_t>;

// The topics whose samples answer the services' inputs: actions and progress per step, adapters
// per version.
const char* const kAnswerTopics[] = {dds::topic::kAction, dds::topic::kProgress, dds::topic::kLoraDelta};
// Topic order within a step (lockstep).
const char* const kStepOrder[] = {dds::topic::kEpisodeCommand, dds::topic::kObservation, dds::topic::kSimState,
                                  dds::topic::kProgress,       dds::topic::kLoraDelta,   dds::topic::kAction,
                                  dds::topic::kEpisodeStatus};
// Steps a message may be logged late relative to others (lockstep's sorting window).
constexpr int64_t kReorderWindowSteps = 3;

int step_order(const std::string& topic) {
  for (int i = 0; i < static_cast<int>(std::size(kStepOrder)); ++i)
    if (topic == kStepOrder[i]) return i;
  return static_cast<int>(std::size(kStepOrder));
}

// Where a sample belongs: its episode id, its step in the loop (-1 for an episode command, s + 1
// for an adapter learned from steps up to s, 0 for a reset adapter) and the id of the answer it
// is (step, or the version of an adapter). False for bytes that do not decode.
struct SampleKey {
  uint64_t episode = 0;
  int64_t loop_step = 0;
  uint32_t answer_id = 0;
};
bool sample_key(const std::string& topic, const uint8_t* bytes, size_t size, SampleKey& key) {
  auto take = [&](auto sample) {
    if (!decode(bytes, size, sample)) return false;
    key.episode = sample.episode_id();
    using T = decltype(sample);
    if constexpr (std::is_same_v<T, msg::LoraDelta>) {
      key.answer_id = sample.version();
      key.loop_step = sample.version() == 0 ? 0 : int64_t{sample.after_step()} + 1;
    } else if constexpr (std::is_same_v<T, msg::EpisodeCommand>) {
      key.loop_step = -1;
    } else {
      key.answer_id = sample.step();
      key.loop_step = sample.step();
    }
    return true;
  };
  if (topic == dds::topic::kObservation) return take(msg::Observation{});
  if (topic == dds::topic::kSimState) return take(msg::SimState{});
  if (topic == dds::topic::kAction) return take(msg::Action{});
  if (topic == dds::topic::kProgress) return take(msg::Progress{});
  if (topic == dds::topic::kLoraDelta) return take(msg::LoraDelta{});
  if (topic == dds::topic::kEpisodeCommand) return take(msg::EpisodeCommand{});
  if (topic == dds::topic::kEpisodeStatus) return take(msg::EpisodeStatus{});
  return false;
}

// A message read ahead by lockstep, waiting for its turn.
struct Queued {
  LoopKey key;
  int order = 0;           // step_order of its topic
  uint64_t position = 0;   // in the file: ties keep file order
  uint16_t channel_id = 0;
  uint64_t log_time_ns = 0;
  std::vector<uint8_t> bytes;
  bool operator<(const Queued& o) const {
    return std::tie(key, order, position) < std::tie(o.key, o.order, o.position);
  }
};

}  // namespace

struct Replayer::Impl {
  ReplayOptions options;
  mcap::Reader reader;
  std::map<uint16_t, std::unique_ptr<dds::RawWriter>> writers;  // by channel id
  std::map<uint16_t, std::string> channel_topics;

  // Lockstep: episode ranks, the pacing topic, the answers the recording holds (by the loop key
  // of the step they answer) and those seen from the live services.
  std::map<uint64_t, int64_t> episode_rank;
  std::string pacer_topic;
  std::vector<std::string> answer_topics;
  std::vector<std::pair<LoopKey, AnswerKey>> expected;  // sorted by LoopKey
  std::mutex mutex;
  std::condition_variable answered;
  std::set<AnswerKey> seen;
  // options.answers_path: the answers as they arrive (under `mutex`).
  std::unique_ptr<mcap::Writer> answers;
  std::vector<uint16_t> answer_channels;  // by answer topic index
  // Last: destroyed first, so that no callback runs on the members above once they are gone.
  std::vector<std::unique_ptr<dds::RawReader>> answer_readers;

  Impl(const std::string& path, ReplayOptions o) : options(std::move(o)), reader(path) {}

  void on_answer(size_t index, const dds::RawSample& sample) {
    SampleKey key;
    if (!sample_key(answer_topics[index], sample.bytes, sample.size, key)) return;
    std::lock_guard<std::mutex> lock(mutex);
    if (answers) {
      const auto now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
          std::chrono::system_clock::now().time_since_epoch()).count();
      answers->write(answer_channels[index], static_cast<uint32_t>(sample.writer_sequence), static_cast<uint64_t>(now_ns),
                     static_cast<uint64_t>(sample.source_timestamp_ns), sample.bytes, sample.size);
    }
    seen.emplace(index, key.episode, key.answer_id);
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
        spdlog::warn("replay: no {} {} {} of episode {} within {} ms", answer_topics[std::get<0>(key)],
                     answer_topics[std::get<0>(key)] == dds::topic::kLoraDelta ? "version" : "for step",
                     std::get<2>(key), std::get<1>(key), options.answer_timeout.count());
      }
      seen.erase(key);
    }
    pending.clear();
    return missing;
  }

  LoopKey loop_key(const SampleKey& key) const { return {episode_rank.at(key.episode), key.loop_step}; }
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
  if (s.options.mode != ReplayMode::kLockstep) return;

  std::set<std::string> replayed;
  for (const auto& [id, name] : s.channel_topics) replayed.insert(name);
  s.pacer_topic = replayed.count(dds::topic::kObservation) ? dds::topic::kObservation : dds::topic::kSimState;
  if (!s.options.answers_path.empty()) s.answers = std::make_unique<mcap::Writer>(s.options.answers_path);
  uint16_t answer_schema = 0;
  for (const char* topic : kAnswerTopics) {
    if (replayed.count(topic)) continue;
    const size_t index = s.answer_topics.size();
    const dds::TopicSpec& spec = *dds::find_contract_topic(topic);
    s.answer_topics.push_back(topic);
    if (s.answers) {
      answer_schema = s.answers->add_schema(spec.type_name, "omgidl", contract_idl());
      s.answer_channels.push_back(s.answers->add_channel(answer_schema, topic, "cdr", channel_metadata(participant, spec)));
    }
    s.answer_readers.push_back(std::make_unique<dds::RawReader>(
        participant, spec, [this, index](const dds::RawSample& sample) { impl_->on_answer(index, sample); }));
  }
  // One pass: episode ranks and the answers the recording holds, with the step they belong to.
  mcap::MessageView m;
  while (s.reader.next(m)) {
    const auto channel = s.reader.channels().find(m.channel_id);
    if (channel == s.reader.channels().end()) continue;
    SampleKey key;
    if (!sample_key(channel->second.topic, m.data, m.size, key)) continue;
    s.episode_rank.emplace(key.episode, static_cast<int64_t>(s.episode_rank.size()));
    for (size_t i = 0; i < s.answer_topics.size(); ++i)
      if (channel->second.topic == s.answer_topics[i])
        s.expected.emplace_back(s.loop_key(key), AnswerKey{i, key.episode, key.answer_id});
  }
  std::stable_sort(s.expected.begin(), s.expected.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  s.reader.rewind();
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
  bool answering = false;
  for (size_t i = 0; i < s.answer_readers.size(); ++i) {
    answering |= s.answer_readers[i]->matched() > 0;
    if (!s.answer_readers[i]->matched())
      spdlog::info("replay: no live publisher of {}: not waiting for its answers", s.answer_topics[i]);
  }
  // A service's writer learns of our answer readers a little after they learned of it, and DDS
  // shows that only on the writer's side; what it writes in between never reaches them.
  if (answering) std::this_thread::sleep_for(s.options.discovery_settle);

  const uint64_t first_ns = s.reader.statistics().message_start_time_ns;
  const uint64_t start_ns = first_ns + static_cast<uint64_t>(s.options.start_s.value_or(0.0) * 1e9);
  const uint64_t end_ns = s.options.end_s ? first_ns + static_cast<uint64_t>(*s.options.end_s * 1e9) : UINT64_MAX;
  const Clock::time_point wall_start = Clock::now();
  std::optional<uint64_t> replay_first_ns, replay_last_ns;

  auto publish = [&](uint16_t channel_id, const uint8_t* data, size_t size) {
    auto& writer = s.writers.at(channel_id);
    const std::string& topic = s.channel_topics[channel_id];
    if (!writer->write(data, size)) spdlog::warn("replay: DDS refused a {} sample", topic);
    ++report.published[topic];
    if (s.options.mode != ReplayMode::kRecorded) writer->wait_for_acknowledgments(s.options.match_timeout);
  };

  // Lockstep: the answers due before the pacing message at `key` (those of earlier steps, and
  // never those of steps before the first replayed pacing message).
  std::vector<AnswerKey> pending;
  size_t next_expected = 0;
  std::optional<LoopKey> first_pacer;
  auto wait_due = [&](LoopKey key, bool inclusive) {
    for (; next_expected < s.expected.size(); ++next_expected) {
      const auto& [answer_step, answer] = s.expected[next_expected];
      if (inclusive ? answer_step > key : answer_step >= key) break;
      if (first_pacer && answer_step >= *first_pacer && s.answer_readers[std::get<0>(answer)]->matched())
        pending.push_back(answer);
    }
    report.answers_missing += s.wait_answers(pending);
  };
  std::set<Queued> window;
  std::optional<LoopKey> last_pacer;
  auto release = [&](const Queued& q) {
    if (s.channel_topics[q.channel_id] == s.pacer_topic) {
      if (!first_pacer) first_pacer = q.key;
      wait_due(q.key, false);
      last_pacer = q.key;
    }
    publish(q.channel_id, q.bytes.data(), q.bytes.size());
  };

  mcap::MessageView m;
  LoopKey frontier{-1, -1};  // lockstep: the latest loop key read
  for (uint64_t position = 0; s.reader.next(m); ++position) {
    if (stop && stop->load()) break;
    if (m.log_time_ns > end_ns) break;  // the file is in log-time order
    auto writer = s.writers.find(m.channel_id);
    if (writer == s.writers.end() || m.log_time_ns < start_ns) continue;
    const std::string& topic = s.channel_topics[m.channel_id];
    if (!replay_first_ns) replay_first_ns = m.log_time_ns;
    replay_last_ns = m.log_time_ns;

    if (s.options.mode == ReplayMode::kRecorded) {
      const double offset_s = double(m.log_time_ns - *replay_first_ns) * 1e-9 / s.options.rate;
      std::this_thread::sleep_until(wall_start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(offset_s)));
    }
    if (s.options.mode != ReplayMode::kLockstep) {
      publish(m.channel_id, m.data, m.size);
      continue;
    }
    SampleKey key;
    if (!sample_key(topic, m.data, m.size, key)) {
      spdlog::warn("replay: a {} message at log time {} does not decode; skipped", topic, m.log_time_ns);
      continue;
    }
    const LoopKey loop = s.loop_key(key);
    window.insert(Queued{loop, step_order(topic), position, m.channel_id, m.log_time_ns,
                         std::vector<uint8_t>(m.data, m.data + m.size)});
    frontier = std::max(frontier, loop);
    // Messages far enough behind what has been read can no longer be overtaken.
    while (!window.empty()) {
      const LoopKey& k = window.begin()->key;
      const bool behind = k.first < frontier.first ? frontier.second >= kReorderWindowSteps - 1 || frontier.first > k.first + 1
                                                   : frontier.second - k.second >= kReorderWindowSteps;
      if (!behind) break;
      release(*window.begin());
      window.erase(window.begin());
    }
  }
  for (const Queued& q : window) {
    if (stop && stop->load()) break;
    release(q);
  }
  if (s.options.mode == ReplayMode::kLockstep && last_pacer) wait_due(*last_pacer, true);
  for (auto& [id, writer] : s.writers) writer->wait_for_acknowledgments(s.options.match_timeout);
  if (s.answers) {
    std::lock_guard<std::mutex> lock(s.mutex);
    s.answers->close();
    s.answers.reset();  // answers arriving from now on are not written
  }
  report.wall_s = std::chrono::duration<double>(Clock::now() - wall_start).count();
  if (replay_first_ns) report.recorded_s = double(*replay_last_ns - *replay_first_ns) * 1e-9;
  return report;
}

}  // namespace ttvla::record
