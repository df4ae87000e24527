// Evaluation reports: see eval_report.h.
#include "eval_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <stdexcept>

#include "plot.h"
#include "ttvla/common/stats.h"

namespace ttvla::cli {
namespace {

struct ArmStats {
  int episodes = 0, successes = 0;
  std::map<uint64_t, int> by_seed;  // seed -> success (the pairing key)
  double rate() const { return episodes ? double(successes) / episodes : 0.0; }
};

// Outcomes of two arms on the seeds both ran, appended pair by pair.
void append_pairs(const ArmStats& a, const ArmStats& b, std::vector<int>& first, std::vector<int>& second) {
  for (const auto& [seed, s] : a.by_seed) {
    auto it = b.by_seed.find(seed);
    if (it != b.by_seed.end()) first.push_back(s), second.push_back(it->second);
  }
}

// Paired comparison of two arms' outcomes (same order).
nlohmann::json compare(const std::vector<int>& first, const std::vector<int>& second) {
  const stats::PairedDifference d = stats::paired_difference(first, second);
  double base = 0;
  for (int s : first) base += s;
  base = first.empty() ? 0 : base / first.size();
  nlohmann::json j = {{"pairs", first.size()},
                      {"delta", d.mean},
                      {"delta_ci95", {d.low, d.high}},
                      {"only_first", d.only_first},
                      {"only_second", d.only_second},
                      {"mcnemar_p", stats::mcnemar_exact_p(d.only_first, d.only_second)}};
  j["relative_gain"] = base > 0 ? nlohmann::json(d.mean / base) : nlohmann::json(nullptr);
  return j;
}

std::string percent(double v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "%.1f", std::abs(v) < 5e-4 ? 0.0 : 100.0 * v);  // no "-0.0"
  return buf;
}

}  // namespace

nlohmann::json EpisodeRecord::to_json() const {
  nlohmann::json j = {{"task", task},     {"arm", arm},           {"policy", policy},   {"seed", seed},
                      {"episode_id", episode_id}, {"finished", finished}, {"success", success}, {"reason", reason},
                      {"wall_s", wall_s}, {"progress", progress}};
  if (!updates.empty()) j["updates"] = updates;
  return j;
}

