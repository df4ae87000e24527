// `ttvla bench record`: what recording costs, in one run.
//   record_fps              640x480 frames through the recorder's writer path on one core (pinned):
//                           Observation CDR + its foxglove::RawImage view into zstd chunks on disk
//   bytes_per_frame         file bytes per frame (both channels, zstd at the recorder's default level)
//   replay_fps              those frames replayed as fast as a DDS reader in another participant
//                           acknowledges them
//   recorded_fps            the loop's own frame rate (observations per second of log time in a
//                           recording of `ttvla eval`): replay must keep up with it
//   loop_steps_per_s_bare / loop_steps_per_s_recording
//                           the distributed TT-VLA loop (`ttvla eval --arms ttvla`) without and with
//                           `ttvla record` (every topic, camera view included) around it, alternated
//                           in one run; medians of the episodes' wall times
//   recording_per_bare      the median of the rounds' ratios (target >= 0.95)
// Frames come from expert episodes of the training task (rendered, so they compress as real
// frames do, not as noise).
#include <sched.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include "commands.h"
#include "process.h"
#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/record/record.h"
#include "ttvla/sim/env.h"

namespace ttvla::cli {
namespace {

using Clock = std::chrono::steady_clock;

// Serialized Observations of expert episodes.
std::vector<std::vector<uint8_t>> render_frames(const CellFiles& files, int count) {
  const sim::Catalog catalog = sim::load_catalog(files.catalog);
  const sim::TaskSuite suite = sim::TaskSuite::load(files.tasks);
  sim::Env env(catalog, suite);
  sim::ScriptedExpert expert;
  msg::Observation obs = dds::make_sample<msg::Observation>();
  std::vector<std::vector<uint8_t>> frames;
  uint64_t seed = 0;
  while (static_cast<int>(frames.size()) < count) {
    env.reset("training", seed++);
    expert.reset();
    for (uint32_t step = 0; step < 60 && static_cast<int>(frames.size()) < count; ++step) {
      bridge::fill_observation(env, seed, step, bridge::monotonic_ns(), obs);
      frames.push_back(record::encode(obs));
      env.step(expert.act(env.expert_input()));
    }
  }
  return frames;
}

// Frames per second through the writer path, on the one core this thread is pinned to.
double measure_record_fps(const std::vector<std::vector<uint8_t>>& frames, const std::string& path, uint64_t& file_bytes) {
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(sched_getcpu(), &one);
  cpu_set_t before;
  sched_getaffinity(0, sizeof before, &before);
  sched_setaffinity(0, sizeof one, &one);
  const auto t0 = Clock::now();
  {
    mcap::Writer writer(path, record::RecorderOptions{}.mcap);  // the recorder's chunking and compression
    const uint16_t contract = writer.add_schema("ttvla::msg::Observation", "omgidl", record::contract_idl());
    const uint16_t image_schema = writer.add_schema(record::kImageSchemaName, "omgidl", record::foxglove_raw_image_idl());
    const uint16_t observations = writer.add_channel(contract, dds::topic::kObservation, "cdr", {});
    const uint16_t images = writer.add_channel(image_schema, record::kImageTopic, "cdr", {});
    uint32_t sequence = 0;
    std::vector<uint8_t> image_header;
    for (const auto& frame : frames) {
      const uint64_t now_ns = static_cast<uint64_t>(std::chrono::system_clock::now().time_since_epoch().count());
      writer.write(observations, sequence, now_ns, now_ns, frame.data(), frame.size());
      if (!record::write_camera_view(writer, images, sequence++, now_ns, now_ns, frame.data(), frame.size(), image_header))
        throw std::logic_error("bench record: a rendered frame is no Observation");
    }
    writer.close();
  }
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  sched_setaffinity(0, sizeof before, &before);
  file_bytes = std::filesystem::file_size(path);
  return frames.size() / s;
}

// Frames per second of a fast replay of `path` into a reader in another participant.
double measure_replay_fps(const std::string& path, size_t frames) {
  dds::Participant services({.name = "bench-reader"});
  std::mutex mutex;
  size_t received = 0;
  dds::Reader<msg::Observation> reader(services, [&](const msg::Observation&) {
    std::lock_guard<std::mutex> lock(mutex);
    ++received;
  });
  dds::Participant replay_participant({.name = "bench-replay"});
  record::Replayer replayer(replay_participant, path,
                            {.mode = record::ReplayMode::kFast, .topics = {"observation"}, .wait_for_readers = 1});
  const record::ReplayReport report = replayer.run();
  std::lock_guard<std::mutex> lock(mutex);
  if (received != frames)
    throw std::runtime_error("replay delivered " + std::to_string(received) + " of " + std::to_string(frames) + " frames");
  return frames / report.wall_s;
}

// Median steps per second of the episodes of one `ttvla eval --arms ttvla` run, optionally under
// `ttvla record`; `recorded_fps` gets the recording's observation rate.
double loop_steps_per_s(const CellFiles& files, const std::string& weights, int episodes, bool recording,
                        const std::string& dir, double* recorded_fps) {
  const std::string out = dir + (recording ? "/eval-recording" : "/eval-bare");
  std::filesystem::remove_all(out);
  const std::string bin = executable_dir() + "/ttvla";
  std::vector<std::string> eval = {"eval", "--policy", "vla", "--weights", weights, "--arms", "ttvla", "--suite",
                                   "training", "--trials", std::to_string(episodes), "--seed", "0",
                                   "--catalog", files.catalog, "--tasks", files.tasks, "--out", out};
  std::vector<std::string> args = eval;
  if (recording) {
    args = {"record", "--out", dir + "/loop.mcap", "--", bin};
    args.insert(args.end(), eval.begin(), eval.end());
  }
  {
    const auto run = start_service(bin, args, out + ".log");
    while (run->running()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (run->exit_code() != 0)
      throw std::runtime_error("the loop failed: " + run->exit_description() + " (log: " + out + ".log)");
  }
  std::vector<double> steps_per_s;
  std::ifstream records(out + "/episodes.jsonl");
  for (std::string line; std::getline(records, line);) {
    const nlohmann::json r = nlohmann::json::parse(line);
    steps_per_s.push_back((r["progress"].size() - 1) / r["wall_s"].get<double>());
  }
  if (steps_per_s.empty()) throw std::runtime_error("the loop wrote no episodes (" + out + ")");
  if (recorded_fps) {
    mcap::Reader reader(dir + "/loop.mcap");
    for (const auto& [id, channel] : reader.channels())
      if (channel.topic == dds::topic::kObservation) {
        const auto& stats = reader.statistics();
        *recorded_fps = stats.channel_message_counts.at(id) /
                        ((stats.message_end_time_ns - stats.message_start_time_ns) * 1e-9);
      }
  }
  return percentile(steps_per_s, 0.5);
}

}  // namespace

void run_bench_record(const CellFiles& files, const std::string& json_path, int episodes, int rounds,
                      const std::string& weights) {
  const std::string dir = (std::filesystem::temp_directory_path() / ("ttvla-bench-record-" + std::to_string(getpid()))).string();
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  nlohmann::json j;
  const int frame_count = 240;
  const std::vector<std::vector<uint8_t>> frames = render_frames(files, frame_count);
  std::vector<double> fps;
  uint64_t file_bytes = 0;
  for (int run = 0; run < 5; ++run) fps.push_back(measure_record_fps(frames, dir + "/frames.mcap", file_bytes));
  j["frames"] = frame_count;
  j["record_fps"] = percentile(fps, 0.5);
  j["bytes_per_frame"] = static_cast<double>(file_bytes) / frame_count;
  j["raw_bytes_per_frame"] = 2.0 * frames.front().size();
  j["replay_fps"] = measure_replay_fps(dir + "/frames.mcap", frames.size());

  // The loop without and with the recorder in rounds of A B then B A, so that drift in the
  // machine's load falls on both; the ratio is the median of the rounds' ratios (one round's
  // ratio spreads by about a tenth on a shared machine).
  std::vector<double> bare, recording, ratios;
  double recorded_fps = 0;
  for (int round = 0; round < rounds; ++round) {
    double b = 0, r = 0;
    if (round % 2 == 0) {
      b = loop_steps_per_s(files, weights, episodes, false, dir, nullptr);
      r = loop_steps_per_s(files, weights, episodes, true, dir, &recorded_fps);
    } else {
      r = loop_steps_per_s(files, weights, episodes, true, dir, &recorded_fps);
      b = loop_steps_per_s(files, weights, episodes, false, dir, nullptr);
    }
    bare.push_back(b);
    recording.push_back(r);
    ratios.push_back(r / b);
  }
  j["loop_episodes"] = rounds * episodes;
  j["loop_rounds_bare"] = bare;  // each round's median: the spread the ratio lives in
  j["loop_rounds_recording"] = recording;
  j["loop_steps_per_s_bare"] = percentile(bare, 0.5);
  j["loop_steps_per_s_recording"] = percentile(recording, 0.5);
  j["recording_per_bare"] = percentile(ratios, 0.5);
  j["recorded_fps"] = recorded_fps;
  j["replay_per_recorded"] = j["replay_fps"].get<double>() / recorded_fps;
  j["targets"] = {{"record_fps", 60.0}, {"replay_per_recorded", 1.0}, {"recording_per_bare", 0.95}};
  std::filesystem::remove_all(dir);
  std::printf("%s\n", j.dump(2).c_str());
  if (!json_path.empty()) std::ofstream(json_path) << j.dump(2) << "\n";
}

}  // namespace ttvla::cli
