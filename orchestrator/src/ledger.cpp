// The run ledger: see ledger.h.
#include "ttvla/orchestrator/ledger.h"

#include <algorithm>
#include <filesystem>
#include <stdexcept>

namespace ttvla::orchestrator {

nlohmann::json EpisodeRecord::to_json() const {
  nlohmann::json j = {{"task", task},     {"arm", arm},           {"policy", policy},   {"seed", seed},
                      {"episode_id", episode_id}, {"finished", finished}, {"success", success}, {"reason", reason},
                      {"wall_s", wall_s}, {"progress", progress}};
  if (!updates.empty()) j["updates"] = updates;
  return j;
}

namespace {

// nlohmann's get<uint64_t>() of a number like 1e76 is a float-to-integer conversion out of range,
// undefined behaviour (found by fuzzing the ledger): integers must be written as integers.
uint64_t unsigned_field(const nlohmann::json& j, const char* key) {
  const nlohmann::json& v = j.at(key);
  if (!v.is_number_integer() || (!v.is_number_unsigned() && v.get<int64_t>() < 0))
    throw std::invalid_argument(std::string("'") + key + "' is not a non-negative integer");
  return v.get<uint64_t>();
}

}  // namespace

EpisodeRecord EpisodeRecord::from_json(const nlohmann::json& j) {
  EpisodeRecord r;
  r.task = j.at("task").get<std::string>();
  r.arm = j.at("arm").get<std::string>();
  r.policy = j.at("policy").get<std::string>();
  r.seed = unsigned_field(j, "seed");
  r.episode_id = unsigned_field(j, "episode_id");
  r.finished = j.at("finished").get<bool>();
  r.success = j.at("success").get<bool>();
  r.reason = j.at("reason").get<std::string>();
  r.wall_s = j.at("wall_s").get<double>();
  if (j.contains("progress")) {
    // Progress is in [0, 1], -1 where none came; anything else (1e300 would not even fit a float).
    for (const double p : j["progress"].get<std::vector<double>>()) {
      if (!(p == -1.0 || (p >= 0.0 && p <= 1.0)))
        throw std::invalid_argument("'progress' holds " + std::to_string(p) + ", expected values in [0, 1] or -1");
      r.progress.push_back(static_cast<float>(p));
    }
  }
  if (j.contains("updates")) {
    if (!j["updates"].is_array()) throw std::invalid_argument("'updates' is not an array");
    r.updates = j["updates"];
  }
  return r;
}

std::vector<EpisodeRecord> read_episode_records(const std::string& path) {
  std::vector<EpisodeRecord> out;
  std::ifstream in(path);
  int number = 0;
  for (std::string line; std::getline(in, line);) {
    ++number;
    if (line.empty()) continue;
    try {
      out.push_back(EpisodeRecord::from_json(nlohmann::json::parse(line)));
    } catch (const std::exception& e) {
      throw std::runtime_error(path + ":" + std::to_string(number) + ": not an episode record (" + e.what() +
                               "); fix or remove the line to resume");
    }
  }
  return out;
}

int ShardPlan::shard_of(size_t task_index, uint64_t trial) const {
  const size_t index = by_task ? task_index : task_index * static_cast<size_t>(trials) + trial;
  return static_cast<int>(index % static_cast<size_t>(count));
}

int ShardPlan::episodes_of(int shard, size_t tasks) const {
  int n = 0;
  for (size_t task_index = 0; task_index < tasks; ++task_index)
    for (int trial = 0; trial < trials; ++trial) n += shard_of(task_index, static_cast<uint64_t>(trial)) == shard;
  return n;
}

void refuse_unless_resuming(const std::string& episodes_path, bool resume) {
  std::error_code ec;
  if (!resume && std::filesystem::exists(episodes_path, ec) && std::filesystem::file_size(episodes_path, ec) > 0)
    throw std::invalid_argument(std::filesystem::path(episodes_path).parent_path().string() +
                                " already has episodes: pass --resume to continue that run, or another --out");
}

RunLedger::RunLedger(std::string path, bool resume) : path_(std::move(path)) {
  refuse_unless_resuming(path_, resume);
  if (resume) {
    for (auto& r : read_episode_records(path_)) {
      if (r.finished)
        records_.push_back(std::move(r));
      else
        ++dropped_;
    }
    if (dropped_ > 0) {  // rewritten without them, atomically
      std::ofstream rewritten(path_ + ".tmp", std::ios::trunc);
      for (const auto& r : records_) rewritten << r.to_json().dump() << "\n";
      rewritten.close();
      if (!rewritten) throw std::runtime_error("cannot rewrite " + path_ + " (through " + path_ + ".tmp)");
      std::filesystem::rename(path_ + ".tmp", path_);
    }
  }
  for (const auto& r : records_) on_record_.insert(key_of(r)), successes_ += r.success;
  out_.open(path_, std::ios::app);
  if (!out_) throw std::runtime_error("cannot open " + path_ + " for appending");
}

void RunLedger::append(const EpisodeRecord& record) {
  out_ << record.to_json().dump() << std::endl;
  if (!out_) throw std::runtime_error("cannot append to " + path_);
  on_record_.insert(key_of(record));
  successes_ += record.success;
  records_.push_back(record);
}

void distribute_to_workers(const std::string& merged_path, const std::vector<std::string>& worker_paths,
                           const std::vector<std::string>& tasks, uint64_t seed, const ShardPlan& plan) {
  std::vector<std::set<EpisodeKey>> have(worker_paths.size());
  for (size_t i = 0; i < worker_paths.size(); ++i)
    for (const auto& r : read_episode_records(worker_paths[i])) have[i].insert(key_of(r));
  for (const auto& r : read_episode_records(merged_path)) {
    const auto task = std::find(tasks.begin(), tasks.end(), r.task);
    if (task == tasks.end() || r.seed < seed || r.seed >= seed + static_cast<uint64_t>(plan.trials)) continue;
    const auto i = static_cast<size_t>(plan.shard_of(static_cast<size_t>(task - tasks.begin()), r.seed - seed));
    if (!have[i].insert(key_of(r)).second) continue;
    std::filesystem::create_directories(std::filesystem::path(worker_paths[i]).parent_path());
    std::ofstream(worker_paths[i], std::ios::app) << r.to_json().dump() << "\n";
  }
}

std::vector<EpisodeRecord> merge_worker_records(const std::vector<std::string>& worker_paths,
                                                const std::string& merged_path) {
  std::vector<EpisodeRecord> records;
  std::set<EpisodeKey> seen;
  std::ofstream merged(merged_path, std::ios::trunc);
  for (const auto& path : worker_paths)
    for (auto& r : read_episode_records(path)) {
      if (!seen.insert(key_of(r)).second) continue;
      merged << r.to_json().dump() << "\n";
      records.push_back(std::move(r));
    }
  if (!merged) throw std::runtime_error("cannot write " + merged_path);
  return records;
}

}  // namespace ttvla::orchestrator