EpisodeRecord EpisodeRecord::from_json(const nlohmann::json& j) {
  EpisodeRecord r;
  r.task = j.at("task").get<std::string>();
  r.arm = j.at("arm").get<std::string>();
  r.policy = j.at("policy").get<std::string>();
  r.seed = j.at("seed").get<uint64_t>();
  r.episode_id = j.at("episode_id").get<uint64_t>();
  r.finished = j.at("finished").get<bool>();
  r.success = j.at("success").get<bool>();
  r.reason = j.at("reason").get<std::string>();
  r.wall_s = j.at("wall_s").get<double>();
  if (j.contains("progress")) r.progress = j["progress"].get<std::vector<float>>();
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

void write_eval_report(const std::string& dir, const nlohmann::json& header, const std::vector<std::string>& tasks,
                       const std::vector<std::string>& arms, const std::vector<EpisodeRecord>& records,
                       const TaskGroups& groups, int update_interval) {
  std::map<std::pair<std::string, std::string>, ArmStats> by;  // (task, arm)
  int not_finished = 0;
  for (const auto& r : records) {
    ArmStats& s = by[{r.task, r.arm}];
    ++s.episodes;
    s.successes += r.success;
    s.by_seed[r.seed] = r.success;
    not_finished += !r.finished;
  }
  nlohmann::json j = header;
  j["format"] = "ttvla-results/1";
  j["tasks"] = nlohmann::json::array();
  j["comparisons"] = nlohmann::json::array();
  std::ofstream csv(dir + "/results.csv");
  csv << "task,arm,episodes,successes,success_rate,ci95_low,ci95_high\n";
  for (const auto& task : tasks)
    for (const auto& arm : arms) {
      auto it = by.find({task, arm});
      if (it == by.end()) continue;
      const ArmStats& s = it->second;
      const auto [lo, hi] = stats::wilson_interval(s.successes, s.episodes);
      std::vector<uint64_t> seeds;
      for (const auto& [seed, ok] : s.by_seed) seeds.push_back(seed);
      j["tasks"].push_back({{"task", task}, {"arm", arm}, {"policy", header.value("policy", "")},
                            {"episodes", s.episodes}, {"successes", s.successes}, {"success_rate", s.rate()},
                            {"ci95", {lo, hi}}, {"seeds", seeds}});
      csv << task << "," << arm << "," << s.episodes << "," << s.successes << "," << s.rate() << "," << lo << ","
          << hi << "\n";
    }
  // Paired comparisons of every later arm against the first, per task and pooled.
  for (size_t k = 1; k < arms.size(); ++k) {
    std::vector<int> pooled_first, pooled_second;  // every task's pairs
    for (const auto& task : tasks) {
      auto a = by.find({task, arms[0]}), b = by.find({task, arms[k]});
      if (a == by.end() || b == by.end()) continue;
      std::vector<int> first, second;
      append_pairs(a->second, b->second, first, second);
      nlohmann::json c = compare(first, second);
      c["task"] = task, c["first"] = arms[0], c["second"] = arms[k];
      j["comparisons"].push_back(c);
      append_pairs(a->second, b->second, pooled_first, pooled_second);
    }
    nlohmann::json pooled = compare(pooled_first, pooled_second);
    pooled["task"] = "pooled", pooled["first"] = arms[0], pooled["second"] = arms[k];
    j["comparisons"].push_back(pooled);
  }
  j["episodes_not_finished"] = not_finished;
  const std::string path = dir + "/results.json";
  std::ofstream(path + ".tmp") << j.dump(2) << "\n";
  std::filesystem::rename(path + ".tmp", path);

  // results.md: Table 1's layout, one column per task, groups with their averages.
  std::ofstream md(dir + "/results.md");
  md << "# " << header.value("suite", "") << ": success rate (%), " << header.value("trials", 0)
     << " paired trials per task, seeds from " << header.value("seed", 0) << "\n\n";
  for (const auto& [group, group_tasks] : groups) {
    std::vector<std::string> present;
    for (const auto& t : group_tasks)
      if (std::find(tasks.begin(), tasks.end(), t) != tasks.end()) present.push_back(t);
    if (present.empty()) continue;
    md << "## " << group << "\n\n| arm |";
    for (const auto& t : present) md << " " << t << " |";
    md << " avg |\n|---|";
    for (size_t i = 0; i <= present.size(); ++i) md << "---|";
    md << "\n";
    std::vector<double> averages;
    for (const auto& arm : arms) {
      md << "| " << arm << " |";
      double sum = 0;
      for (const auto& t : present) {
        const double r = by.count({t, arm}) ? by[{t, arm}].rate() : 0.0;
        sum += r;
        md << " " << percent(r) << " |";
      }
      averages.push_back(sum / present.size());
      md << " " << percent(averages.back()) << " |\n";
    }
    for (size_t k = 1; k < arms.size(); ++k) {
      md << "| delta (" << arms[k] << ") |";
      for (const auto& t : present)
        md << " " << (by.count({t, arms[k]}) && by.count({t, arms[0]})
                          ? percent(by[{t, arms[k]}].rate() - by[{t, arms[0]}].rate())
                          : "") << " |";
      md << " " << percent(averages[k] - averages[0]) << " |\n| relative gain (" << arms[k] << ") |";
      for (const auto& t : present) {
        const double b = by.count({t, arms[0]}) ? by[{t, arms[0]}].rate() : 0.0;
        md << " " << (b > 0 && by.count({t, arms[k]}) ? percent(by[{t, arms[k]}].rate() / b - 1) : "n/a") << " |";
      }
      md << " " << (averages[0] > 0 ? percent(averages[k] / averages[0] - 1) : "n/a") << " |\n";
    }
    md << "\n";
  }
  for (const auto& c : j["comparisons"])
    if (c["task"] == "pooled")
      md << "Pooled over the tasks: delta " << percent(c["delta"].get<double>()) << " points (95% CI "
         << percent(c["delta_ci95"][0].get<double>()) << " to " << percent(c["delta_ci95"][1].get<double>())
         << "), McNemar exact p = " << c["mcnemar_p"].get<double>() << " (" << c["only_first"] << " pairs only "
         << c["first"].get<std::string>() << ", " << c["only_second"] << " only " << c["second"].get<std::string>()
         << ").\n";

  // success.png: one series per arm over the tasks (x = task index), with interval whiskers as
  // separate two-point series.
  LinePlot plot;
  plot.title = "success rate per task (95% Wilson intervals)";
  plot.x_label = "task (order of results.csv)";
  plot.y_label = "success";
  const int colours[4][3] = {{40, 90, 200}, {220, 80, 30}, {40, 160, 60}, {120, 60, 160}};
  for (size_t k = 0; k < arms.size(); ++k) {
    PlotSeries s{arms[k], {}, {}, colours[k % 4][0], colours[k % 4][1], colours[k % 4][2], true, false};
    for (size_t t = 0; t < tasks.size(); ++t) {
      auto it = by.find({tasks[t], arms[k]});
      if (it == by.end()) continue;
      const double x = t + 0.15 * k;
      s.x.push_back(x), s.y.push_back(it->second.rate());
    }
    plot.series.push_back(s);
  }
  for (size_t k = 0; k < arms.size(); ++k)
    for (size_t t = 0; t < tasks.size(); ++t) {
      auto it = by.find({tasks[t], arms[k]});
      if (it == by.end()) continue;
      const auto [lo, hi] = stats::wilson_interval(it->second.successes, it->second.episodes);
      const double x = t + 0.15 * k;
      plot.series.push_back({"", {x, x}, {lo, hi}, colours[k % 4][0], colours[k % 4][1], colours[k % 4][2]});
    }
  plot.save(dir + "/success.png");

  // progress.png: the first episode of each arm that has a progress curve, with the update
  // steps (every K) marked on the TT-VLA curve.
  LinePlot curves;
  curves.title = "progress of the first episode per arm (dots: adapter updates every K steps)";
  curves.x_label = "step";
  curves.y_label = "progress";
  for (size_t k = 0; k < arms.size(); ++k)
    for (const auto& r : records)
      if (r.arm == arms[k] && !r.progress.empty()) {
        PlotSeries s{arms[k] + " " + r.task + " seed " + std::to_string(r.seed), {}, {}, colours[k % 4][0],
                     colours[k % 4][1], colours[k % 4][2]};
        PlotSeries marks{"", {}, {}, colours[k % 4][0], colours[k % 4][1], colours[k % 4][2], true, false};
        for (size_t t = 0; t < r.progress.size(); ++t) {
          if (r.progress[t] < 0) continue;
          s.x.push_back(t), s.y.push_back(r.progress[t]);
          if (arms[k] != "baseline" && update_interval > 0 && t > 0 && t % update_interval == 0)
            marks.x.push_back(t), marks.y.push_back(r.progress[t]);
        }
        curves.series.push_back(s);
        if (!marks.x.empty()) curves.series.push_back(marks);
        break;
      }
  if (!curves.series.empty()) curves.save(dir + "/progress.png");
}

}  // namespace ttvla::cli
