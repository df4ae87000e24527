// `ttvla record`, `ttvla replay`, `ttvla topic list|echo|hz` and `ttvla mcap
// info|verify|recover|diff`: what crosses the wire, recorded to MCAP, played back and inspected.
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <set>
#include <thread>

#include "commands.h"
#include "process.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/dds/domain_lease.h"
#include "ttvla/dds/participant.h"
#include "ttvla/dds/raw.h"
#include "ttvla/record/record.h"

namespace ttvla::cli {

namespace {

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start <= text.size()) {
    const size_t comma = text.find(',', start);
    const std::string item = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (!item.empty()) out.push_back(item);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

// Runs `argv` with this process's stdio and environment; returns its exit code (128 + signal).
int run_child(const std::vector<std::string>& argv, const std::atomic<bool>& stop) {
  LaunchOptions launch;
  launch.search_path = true;
  ChildProcess child(argv[0], std::vector<std::string>(argv.begin() + 1, argv.end()), launch);
  bool signalled = false;
  while (child.running()) {
    if (stop.load() && !signalled) {
      child.signal(SIGTERM);  // the child's own clean shutdown; the recording is closed after it
      signalled = true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return *child.exit_code();
}

void print_counts(const record::Recorder& recorder) {
  const record::WriterStats writer = recorder.writer_stats();
  std::fprintf(stderr, "record: %s, %.1f MiB; the writer took %.1f MiB in %.2f CPU-s (%.2f ms per MiB), its queue at most %.1f MiB\n",
               recorder.path().c_str(), recorder.bytes_written() / 1048576.0, writer.input_bytes / 1048576.0, writer.cpu_s,
               writer.input_bytes ? 1e3 * writer.cpu_s / (writer.input_bytes / 1048576.0) : 0.0,
               writer.queue_peak_bytes / 1048576.0);
  for (const auto& [topic, c] : recorder.counts())
    std::fprintf(stderr, "  %-28s %8llu written  %llu dropped  %llu lost\n", topic.c_str(),
                 static_cast<unsigned long long>(c.written), static_cast<unsigned long long>(c.dropped),
                 static_cast<unsigned long long>(c.lost));
}

struct RecordOptions {
  std::string out;
  std::string topics;
  bool no_images = false;
  bool no_transforms = false;
  double duration_s = 0;
  int zstd_level = 1;
  std::string priority = "low";
  std::vector<std::string> command;
};

void run_record(const RecordOptions& o) {
  install_shutdown_handlers();
  // The child (an eval run, say) must use the recorder's domain: pin one and pass it on. A run of
  // its own gets a leased domain (as `ttvla eval` does) unless TTVLA_DOMAIN names one; recording
  // the live graph, the domain is TTVLA_DOMAIN's, else 0.
  dds::DomainLease lease;
  const uint32_t domain = o.command.empty() ? dds::domain_id_from_env(0) : dds::domain_from_env_or_lease(lease);
  setenv("TTVLA_DOMAIN", std::to_string(domain).c_str(), 1);
  record::RecorderOptions options;
  options.topics = split_list(o.topics);
  options.images = !o.no_images;
  options.transforms = !o.no_transforms;
  options.mcap.zstd_level = o.zstd_level;
  options.idle_while_ahead = o.priority == "low";
  // Recording yields to the control loop: the participant and the recorder are made on a thread
  // of lower priority, so every thread they start (DDS receive and event threads, the writer)
  // inherits it; this thread, and the child it starts, keep the caller's. Low (nice 10) still
  // reads promptly, and compresses SCHED_IDLE while its queue is short (RecorderOptions). The
  // DDS threads are never SCHED_IDLE: with them so, a lockstep loop stalled for good (the
  // inference service stopped answering mid-episode, once in eight runs;
  // docs/notes/2026-12-results-history.md).
  std::unique_ptr<dds::Participant> participant_holder;
  std::unique_ptr<record::Recorder> recorder_holder;
  std::exception_ptr failure;
  std::thread([&] {
    try {
      int lowered = 0;
      if (o.priority == "low") lowered = setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), 10);
      if (lowered != 0) std::fprintf(stderr, "record: cannot lower the recorder's priority: %s\n", std::strerror(errno));
      participant_holder = std::make_unique<dds::Participant>(dds::ParticipantOptions{.name = "ttvla-record"});
      recorder_holder = std::make_unique<record::Recorder>(*participant_holder, o.out, options);
    } catch (...) {
      failure = std::current_exception();
    }
  }).join();
  if (failure) std::rethrow_exception(failure);
  dds::Participant& participant = *participant_holder;
  record::Recorder& recorder = *recorder_holder;
  std::fprintf(stderr, "record: recording domain %u, partition '%s' to %s%s\n", domain, participant.partition().c_str(),
               o.out.c_str(), o.command.empty() ? " (Ctrl-C stops)" : "");
  int code = 0;
  std::atomic<bool> stop{false};
  std::thread watcher([&] {
    while (!stop.load()) {
      if (wait_for_shutdown(std::chrono::milliseconds(100))) stop = true;
    }
  });
  const auto start = std::chrono::steady_clock::now();
  if (!o.command.empty()) {
    // Give discovery a moment so the child's first samples find the recorder's readers.
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    code = run_child(o.command, stop);
    // Samples in flight when the child ended.
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
  } else {
    while (!stop.load()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      if (o.duration_s > 0 && std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() >= o.duration_s)
        break;
    }
  }
  stop = true;
  watcher.join();
  recorder.stop();
  print_counts(recorder);
  if (code != 0) throw std::runtime_error("the recorded command exited with " + std::to_string(code));
}

struct ReplayCliOptions {
  std::string file;
  std::string topics;
  double rate = 1.0;
  bool fast = false, lockstep = false;
  double start_s = -1, end_s = -1;
  size_t wait_for_readers = 0;
  std::string answers_out;
};

void run_replay(const ReplayCliOptions& o) {
  if (o.fast && o.lockstep) throw std::invalid_argument("--fast and --lockstep exclude each other");
  if (!(o.rate > 0)) throw std::invalid_argument("--rate must be > 0, got " + std::to_string(o.rate));
  install_shutdown_handlers();
  dds::Participant participant({.name = "ttvla-replay"});
  record::ReplayOptions options;
  options.mode = o.fast ? record::ReplayMode::kFast : o.lockstep ? record::ReplayMode::kLockstep : record::ReplayMode::kRecorded;
  options.rate = o.rate;
  options.topics = split_list(o.topics);
  if (o.start_s >= 0) options.start_s = o.start_s;
  if (o.end_s >= 0) options.end_s = o.end_s;
  options.wait_for_readers = o.wait_for_readers;
  if (!o.answers_out.empty() && !o.lockstep) throw std::invalid_argument("--answers-out needs --lockstep");
  options.answers_path = o.answers_out;
  record::Replayer replayer(participant, o.file, options);
  std::atomic<bool> stop{false};
  std::thread watcher([&] {
    while (!stop.load())
      if (wait_for_shutdown(std::chrono::milliseconds(100))) stop = true;
  });
  const record::ReplayReport report = replayer.run(&stop);
  stop = true;
  watcher.join();
  uint64_t total = 0;
  for (const auto& [topic, n] : report.published) {
    std::fprintf(stderr, "  %-28s %8llu published\n", topic.c_str(), static_cast<unsigned long long>(n));
    total += n;
  }
  std::fprintf(stderr, "replay: %llu messages in %.2f s (recorded over %.2f s)%s\n", static_cast<unsigned long long>(total),
               report.wall_s, report.recorded_s,
               report.answers_missing ? (", " + std::to_string(report.answers_missing) + " answers missing").c_str() : "");
}

// `topic echo`: one JSON line per sample.
void run_echo(const std::string& topic, int count) {
  install_shutdown_handlers();
  const auto specs = record::select_topics({topic});
  dds::Participant participant({.name = "ttvla-topic"});
  std::mutex mutex;
  int printed = 0;
  dds::RawReader reader(participant, specs[0], [&](const dds::RawSample& sample) {
    std::lock_guard<std::mutex> lock(mutex);
    if (count > 0 && printed >= count) return;
    std::string line;
    try {
      line = record::to_json(specs[0], sample.bytes, sample.size).dump();
    } catch (const std::exception& e) {
      line = nlohmann::json{{"undecodable", e.what()}}.dump();
    }
    std::printf("%s\n", line.c_str());
    std::fflush(stdout);
    if (count > 0 && ++printed >= count) request_shutdown();
  });
  wait_for_shutdown(std::chrono::hours(24 * 365));
}

// `topic hz`: samples per second over a sliding window, printed every second.
void run_hz(const std::string& topic, double window_s) {
  install_shutdown_handlers();
  const auto specs = record::select_topics({topic});
  dds::Participant participant({.name = "ttvla-topic"});
  using Clock = std::chrono::steady_clock;
  std::mutex mutex;
  std::vector<Clock::time_point> stamps;
  uint64_t bytes = 0;
  dds::RawReader reader(participant, specs[0], [&](const dds::RawSample& sample) {
    std::lock_guard<std::mutex> lock(mutex);
    stamps.push_back(Clock::now());
    bytes += sample.size;
  });
  while (!wait_for_shutdown(std::chrono::milliseconds(1000))) {
    std::lock_guard<std::mutex> lock(mutex);
    const auto cutoff = Clock::now() - std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(window_s));
    stamps.erase(stamps.begin(), std::lower_bound(stamps.begin(), stamps.end(), cutoff));
    if (stamps.size() < 2) {
      std::printf("%s: no samples in the last %.0f s\n", specs[0].topic.c_str(), window_s);
    } else {
      std::vector<double> gaps_ms;
      for (size_t i = 1; i < stamps.size(); ++i) gaps_ms.push_back(std::chrono::duration<double, std::milli>(stamps[i] - stamps[i - 1]).count());
      const double span_s = std::chrono::duration<double>(stamps.back() - stamps.front()).count();
      std::printf("%s: %.2f Hz  gap min %.1f / median %.1f / max %.1f ms  (%zu samples, %.1f MiB so far)\n",
                  specs[0].topic.c_str(), (stamps.size() - 1) / span_s, *std::min_element(gaps_ms.begin(), gaps_ms.end()),
                  percentile(gaps_ms, 0.5), *std::max_element(gaps_ms.begin(), gaps_ms.end()), stamps.size(), bytes / 1048576.0);
    }
    std::fflush(stdout);
  }
}

void run_list(double wait_s) {
  const uint32_t domain = dds::domain_id_from_env(0);
  const auto endpoints = dds::discover_endpoints(domain, std::chrono::milliseconds(static_cast<int>(wait_s * 1000)));
  std::printf("domain %u: %zu endpoints\n", domain, endpoints.size());
  for (const auto& e : endpoints) {
    std::string partitions;
    for (const auto& p : e.partitions) partitions += (partitions.empty() ? "" : ",") + p;
    std::printf("%-26s %-6s %-28s %-18s %s%s partition '%s'\n", e.topic.c_str(), e.is_writer ? "writer" : "reader",
                e.type_name.c_str(), e.participant_name.c_str(), e.reliable ? "reliable" : "best_effort",
                e.transient_local ? " transient_local" : "", partitions.c_str());
  }
}

// `mcap info`: header, channels with counts, time span.
void run_info(const std::string& file) {
  mcap::Reader reader(file);
  const auto& stats = reader.statistics();
  const double span_s = stats.message_count ? (stats.message_end_time_ns - stats.message_start_time_ns) * 1e-9 : 0.0;
  std::printf("%s: library '%s', profile '%s'\n", file.c_str(), reader.library().c_str(), reader.profile().c_str());
  std::printf("%llu messages in %u chunks over %.3f s\n", static_cast<unsigned long long>(stats.message_count),
              stats.chunk_count, span_s);
  for (const auto& [id, channel] : reader.channels()) {
    const auto schema = reader.schemas().find(channel.schema_id);
    const auto count = stats.channel_message_counts.find(id);
    const uint64_t n = count == stats.channel_message_counts.end() ? 0 : count->second;
    std::printf("  %3u %-28s %8llu msgs  %6.2f Hz  %s (%s)\n", id, channel.topic.c_str(), static_cast<unsigned long long>(n),
                span_s > 0 ? n / span_s : 0.0, schema == reader.schemas().end() ? "-" : schema->second.name.c_str(),
                channel.message_encoding.c_str());
  }
}

// `mcap diff`: per topic, the counts and the fields of the first messages that differ (see
// record::DiffOptions for what is normalised). Exit 1 when the files differ.
bool run_diff(const std::string& a, const std::string& b, const record::DiffOptions& options) {
  bool same = true;
  for (const auto& d : record::diff_recordings(a, b, options)) {
    for (const auto& line : d.shown) std::printf("  %s %s\n", d.topic.c_str(), line.c_str());
    std::printf("%-28s %s: %zu vs %zu messages, %zu differ\n", d.topic.c_str(), d.same() ? "same" : "CHANGED", d.left,
                d.right, d.differing);
    same &= d.same();
  }
  return same;
}

}  // namespace

