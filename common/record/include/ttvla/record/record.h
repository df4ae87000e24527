// Recording and replaying what crosses the wire: every ttvla topic (or a selection) to an MCAP
// file and back onto DDS. Recordings keep each sample's serialized CDR bytes exactly as the
// services exchanged them (schema encoding "omgidl" carrying idl/ttvla.idl, message encoding
// "cdr"), plus camera frames as a `foxglove::RawImage` channel for Foxglove.
//
//   dds::Participant participant({.name = "ttvla-record"});
//   record::Recorder recorder(participant, "run.mcap");   // records until stop() / destruction
//
//   record::Replayer replay(participant, "run.mcap", {.mode = record::ReplayMode::kLockstep});
//   replay.run();
//
// Channel metadata (MCAP Channel.metadata), so a reader knows how each topic was delivered:
//   dds_type        the IDL type, e.g. "ttvla::msg::Observation"
//   qos_profile     the profile of deploy/ttvla_profiles.xml the endpoints used
//   reliability     "reliable" | "best_effort"
//   durability      "volatile" | "transient_local"
//   history         "keep_last" | "keep_all";  history_depth: the depth
//   partition       the DDS partition ("" = default);  domain_id: the DDS domain
// Message times: log_time = when the recorder received the sample, publish_time = the writer's
// source timestamp (both ns since the Unix epoch); sequence = the writer's sequence number
// (low 32 bits).
#pragma once

#include <ttvla/dds/participant.h>
#include <ttvla/dds/raw.h>
#include <ttvla/mcap/mcap.h>

#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace ttvla::record {

// The text of idl/ttvla.idl, the schema data of every ttvla channel.
const std::string& contract_idl();
// Foxglove's RawImage in OMG IDL (its Time struct included): the camera channel's schema.
const std::string& foxglove_raw_image_idl();
inline constexpr const char* kImageTopic = "ttvla/observation/image";
inline constexpr const char* kImageSchemaName = "foxglove::RawImage";
// Foxglove's FrameTransforms in OMG IDL (Time, Vector3, Quaternion, FrameTransform included):
// the schema of the cell's poses, which Foxglove's 3D panel reads.
const std::string& foxglove_frame_transforms_idl();
inline constexpr const char* kTransformsTopic = "ttvla/sim_state/transforms";
inline constexpr const char* kTransformsSchemaName = "foxglove::FrameTransforms";

// Decodes serialized CDR bytes (encapsulation header first) into a contract type; false with
// `error` set when they do not hold one (short, bad lengths, a bound exceeded).
template <typename T>
bool decode(const uint8_t* bytes, size_t size, T& out, std::string* error = nullptr);
// Serializes a contract type as Fast DDS does (little-endian plain CDR).
template <typename T>
std::vector<uint8_t> encode(const T& sample);

// The sample as JSON (field names as in the IDL). Pixels and adapter matrices are summarised
// (sizes, FNV-1a 64 hashes, norms), not printed. Throws std::invalid_argument when the bytes do
// not decode as the topic's type.
nlohmann::json to_json(const dds::TopicSpec& spec, const uint8_t* bytes, size_t size);

// A foxglove::RawImage (rgb8) message for the Observation in `observation_cdr`, stamped with the
// capture time `stamp_ns`; empty when the bytes are no Observation.
std::vector<uint8_t> raw_image_from_observation(const uint8_t* observation_cdr, size_t size, uint64_t stamp_ns);
// The same message in two parts, without copying the frame: `header` gets its bytes up to the
// pixels, and `pixels` points at the frame inside `observation_cdr`, which ends the message.
// Returns false when the bytes are no Observation (or its pixel count is not width * height * 3).
bool raw_image_header(const uint8_t* observation_cdr, size_t size, uint64_t stamp_ns, std::vector<uint8_t>& header,
                      const uint8_t** pixels, size_t* pixel_bytes);
// Writes that message to `image_channel`, stamped with `publish_time_ns` (the capture time), its
// header built in `header_scratch` and its pixels straight from `observation_cdr`: the camera view
// the recorder writes after each observation. Returns false (and writes nothing) when the bytes
// are no Observation.
bool write_camera_view(mcap::Writer& writer, uint16_t image_channel, uint32_t sequence, uint64_t log_time_ns,
                       uint64_t publish_time_ns, const uint8_t* observation_cdr, size_t size,
                       std::vector<uint8_t>& header_scratch);

// A foxglove::FrameTransforms message for the SimState in `sim_state_cdr`, stamped `stamp_ns`:
// parent "world" (z up, the table top at z = 0), children "ee" (measured), "ee_target"
// (commanded), "object/<id>" and "receptacle/<id>". False (and `out` untouched) when the bytes
// are no SimState.
bool frame_transforms_from_sim_state(const uint8_t* sim_state_cdr, size_t size, uint64_t stamp_ns,
                                     std::vector<uint8_t>& out);

// The metadata above for a topic's endpoints in this participant.
std::map<std::string, std::string> channel_metadata(const dds::Participant& participant, const dds::TopicSpec& spec);

// Topics named by the user: full names ("ttvla/action") or short ones ("action"); empty = all.
// Throws std::invalid_argument naming an unknown topic and the known ones.
std::vector<dds::TopicSpec> select_topics(const std::vector<std::string>& names);

