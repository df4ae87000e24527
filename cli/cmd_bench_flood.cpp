// `ttvla bench flood`: a TT-VLA arm (the four services as processes, the shipped policy, oracle
// progress, 160-step lockstep episodes) runs its episodes quiet, then again while another
// participant publishes --rate samples per second of five kinds in turn: invalid frames (pixels
// that do not fill width x height x 3), NaN progress, stale progress (valid, for an episode long
// gone), adapters with a bad checksum, and valid adapters for another base model (both of one
// rank-1 layer). Figures:
//   episode_s_quiet, episode_s_flooded   median wall time of an episode (the same seeds)
//   flooded_per_quiet                    their ratio (bound 2)
//   adapter_timeouts_flooded             due adapters the inference gave up waiting for in the
//                                        recorded episodes (goal 0; _all: warm-ups included, the
//                                        first five and every 100th, as the inference logs them)
//   rss_kib                              each service's resident memory during the flood: its
//                                        first, middle and last sample (flat: nothing grows)
//   shutdown                             each service's own summary, rejects by reason
//   flood                                samples written, the rate achieved
#include <nlohmann/json.hpp>

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <thread>

#include "commands.h"
#include "process.h"
#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/domain_lease.h"
#include "ttvla/dds/raw.h"
#include "ttvla/policy/actor.h"
#include "ttvla/record/record.h"

namespace ttvla::cli {
namespace {

using Clock = std::chrono::steady_clock;

// The flooding participant: pre-encoded samples of each kind, written in turn at a fixed rate
// from a thread of its own, until stopped.
class Flood {
 public:
  Flood(uint32_t domain, const policy::CompactVla& base, int rate)
      : participant_({.name = "ttvla-flood", .domain_id = domain}),
        observations_(participant_, *dds::find_contract_topic("ttvla/observation")),
        progress_(participant_, *dds::find_contract_topic("ttvla/progress")),
        deltas_(participant_, *dds::find_contract_topic("ttvla/lora_delta")),
        rate_(rate) {
    auto frame = dds::make_sample<msg::Observation>();
    frame.episode_id(1), frame.step(0), frame.instruction("flood"), frame.width(640), frame.height(480);
    frame.pixels().resize(12);  // not 640 x 480 x 3
    samples_.push_back({&observations_, record::encode(frame)});
    auto nan = dds::make_sample<msg::Progress>();
    bridge::fill_progress(1, 0, std::nanf(""), "flood", 0, nan);
    samples_.push_back({&progress_, record::encode(nan)});
    auto stale = dds::make_sample<msg::Progress>();
    bridge::fill_progress(1, 0, 0.5f, "flood", 0, stale);  // valid, for episode 1 (never run here)
    samples_.push_back({&progress_, record::encode(stale)});
    // Adapters of one rank-1 layer: a flood of full-size ones (hundreds of KB each) measures the
    // network and the checksum's speed, not how the services cope with what they must refuse.
    const policy::LoraTargets small{.layers = {"head"}, .config = {.rank = 1, .alpha = 1}};
    policy::CompactVla model = base;
    Rng rng(7);
    model.attach_lora(small, rng);
    auto bad_checksum = dds::make_sample<msg::LoraDelta>();
    bridge::fill_lora_delta(model.export_adapter(), 1, 1, 7, bad_checksum);
    bad_checksum.checksum(bad_checksum.checksum() + 1);
    samples_.push_back({&deltas_, record::encode(bad_checksum)});
    policy::CompactVla other = base;  // another base model: one weight differs
    other.layer("fc1")->W(0, 0) += 1.0f;
    other.attach_lora(small, rng);
    auto foreign = dds::make_sample<msg::LoraDelta>();
    bridge::fill_lora_delta(other.export_adapter(), 1, 1, 7, foreign);
    samples_.push_back({&deltas_, record::encode(foreign)});
  }
  ~Flood() { stop(); }

  void start() {
    thread_ = std::thread([this] {
      const auto start = Clock::now();
      constexpr int kBurstsPerS = 1000;  // a burst per millisecond
      for (uint64_t burst = 0; !stopping_.load(); ++burst) {
        const uint64_t due = (burst + 1) * static_cast<uint64_t>(rate_) / kBurstsPerS;
        while (written_ < due) {
          const auto& [writer, bytes] = samples_[written_ % samples_.size()];
          if (writer->write(bytes.data(), bytes.size())) ++written_; else ++refused_;
          if (refused_ > 0 && refused_ % 1000 == 0) break;
        }
        std::this_thread::sleep_until(start + std::chrono::microseconds(1000000 / kBurstsPerS) * (burst + 1));
      }
      seconds_ = std::chrono::duration<double>(Clock::now() - start).count();
    });
  }
  void stop() {
    stopping_.store(true);
    if (thread_.joinable()) thread_.join();
  }
  nlohmann::json figures() const {
    return {{"kinds", {"invalid frame", "NaN progress", "stale progress", "adapter with a bad checksum",
                       "adapter for another base model"}},
            {"samples", written_.load()}, {"refused_by_dds", refused_.load()}, {"seconds", seconds_},
            {"samples_per_s", seconds_ > 0 ? written_.load() / seconds_ : 0.0}};
  }