void add_record_commands(CLI::App& app) {
  static RecordOptions record_options;
  CLI::App* record = app.add_subcommand("record", "record ttvla topics to an MCAP file (while COMMAND runs, or until Ctrl-C)");
  record->add_option("--out", record_options.out, "MCAP file to write")->required();
  record->add_option("--topics", record_options.topics, "comma-separated topics (default: all), e.g. observation,action");
  record->add_flag("--no-images", record_options.no_images, "leave out the foxglove::RawImage camera channel");
  record->add_flag("--no-transforms", record_options.no_transforms,
                   "leave out the foxglove::FrameTransforms channel of the cell's poses");
  record->add_option("--duration", record_options.duration_s, "stop after this many seconds (no COMMAND)");
  record->add_option("--zstd-level", record_options.zstd_level,
                     "chunk compression level (negative: zstd's fast levels, larger files for little CPU saved on camera frames; 0: zstd's default, 3)")->capture_default_str()->check(CLI::Range(-22, 19));
  record->add_option("--priority", record_options.priority,
                     "the recorder's CPU priority: low (nice 10, compression only on idle CPU while it keeps up) or "
                     "normal; the command keeps yours")
      ->capture_default_str()->check(CLI::IsMember({"low", "normal"}));
  record->add_option("command", record_options.command, "command to record (after --), e.g. -- ttvla eval ...");
  record->callback([] { run_record(record_options); });

  static ReplayCliOptions replay_options;
  CLI::App* replay = app.add_subcommand("replay", "republish a recording on DDS");
  replay->add_option("file", replay_options.file, "MCAP file")->required()->check(CLI::ExistingFile);
  replay->add_option("--topics", replay_options.topics, "comma-separated topics (default: every recorded ttvla topic)");
  replay->add_option("--rate", replay_options.rate, "speed factor of the recorded pace")->capture_default_str();
  replay->add_flag("--fast", replay_options.fast, "as fast as the readers acknowledge");
  replay->add_flag("--lockstep", replay_options.lockstep, "in the loop's order, waiting before each observation for the live services' answers of earlier steps");
  replay->add_option("--start", replay_options.start_s, "seconds after the first message to start at");
  replay->add_option("--end", replay_options.end_s, "seconds after the first message to stop at");
  replay->add_option("--wait-for-readers", replay_options.wait_for_readers, "readers each topic waits for first (10 s at most)");
  replay->add_option("--answers-out", replay_options.answers_out, "--lockstep: write the live services' answers (actions, progress, adapters) to this MCAP file");
  replay->callback([] { run_replay(replay_options); });

  CLI::App* topic = app.add_subcommand("topic", "inspect the live DDS graph");
  topic->require_subcommand(1);
  static double list_wait_s = 2.0;
  CLI::App* list = topic->add_subcommand("list", "endpoints announced on the domain ($TTVLA_DOMAIN)");
  list->add_option("--wait", list_wait_s, "seconds to listen to discovery")->capture_default_str();
  list->callback([] { run_list(list_wait_s); });
  static std::string echo_topic;
  static int echo_count = 0;
  CLI::App* echo = topic->add_subcommand("echo", "print a topic's samples as JSON lines");
  echo->add_option("topic", echo_topic, "topic, e.g. action or ttvla/action")->required();
  echo->add_option("-n,--count", echo_count, "stop after this many samples (0: never)");
  echo->callback([] { run_echo(echo_topic, echo_count); });
  static std::string hz_topic;
  static double hz_window_s = 10.0;
  CLI::App* hz = topic->add_subcommand("hz", "a topic's publishing rate");
  hz->add_option("topic", hz_topic, "topic, e.g. observation")->required();
  hz->add_option("--window", hz_window_s, "seconds the rate is averaged over")->capture_default_str();
  hz->callback([] { run_hz(hz_topic, hz_window_s); });

  CLI::App* mcap_cmd = app.add_subcommand("mcap", "inspect, check and repair MCAP recordings");
  mcap_cmd->require_subcommand(1);
  static std::string info_file;
  CLI::App* info = mcap_cmd->add_subcommand("info", "channels, counts and time span");
  info->add_option("file", info_file, "MCAP file")->required()->check(CLI::ExistingFile);
  info->callback([] { run_info(info_file); });
  static std::string verify_file;
  CLI::App* verify = mcap_cmd->add_subcommand("verify", "check every CRC, index and count");
  verify->add_option("file", verify_file, "MCAP file")->required()->check(CLI::ExistingFile);
  verify->callback([] {
    mcap::Reader reader(verify_file);
    reader.verify();
    std::printf("%s: ok (%llu messages, %u chunks)\n", verify_file.c_str(),
                static_cast<unsigned long long>(reader.statistics().message_count), reader.statistics().chunk_count);
  });
  static std::string cat_file, cat_topics;
  CLI::App* cat = mcap_cmd->add_subcommand("cat", "every message as a JSON line, in file order");
  cat->add_option("file", cat_file, "MCAP file")->required()->check(CLI::ExistingFile);
  cat->add_option("--topics", cat_topics, "comma-separated topics (default: all contract topics)");
  cat->callback([] {
    const std::vector<dds::TopicSpec> selected = record::select_topics(split_list(cat_topics));
    mcap::Reader reader(cat_file);
    mcap::MessageView m;
    while (reader.next(m)) {
      const std::string& topic = reader.channels().at(m.channel_id).topic;
      for (const auto& spec : selected)
        if (spec.topic == topic)
          std::printf("%s\n", nlohmann::json{{"log_time_ns", m.log_time_ns}, {"topic", topic},
                                             {"message", record::to_json(spec, m.data, m.size)}}.dump().c_str());
    }
  });
  static std::string recover_in, recover_out;
  CLI::App* recover = mcap_cmd->add_subcommand("recover", "salvage the complete chunks of a truncated or damaged file");
  recover->add_option("in", recover_in, "damaged MCAP file")->required()->check(CLI::ExistingFile);
  recover->add_option("out", recover_out, "repaired MCAP file to write")->required();
  recover->callback([] {
    if (std::filesystem::exists(recover_out) && std::filesystem::equivalent(recover_in, recover_out))
      throw std::invalid_argument("recover: the output must be another file than the input");
    const mcap::RecoverReport r = mcap::recover(recover_in, recover_out);
    std::printf("%s: %llu messages in %llu chunks recovered, %llu bytes dropped (%s)\n", recover_out.c_str(),
                static_cast<unsigned long long>(r.messages_recovered), static_cast<unsigned long long>(r.chunks_recovered),
                static_cast<unsigned long long>(r.bytes_dropped), r.stop_reason.c_str());
  });
  static std::string diff_a, diff_b;
  static record::DiffOptions diff_options;
  static std::string diff_topics;
  CLI::App* diff = mcap_cmd->add_subcommand("diff", "compare two recordings message by message (exit 1 when they differ)");
  diff->add_option("a", diff_a, "first MCAP file")->required()->check(CLI::ExistingFile);
  diff->add_option("b", diff_b, "second MCAP file")->required()->check(CLI::ExistingFile);
  diff->add_option("--show", diff_options.max_shown, "differing messages shown per topic")->capture_default_str();
  diff->add_option("--topics", diff_topics, "comma-separated topics to compare (default: all)");
  diff->add_option("--tolerance", diff_options.float_tolerance, "relative tolerance of floating-point fields")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  diff->callback([] {
    diff_options.topics = split_list(diff_topics);
    if (!run_diff(diff_a, diff_b, diff_options)) throw CLI::RuntimeError(1);
  });
}

}  // namespace ttvla::cli
