// Recording and replaying through DDS: the recorder keeps each sample's bytes and describes its
// channels; a replay hands typed readers what was recorded, in order and within a time window;
// `ttvla record` around a command, the reference TypeScript MCAP reader over our files, and the
// command line's answers to truncated and corrupt recordings.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>

#include <fastcdr/Cdr.h>
#include <fastcdr/FastBuffer.h>
#include <nlohmann/json.hpp>

#include "ttvla/dds/endpoint.h"
#include "ttvla/record/record.h"
#include "../support/scratch.h"
#include "../support/service.h"

using namespace ttvla;
using namespace std::chrono_literals;

namespace {

const std::string kBin = std::string(TTVLA_BINARY_DIR) + "/bin/ttvla";
const std::string kGolden = std::string(TTVLA_SOURCE_DIR) + "/tests/data/golden/loop.mcap";
const std::string kTypeScriptReader = std::string(TTVLA_SOURCE_DIR) + "/tests/mcap_reader";

struct CommandResult {
  int status = -1;  // exit code; 128 + signal when killed
  std::string output;
};

// Runs a shell command, stdout and stderr together.
CommandResult run(const std::string& command) {
  CommandResult r;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return r;
  char buffer[4096];
  while (size_t n = fread(buffer, 1, sizeof buffer, pipe)) r.output.append(buffer, n);
  const int status = pclose(pipe);
  r.status = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return r;
}

msg::Action make_action(uint64_t episode, uint32_t step) {
  auto a = dds::make_sample<msg::Action>();
  a.episode_id(episode);
  a.step(step);
  for (size_t d = 0; d < a.tokens().size(); ++d) {
    a.tokens()[d] = static_cast<uint8_t>(step * 7 + d);
    a.control()[d] = 0.01f * static_cast<float>(step) - 0.1f * static_cast<float>(d);
  }
  a.logp(-1.5f - 0.25f * static_cast<float>(step));
  a.adapter_version(step / 8);
  a.latency_us(1000 + step);
  return a;
}

msg::Progress make_progress(uint64_t episode, uint32_t step) {
  auto p = dds::make_sample<msg::Progress>();
  p.episode_id(episode);
  p.step(step);
  p.estimate(0.05f * static_cast<float>(step));
  p.estimator("oracle");
  return p;
}

msg::Observation make_observation(uint64_t episode, uint32_t step) {
  auto o = dds::make_sample<msg::Observation>();
  o.episode_id(episode);
  o.step(step);
  o.stamp_ns(1'000'000'000ull * step);
  o.instruction("put the carrot on the plate");
  o.width(64);
  o.height(48);
  o.pixels().resize(64 * 48 * 3);
  for (size_t i = 0; i < o.pixels().size(); ++i) o.pixels()[i] = static_cast<uint8_t>(i * 31 + step);
  o.proprio() = {0.1f, -0.2f, 0.3f, 1.0f, 0.0f, 0.0f, 0.0f, 0.04f};
  return o;
}

class Record : public ::testing::Test {
 protected:
  void SetUp() override { ttvla::testing::isolate_dds("record"); }
};

// Writes `steps` steps of actions, progress and observations (episode 5) with typed writers in
// their own participant while a recorder records them to `path`; waits until all are written.
void record_steps(const std::string& path, uint32_t steps, std::chrono::milliseconds between_steps = 0ms,
                  bool images = true) {
  dds::Participant recorder_participant({.name = "test-recorder"});
  record::Recorder recorder(recorder_participant, path,
                            {.topics = {"action", "progress", "observation"}, .images = images});
  dds::Participant services({.name = "test-services"});
  dds::Writer<msg::Action> actions(services);
  dds::Writer<msg::Progress> progress(services);
  dds::Writer<msg::Observation> observations(services);
  ASSERT_TRUE(recorder.wait_for_writers(1, 10s));
  ASSERT_TRUE(actions.wait_for_matched(1, 10s) && progress.wait_for_matched(1, 10s) &&
              observations.wait_for_matched(1, 10s));
  for (uint32_t step = 0; step < steps; ++step) {
    ASSERT_TRUE(observations.write(make_observation(5, step)));
    ASSERT_TRUE(actions.write(make_action(5, step)));
    ASSERT_TRUE(progress.write(make_progress(5, step)));
    std::this_thread::sleep_for(between_steps);
  }
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  auto all_written = [&] {
    for (const auto& [topic, c] : recorder.counts())
      if (c.written < steps) return false;
    return true;
  };
  while (!all_written() && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(5ms);
  recorder.stop();
  for (const auto& [topic, c] : recorder.counts()) {
    EXPECT_EQ(c.written, steps) << topic;
    EXPECT_EQ(c.dropped, 0u) << topic;
  }
  // The writer's account: what it chunked is what the file's chunks hold, uncompressed.
  const record::WriterStats stats = recorder.writer_stats();
  uint64_t chunked = 0;
  const mcap::Reader recorded(path);  // a named reader: a temporary would die before the loop ran
  for (const auto& chunk : recorded.chunk_indexes()) chunked += chunk.uncompressed_size;
  EXPECT_EQ(stats.input_bytes, chunked);
  EXPECT_GT(stats.cpu_s, 0.0);
  EXPECT_GE(stats.queue_peak_bytes, record::encode(make_observation(5, 0)).size()) << "a frame waited in the queue";
}

TEST_F(Record, KeepsEverySampleBytesExactlyAndDescribesItsChannels) {
  const std::string path = test::scratch_path("bytes.mcap");
  record_steps(path, 12);
  mcap::Reader reader(path);
  EXPECT_EQ(reader.library().substr(0, 5), "ttvla");
  std::map<std::string, uint16_t> channel_of;
  for (const auto& [id, channel] : reader.channels()) {
    channel_of[channel.topic] = id;
    const mcap::Schema& schema = reader.schemas().at(channel.schema_id);
    EXPECT_EQ(schema.encoding, "omgidl") << channel.topic;
    EXPECT_EQ(channel.message_encoding, "cdr") << channel.topic;
    if (channel.topic == record::kImageTopic) {
      EXPECT_EQ(schema.name, record::kImageSchemaName);
      EXPECT_EQ(std::string(schema.data.begin(), schema.data.end()), record::foxglove_raw_image_idl());
      continue;
    }
    EXPECT_EQ(std::string(schema.data.begin(), schema.data.end()), record::contract_idl()) << channel.topic;
    EXPECT_EQ(channel.metadata.at("reliability"), "reliable") << channel.topic;
    EXPECT_EQ(channel.metadata.at("history"), "keep_last") << channel.topic;
    EXPECT_FALSE(channel.metadata.at("history_depth").empty()) << channel.topic;
    EXPECT_EQ(channel.metadata.at("partition"), std::getenv("TTVLA_PARTITION")) << channel.topic;
  }
  ASSERT_EQ(channel_of.size(), 4u) << "action, progress, observation and the camera view";
  EXPECT_EQ(reader.schemas().at(reader.channels().at(channel_of["ttvla/action"]).schema_id).name, "ttvla::msg::Action");

  std::map<std::string, uint32_t> next_step;
  uint64_t last_log_ns = 0;
  mcap::MessageView m;
  while (reader.next(m)) {
    const std::string& topic = reader.channels().at(m.channel_id).topic;
    EXPECT_GE(m.log_time_ns, last_log_ns) << "messages are in log-time order";
    last_log_ns = m.log_time_ns;
    EXPECT_LE(m.publish_time_ns, m.log_time_ns + 1'000'000) << "source stamp before reception";
    const uint32_t step = next_step[topic]++;
    std::vector<uint8_t> expected;
    if (topic == "ttvla/action") expected = record::encode(make_action(5, step));
    if (topic == "ttvla/progress") expected = record::encode(make_progress(5, step));
    if (topic == "ttvla/observation") expected = record::encode(make_observation(5, step));
    if (topic == record::kImageTopic) {
      const auto obs = record::encode(make_observation(5, step));
      // Stamped with the observation's publish time, the clock of the file's log times.
      expected = record::raw_image_from_observation(obs.data(), obs.size(), m.publish_time_ns);
    }
    ASSERT_FALSE(expected.empty()) << topic;
    EXPECT_EQ(std::vector<uint8_t>(m.data, m.data + m.size), expected) << topic << " step " << step;
  }
  for (const auto& [topic, n] : next_step) EXPECT_EQ(n, 12u) << topic;
  EXPECT_NO_THROW(reader.verify());
}

TEST(CameraView, HeaderAndPixelsJoinToTheRawImageFoxgloveDecodes) {
  const msg::Observation obs = make_observation(5, 3);
  const std::vector<uint8_t> cdr = record::encode(obs);
  // foxglove::RawImage serialised field by field here: time, frame_id, width, height, encoding,
  // step, data.
  std::vector<uint8_t> expected(64 + obs.pixels().size());
  eprosima::fastcdr::FastBuffer buffer(reinterpret_cast<char*>(expected.data()), expected.size());
  eprosima::fastcdr::Cdr out(buffer, eprosima::fastcdr::Cdr::LITTLE_ENDIANNESS, eprosima::fastcdr::Cdr::DDS_CDR);
  out.serialize_encapsulation();
  out << uint32_t{12} << uint32_t{345} << std::string("camera") << obs.width() << obs.height() << std::string("rgb8")
      << obs.width() * 3;
  out.serializeSequence(obs.pixels().data(), obs.pixels().size());
  expected.resize(out.getSerializedDataLength());

  std::vector<uint8_t> header;
  const uint8_t* pixels = nullptr;
  size_t pixel_bytes = 0;
  ASSERT_TRUE(record::raw_image_header(cdr.data(), cdr.size(), 12'000'000'345ull, header, &pixels, &pixel_bytes));
  EXPECT_GT(pixels, cdr.data());
  EXPECT_LE(pixels + pixel_bytes, cdr.data() + cdr.size()) << "the pixels are the observation's own";
  header.insert(header.end(), pixels, pixels + pixel_bytes);
  EXPECT_EQ(header, expected);
  EXPECT_EQ(record::raw_image_from_observation(cdr.data(), cdr.size(), 12'000'000'345ull), expected);

  // A truncated observation, or one whose pixel count disagrees with its size, has no view.
  EXPECT_FALSE(record::raw_image_header(cdr.data(), cdr.size() / 2, 0, header, &pixels, &pixel_bytes));
  msg::Observation odd = obs;
  odd.width(63);
  const std::vector<uint8_t> odd_cdr = record::encode(odd);
  EXPECT_FALSE(record::raw_image_header(odd_cdr.data(), odd_cdr.size(), 0, header, &pixels, &pixel_bytes));
  EXPECT_TRUE(record::raw_image_from_observation(odd_cdr.data(), odd_cdr.size(), 0).empty());
}

TEST_F(Record, FastReplayHandsTypedReadersWhatWasRecordedInOrder) {
  const std::string path = test::scratch_path("replay.mcap");
  record_steps(path, 20, 0ms, false);
  // Callback readers, as services that keep up: a fast replay is paced by acknowledgements,
  // which a reader gives when a sample is in its history, not when it was taken.
  std::mutex mutex;
  std::vector<std::vector<uint8_t>> actions_seen, observations_seen;
  dds::Participant services({.name = "test-services"});
  dds::Reader<msg::Action> actions(services, [&](const msg::Action& a) {
    std::lock_guard<std::mutex> lock(mutex);
    actions_seen.push_back(record::encode(a));
  });
  dds::Reader<msg::Observation> observations(services, [&](const msg::Observation& o) {
    std::lock_guard<std::mutex> lock(mutex);
    observations_seen.push_back(record::encode(o));
  });
  dds::Participant replay_participant({.name = "test-replay"});
  record::Replayer replayer(replay_participant, path,
                            {.mode = record::ReplayMode::kFast, .topics = {"action", "observation"}, .wait_for_readers = 1});
  const record::ReplayReport report = replayer.run();
  EXPECT_EQ(report.published.at("ttvla/action"), 20u);
  EXPECT_EQ(report.published.at("ttvla/observation"), 20u);
  EXPECT_EQ(report.published.count("ttvla/progress"), 0u) << "not selected";
  std::lock_guard<std::mutex> lock(mutex);
  ASSERT_EQ(actions_seen.size(), 20u);
  ASSERT_EQ(observations_seen.size(), 20u);
  for (uint32_t step = 0; step < 20; ++step) {
    EXPECT_EQ(actions_seen[step], record::encode(make_action(5, step))) << step;
    EXPECT_EQ(observations_seen[step], record::encode(make_observation(5, step))) << step;
  }
}

TEST_F(Record, StartAndEndSelectATimeWindowOfTheRecording) {
  const std::string path = test::scratch_path("window.mcap");
  record_steps(path, 6, 200ms, false);  // steps about 0.2 s apart in log time
  // Which steps a window holds follows from the file's log times, not from this machine's pace.
  mcap::Reader reader(path);
  const uint64_t first_ns = reader.statistics().message_start_time_ns;
  std::vector<uint32_t> expected;
  mcap::MessageView m;
  while (reader.next(m))
    if (reader.channels().at(m.channel_id).topic == "ttvla/progress" && m.log_time_ns >= first_ns + 300'000'000 &&
        m.log_time_ns <= first_ns + 700'000'000) {
      msg::Progress p;
      ASSERT_TRUE(record::decode(m.data, m.size, p));
      expected.push_back(p.step());
    }
  ASSERT_FALSE(expected.empty());
  ASSERT_LT(expected.size(), 6u);

  dds::Participant services({.name = "test-services"});
  dds::Reader<msg::Progress> progress(services);
  dds::Participant replay_participant({.name = "test-replay"});
  record::Replayer replayer(replay_participant, path,
                            {.mode = record::ReplayMode::kFast, .topics = {"progress"}, .start_s = 0.3, .end_s = 0.7,
                             .wait_for_readers = 1});
  EXPECT_EQ(replayer.run().published.at("ttvla/progress"), expected.size());
  for (uint32_t step : expected) {
    msg::Progress p;
    ASSERT_TRUE(progress.take(p, 5s));
    EXPECT_EQ(p.step(), step);
  }
  msg::Progress extra;
  EXPECT_FALSE(progress.take(extra, 200ms)) << "step " << extra.step() << " is outside the window";
}

// `ttvla record -- COMMAND` around a fast replay of the golden: the copy holds the same messages,
// and the reference TypeScript reader (@mcap/core with @foxglove/omgidl-serialization) opens both
// files, checks every CRC and decodes every message.
TEST_F(Record, RecordingACommandCopiesTheGoldenAndTheTypeScriptReaderAgrees) {
  ASSERT_TRUE(std::filesystem::exists(kTypeScriptReader + "/node_modules/@mcap/core"))
      << "the TypeScript reader is not installed: npm ci --prefix tests/mcap_reader (scripts/test.sh does this)";
  const std::string copy = test::scratch_path("copy.mcap");
  const CommandResult recorded =
      run(kBin + " record --out " + copy + " -- " + kBin + " replay " + kGolden + " --fast --wait-for-readers 1");
  ASSERT_EQ(recorded.status, 0) << recorded.output;
  const CommandResult diff = run(kBin + " mcap diff " + kGolden + " " + copy);
  EXPECT_EQ(diff.status, 0) << diff.output;

  mcap::Reader golden(kGolden);
  std::map<std::string, uint64_t> golden_counts;
  for (const auto& [id, n] : golden.statistics().channel_message_counts) golden_counts[golden.channels().at(id).topic] = n;
  for (const std::string& file : {kGolden, copy}) {
    const CommandResult checked = run("node " + kTypeScriptReader + "/verify.mjs " + file);
    ASSERT_EQ(checked.status, 0) << file << ":\n" << checked.output;
    const nlohmann::json report = nlohmann::json::parse(checked.output);
    EXPECT_TRUE(report.at("ok").get<bool>()) << checked.output;
    for (const auto& [topic, n] : golden_counts) {
      ASSERT_TRUE(report["channels"].contains(topic)) << file << " " << topic;
      EXPECT_EQ(report["channels"][topic]["count"].get<uint64_t>(), n) << file << " " << topic;
    }
    const auto& first_observation = report["channels"]["ttvla/observation"]["first"];
    EXPECT_EQ(first_observation["width"], 640);
    EXPECT_EQ(first_observation["height"], 480);
    EXPECT_EQ(first_observation["pixels"]["length"], 640 * 480 * 3);
    EXPECT_EQ(report["channels"]["ttvla/lora_delta"]["first"]["base_model_id"].get<std::string>().substr(0, 8), "fnv1a64:");
  }
  // The copy also carries the camera view for Foxglove, decoded by the reader as a RawImage.
  const nlohmann::json copy_report = nlohmann::json::parse(run("node " + kTypeScriptReader + "/verify.mjs " + copy).output);
  const auto& image = copy_report["channels"][record::kImageTopic];
  EXPECT_EQ(image["schema"], record::kImageSchemaName);
  EXPECT_EQ(image["count"].get<uint64_t>(), golden_counts.at("ttvla/observation"));
  EXPECT_EQ(image["first"]["encoding"], "rgb8");
  EXPECT_EQ(image["first"]["step"], 640 * 3);
  // ... and the cell's poses as FrameTransforms for Foxglove's 3D panel, one message per sim state.
  const auto& transforms = copy_report["channels"][record::kTransformsTopic];
  EXPECT_EQ(transforms["schema"], record::kTransformsSchemaName);
  EXPECT_EQ(transforms["count"].get<uint64_t>(), golden_counts.at("ttvla/sim_state"));
  std::set<std::string> children;
  for (const auto& t : transforms["first"]["transforms"]) {
    EXPECT_EQ(t["parent_frame_id"], "world") << t;
    children.insert(t["child_frame_id"].get<std::string>());
  }
  EXPECT_TRUE(children.count("ee") && children.count("ee_target")) << transforms["first"];
  EXPECT_TRUE(std::any_of(children.begin(), children.end(), [](const std::string& c) { return c.rfind("object/", 0) == 0; }))
      << transforms["first"];
  // Every topic the shipped Foxglove layout names is in the recording.
  std::ifstream layout_file(std::string(TTVLA_SOURCE_DIR) + "/deploy/foxglove/ttvla.json");
  const nlohmann::json layout = nlohmann::json::parse(layout_file);
  std::set<std::string> named;
  for (const auto& [panel, config] : layout["configById"].items()) {
    if (config.contains("imageMode")) named.insert(config["imageMode"]["imageTopic"].get<std::string>());
    if (config.contains("topicPath")) named.insert(config["topicPath"].get<std::string>());
    if (config.contains("topics"))
      for (const auto& [topic, settings] : config["topics"].items()) named.insert(topic);
    if (config.contains("paths"))  // message paths: the topic, then .field
      for (const auto& p : config["paths"]) {
        const std::string path = p["value"].get<std::string>();
        named.insert(path.substr(0, path.find('.')));
      }
  }
  EXPECT_GE(named.size(), 6u);
  for (const auto& topic : named) EXPECT_TRUE(copy_report["channels"].contains(topic)) << "the layout names " << topic;
}

TEST(McapCli, TruncatedRecordingIsRefusedClearlyAndRecoverKeepsItsCompleteChunks) {
  const std::string truncated = test::scratch_path("truncated.mcap");
  std::filesystem::copy_file(kGolden, truncated, std::filesystem::copy_options::overwrite_existing);
  std::filesystem::resize_file(truncated, std::filesystem::file_size(kGolden) * 6 / 10);

  for (const char* cmd : {" mcap info ", " mcap verify ", " replay "}) {
    const CommandResult r = run(kBin + cmd + truncated);
    EXPECT_EQ(r.status, 1) << cmd << r.output;
    EXPECT_NE(r.output.find(truncated), std::string::npos) << "the error names the file: " << r.output;
    EXPECT_NE(r.output.find("recover"), std::string::npos) << "the error points at recover: " << r.output;
  }
  const std::string recovered = test::scratch_path("recovered.mcap");
  const CommandResult r = run(kBin + " mcap recover " + truncated + " " + recovered);
  ASSERT_EQ(r.status, 0) << r.output;
  mcap::Reader reader(recovered);
  EXPECT_NO_THROW(reader.verify());
  const uint64_t kept = reader.statistics().message_count;
  EXPECT_GT(kept, 0u);
  EXPECT_LT(kept, mcap::Reader(kGolden).statistics().message_count);
  // What was kept is the golden's beginning, unchanged.
  mcap::Reader golden(kGolden);
  mcap::MessageView a, b;
  for (uint64_t i = 0; i < kept; ++i) {
    ASSERT_TRUE(golden.next(a) && reader.next(b));
    EXPECT_EQ(std::vector<uint8_t>(a.data, a.data + a.size), std::vector<uint8_t>(b.data, b.data + b.size)) << i;
  }
}

TEST(McapCli, CorruptRecordingIsAnErrorNamingWhatFailedNeverACrash) {
  const std::string corrupt = test::scratch_path("corrupt.mcap");
  std::filesystem::copy_file(kGolden, corrupt, std::filesystem::copy_options::overwrite_existing);
  {
    std::fstream f(corrupt, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(std::filesystem::file_size(corrupt) / 3));
    char byte = 0;
    f.read(&byte, 1);
    f.seekp(-1, std::ios::cur);
    byte = static_cast<char>(byte ^ 0x5a);
    f.write(&byte, 1);
  }
  const CommandResult verify = run(kBin + " mcap verify " + corrupt);
  EXPECT_EQ(verify.status, 1) << verify.output;
  EXPECT_NE(verify.output.find(corrupt), std::string::npos) << verify.output;
  // The flipped byte lies in a compressed chunk: zstd may catch it first, or the chunk's CRC.
  const bool says_what = verify.output.find("CRC") != std::string::npos ||
                         verify.output.find("zstd: Data corruption") != std::string::npos;
  EXPECT_TRUE(says_what) << verify.output;
  EXPECT_NE(verify.output.find("offset"), std::string::npos) << "names where: " << verify.output;
  const CommandResult diff = run(kBin + " mcap diff " + kGolden + " " + corrupt);
  EXPECT_EQ(diff.status, 1) << "an error, not a crash: " << diff.output;
  const CommandResult not_mcap = run(kBin + " mcap info " + std::string(TTVLA_SOURCE_DIR) + "/README.md");
  EXPECT_EQ(not_mcap.status, 1) << not_mcap.output;
  EXPECT_NE(not_mcap.output.find("not an MCAP file"), std::string::npos) << not_mcap.output;
}

}  // namespace