 private:
  dds::Participant participant_;
  dds::RawWriter observations_, progress_, deltas_;
  std::vector<std::pair<dds::RawWriter*, std::vector<uint8_t>>> samples_;
  int rate_;
  std::thread thread_;
  std::atomic<bool> stopping_{false};
  std::atomic<uint64_t> written_{0}, refused_{0};
  double seconds_ = 0;
};

struct ArmRun {
  std::vector<double> episode_s;
  std::map<std::string, std::vector<long>> rss_kib;  // per service, one sample per second
  std::string out;
};

ArmRun run_arm(const std::string& weights, uint32_t domain, int episodes, const std::string& out) {
  std::filesystem::remove_all(out);
  std::filesystem::create_directories(out);
  ArmRun run{.out = out};
  const auto eval = start_service(executable_dir() + "/ttvla",
                                  {"eval", "--policy", "vla", "--weights", weights, "--arms", "ttvla", "--estimator",
                                   "oracle", "--suite", "training", "--trials", std::to_string(episodes), "--seed", "0",
                                   "--domain", std::to_string(domain), "--out", out},
                                  out + ".log");
  auto next_sample = Clock::now();
  while (eval->running()) {
    if (Clock::now() >= next_sample) {
      for (const ServiceProcess& p : services_of(eval->pid())) run.rss_kib[p.name].push_back(p.rss_kib);
      next_sample += std::chrono::seconds(1);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (eval->exit_code() != 0)
    throw std::runtime_error("the arm failed: " + eval->exit_description() + " (log: " + out + ".log)");
  std::ifstream records(out + "/episodes.jsonl");
  for (std::string line; std::getline(records, line);)
    run.episode_s.push_back(nlohmann::json::parse(line)["wall_s"].get<double>());
  if (run.episode_s.empty()) throw std::runtime_error("the arm wrote no episodes (" + out + ")");
  return run;
}

// The "shutting down: ..." line of each service's log in `logs`.
nlohmann::json shutdown_summaries(const std::string& logs) {
  nlohmann::json out = nlohmann::json::object();
  std::error_code ec;
  for (const auto& f : std::filesystem::directory_iterator(logs, ec)) {
    std::ifstream in(f.path());
    for (std::string line; std::getline(in, line);)
      if (const size_t at = line.find("shutting down: "); at != std::string::npos)
        out[f.path().stem().string()] = line.substr(at + 15);
  }
  return out;
}

}  // namespace

void run_bench_flood(const std::string& json_path, int episodes, int rate, const std::string& weights) {
  if (episodes <= 0 || rate <= 0) throw std::invalid_argument("bench flood: --episodes and --rate must be > 0");
  const policy::CompactVla base = policy::CompactVla::load(weights);
  dds::DomainLease lease;
  const uint32_t domain = dds::domain_from_env_or_lease(lease);
  const std::string out = (std::filesystem::temp_directory_path() / ("ttvla-bench-flood-" + std::to_string(getpid()))).string();

  const ArmRun quiet = run_arm(weights, domain, episodes, out + "/quiet");
  Flood flood(domain, base, rate);
  flood.start();
  const ArmRun flooded = run_arm(weights, domain, episodes, out + "/flooded");
  flood.stop();

  nlohmann::json j;
  j["episodes"] = episodes;
  j["seeds"] = "0.." + std::to_string(episodes - 1) + ", task training, 160 steps, lockstep, oracle progress";
  j["rate_per_s"] = rate;
  j["flood"] = flood.figures();
  j["episode_s_quiet"] = percentile(quiet.episode_s, 0.5);
  j["episode_s_flooded"] = percentile(flooded.episode_s, 0.5);
  j["flooded_per_quiet"] = j["episode_s_flooded"].get<double>() / j["episode_s_quiet"].get<double>();
  std::ifstream inference_log(flooded.out + "/logs/ttvla-inference.log");
  const std::string inference((std::istreambuf_iterator<char>(inference_log)), {});
  std::smatch m;
  if (std::regex_search(inference, m, std::regex("adapter waits timed out (\\d+)")))
    j["adapter_timeouts_flooded_all"] = std::stoll(m[1]);
  // Those of the recorded episodes: a warm-up episode that fell short was run again, unrecorded.
  std::set<uint64_t> recorded;
  std::ifstream records(flooded.out + "/episodes.jsonl");
  for (std::string line; std::getline(records, line);) recorded.insert(nlohmann::json::parse(line)["episode_id"].get<uint64_t>());
  const std::regex timeout_line("episode (\\d+) step \\d+: adapter version \\d+ is due but not here");
  int64_t in_recorded = 0;
  for (auto it = std::sregex_iterator(inference.begin(), inference.end(), timeout_line); it != std::sregex_iterator(); ++it)
    in_recorded += recorded.count(std::stoull((*it)[1]));
  j["adapter_timeouts_flooded"] = in_recorded;
  for (const auto& [name, samples] : flooded.rss_kib)
    j["rss_kib"][name] = {{"first", samples.front()}, {"middle", samples[samples.size() / 2]}, {"last", samples.back()},
                          {"samples", samples.size()}};
  j["shutdown"] = shutdown_summaries(flooded.out + "/logs");
  j["targets"] = {{"flooded_per_quiet", 2.0}, {"adapter_timeouts_flooded", 0}};
  std::printf("%s\n", j.dump(2).c_str());
  if (!json_path.empty()) std::ofstream(json_path) << j.dump(2) << "\n";
  std::fprintf(stderr, "the two runs' records and service logs are in %s\n", out.c_str());
}

}  // namespace ttvla::cli