// Comparing recordings (`ttvla mcap diff`, the replay tests): messages of each topic in file
// order, in their JSON form, field by field.
struct DiffOptions {
  std::vector<std::string> topics;  // empty: every contract topic
  // Fields (by name, at any depth) that vary from run to run by nature: latencies and capture
  // stamps.
  std::vector<std::string> ignore_fields = {"latency_us", "stamp_ns"};
  // Episode ids are time-based: compare them by order of first appearance in each file. This
  // also leaves out LoraDelta.checksum, which covers the id (A_hash and B_hash compare content).
  bool renumber_episodes = true;
  // Floating-point fields (not integers) within tolerance * max(1, |a|, |b|) count as equal.
  double float_tolerance = 0.0;
  size_t max_shown = 3;  // differing messages listed per topic
};
struct TopicDiff {
  std::string topic;
  size_t left = 0, right = 0;      // messages in each file
  size_t differing = 0;            // of the first min(left, right)
  std::vector<std::string> shown;  // "#index /field: a -> b", for the first max_shown messages
  bool same() const { return differing == 0 && left == right; }
};
// One entry per topic present in either file. Throws mcap::McapError when a file cannot be read.
std::vector<TopicDiff> diff_recordings(const std::string& a, const std::string& b, const DiffOptions& options = {});

struct RecorderOptions {
  std::vector<std::string> topics;  // empty: every contract topic
  bool images = true;               // also write camera frames as foxglove::RawImage
  bool transforms = true;           // also write the cell's poses as foxglove::FrameTransforms
  mcap::WriterOptions mcap = {.chunk_size_bytes = size_t{8} << 20};  // a few steps of camera frames
  // Samples wait in memory for the writer thread; past this the recorder drops (and counts)
  // samples instead of slowing the DDS threads that deliver them.
  size_t queue_limit_bytes = size_t{512} << 20;
  // The writer thread's nice value (0: the process's): compression yields to the control loop.
  int writer_nice = 10;
  // While its queue holds less than `catch_up_bytes`, the writer runs SCHED_IDLE: compression
  // takes only CPU time nothing else wants, and the queue absorbs the loop's busy stretches.
  // Past it, and while stopping or flushing, it runs at writer_nice again so that it catches up
  // rather than drops. Off for a recorder that runs SCHED_IDLE as a whole (or should not yield).
  bool idle_while_ahead = true;
  size_t catch_up_bytes = size_t{64} << 20;
};

// The writer thread's own account, for telling whether it keeps up and what it costs.
struct WriterStats {
  double cpu_s = 0;               // CPU time of the writer thread so far (compression, CRCs, disk)
  uint64_t input_bytes = 0;       // uncompressed bytes it put into chunks (camera views included)
  size_t queue_peak_bytes = 0;    // the most the queue held
};

struct TopicCounts {
  uint64_t received = 0;  // samples DDS delivered to the recorder
  uint64_t written = 0;   // messages written to the file
  uint64_t dropped = 0;   // queue over its limit
  uint64_t lost = 0;      // DDS-reported losses (best-effort gaps)
};

class Recorder {
 public:
  // Opens `path` and subscribes; recording runs on DDS threads plus one writer thread.
  Recorder(dds::Participant& participant, const std::string& path, RecorderOptions options = {});
  ~Recorder();  // stop()
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  // Unsubscribes, writes what is queued and closes the file (summary and footer). Idempotent.
  void stop();
  // Closes the open chunk so that everything received so far is on disk.
  void flush();
  // Blocks until every selected topic has at least `count` matched writers or `timeout` passes.
  bool wait_for_writers(size_t count, std::chrono::milliseconds timeout) const;
  std::map<std::string, TopicCounts> counts() const;
  uint64_t bytes_written() const;
  WriterStats writer_stats() const;
  const std::string& path() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

enum class ReplayMode {
  kRecorded,  // at the recorded pace (times `rate`)
  kFast,      // as fast as the matched reliable readers acknowledge
  // In the loop's causal order (by episode and step, not by the recorder's arrival order), and
  // before each observation (or sim state, when observations are not replayed) wait for the live
  // services' answers of earlier steps that the recording holds: actions, progress, adapters.
  kLockstep,
};

struct ReplayOptions {
  ReplayMode mode = ReplayMode::kRecorded;
  double rate = 1.0;                       // kRecorded: speed factor
  std::vector<std::string> topics;         // empty: every contract topic in the file
  std::optional<double> start_s;           // seconds after the first message
  std::optional<double> end_s;
  // How many readers each topic waits for before the first message (0: none), and for how long.
  size_t wait_for_readers = 0;
  std::chrono::milliseconds match_timeout{10000};
  std::chrono::milliseconds answer_timeout{10000};  // kLockstep: per answer
  // kLockstep: how long the services' writers get to discover the answer readers before the
  // first message (their side of the match is invisible from here).
  std::chrono::milliseconds discovery_settle{500};
  // kLockstep: also write the live answers, as they arrive, to this MCAP file (the Recorder's
  // channel layout), e.g. to compare them with the recording's (diff_recordings).
  std::string answers_path;
};

struct ReplayReport {
  std::map<std::string, uint64_t> published;  // per topic
  uint64_t answers_missing = 0;              // kLockstep: answers that timed out
  double wall_s = 0;
  double recorded_s = 0;                     // log-time span of the replayed messages
};

class Replayer {
 public:
  // Opens `path` (mcap::McapError when it cannot be read) and creates one writer per replayed
  // topic with the QoS profile it was recorded with.
  Replayer(dds::Participant& participant, const std::string& path, ReplayOptions options = {});
  ~Replayer();
  Replayer(const Replayer&) = delete;
  Replayer& operator=(const Replayer&) = delete;

  // Publishes the selected messages in file order; returns when done or when `stop` turns true.
  ReplayReport run(const std::atomic<bool>* stop = nullptr);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::record
