// Evaluation reports: see eval_report.h.
#include "eval_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <stdexcept>

#include "commands.h"
#include "plot.h"
#include "ttvla/common/stats.h"

namespace ttvla::cli {
namespace {

// One value of an option as JSON of the option's type (CLI11's type name: INT, UINT, FLOAT,
// BOOLEAN, else text), read by CLI11's own conversion, the one that set the option's variable.
nlohmann::json option_value(const ParsedOption& option, const std::string& type, const std::string& text) {
  auto read = [&](auto value) -> nlohmann::json {
    if (!CLI::detail::lexical_cast(text, value))
      throw std::logic_error("--" + option.name + ": '" + text + "' is not a " + type);
    return value;
  };
  if (type == "INT") return read(int64_t{});
  if (type == "UINT") return read(uint64_t{});
  if (type == "FLOAT") return read(double{});
  if (type == "BOOLEAN") return read(bool{});
  return text;
}

struct ArmStats {
  int episodes = 0, successes = 0;
  std::map<uint64_t, int> by_seed;  // seed -> success (the pairing key)
  std::map<uint64_t, double> final_kl;  // seed -> kl_to_base after the episode's last update (learning arms)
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

// Pairs of two arms on the later half of the seeds both ran (the learning arms' second half).
void append_second_half(const ArmStats& a, const ArmStats& b, std::vector<int>& first, std::vector<int>& second) {
  std::vector<std::pair<int, int>> pairs;
  for (const auto& [seed, s] : a.by_seed)
    if (auto it = b.by_seed.find(seed); it != b.by_seed.end()) pairs.emplace_back(s, it->second);
  for (size_t i = pairs.size() / 2; i < pairs.size(); ++i) first.push_back(pairs[i].first), second.push_back(pairs[i].second);
}

// Success per block of kBlockEpisodes in seed order (the order a learning arm ran them in).
constexpr int kBlockEpisodes = 20;
nlohmann::json learning_curve(const ArmStats& s) {
  nlohmann::json blocks = nlohmann::json::array();
  int n = 0, k = 0;
  uint64_t first_seed = 0;
  for (const auto& [seed, ok] : s.by_seed) {
    if (n == 0) first_seed = seed;
    ++n, k += ok;
    if (n == kBlockEpisodes) {
      const auto [lo, hi] = stats::wilson_interval(k, n);
      blocks.push_back({{"first_seed", first_seed}, {"episodes", n}, {"successes", k}, {"ci95", {lo, hi}}});
      n = 0, k = 0;
    }
  }
  if (n > 0) {
    const auto [lo, hi] = stats::wilson_interval(k, n);
    blocks.push_back({{"first_seed", first_seed}, {"episodes", n}, {"successes", k}, {"ci95", {lo, hi}}});
  }
  return blocks;
}

// Episodes binned by how far the adapter had moved the policy at their end (kl_to_base of the
// last update, nats), with the success rate of each bin.
nlohmann::json kl_bins(const ArmStats& s) {
  const double edges[] = {0.0, 0.01, 0.1, 1.0, INFINITY};
  nlohmann::json bins = nlohmann::json::array();
  for (size_t b = 0; b + 1 < std::size(edges); ++b) {
    int n = 0, k = 0;
    for (const auto& [seed, kl] : s.final_kl)
      if (kl >= edges[b] && kl < edges[b + 1]) ++n, k += s.by_seed.at(seed);
    if (n == 0) continue;
    const auto [lo, hi] = stats::wilson_interval(k, n);
    bins.push_back({{"kl_from", edges[b]}, {"kl_to", std::isinf(edges[b + 1]) ? nlohmann::json(nullptr) : nlohmann::json(edges[b + 1])},
                    {"episodes", n}, {"successes", k}, {"ci95", {lo, hi}}});
  }
  return bins;
}

const int* colours_of(size_t k) {
  static const int colours[4][3] = {{40, 90, 200}, {220, 80, 30}, {40, 160, 60}, {120, 60, 160}};
  return colours[k % 4];
}

std::string percent(double v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "%.1f", std::abs(v) < 5e-4 ? 0.0 : 100.0 * v);  // no "-0.0"
  return buf;
}

}  // namespace

nlohmann::json report_header(const CLI::App& command) {
  nlohmann::json options = nlohmann::json::object();
  for (const ParsedOption& option : parsed_options(command)) {
    if (option.flag) {
      options[option.name] = option.values.front() == "true";
      continue;
    }
    const std::string type_name = option.option->get_type_name();
    const std::string type = type_name.substr(0, type_name.find(':'));  // without its checks' descriptions
    const bool number = type == "INT" || type == "UINT" || type == "FLOAT";
    if (option.values.empty()) {
      if (number)
        throw std::logic_error("--" + option.name + ": a number option with no value given and no default on record");
      options[option.name] = "";
    } else if (option.values.size() == 1) {
      options[option.name] = option_value(option, type, option.values.front());
    } else {
      for (const auto& value : option.values) options[option.name].push_back(option_value(option, type, value));
    }
  }
  return {{"options", options}};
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
    if (!r.updates.empty() && r.updates.back().contains("shift"))
      s.final_kl[r.seed] = r.updates.back()["shift"].value("kl_to_base", 0.0);
    not_finished += !r.finished;
  }
  const nlohmann::json& options = header.at("options");
  nlohmann::json j = header;
  j["format"] = "ttvla-results/2";  // 2: the options under "options", each keyed by its own name
  j["tasks"] = nlohmann::json::array();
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
      j["tasks"].push_back({{"task", task}, {"arm", arm}, {"policy", options.value("policy", "")},
                            {"episodes", s.episodes}, {"successes", s.successes}, {"success_rate", s.rate()},
                            {"ci95", {lo, hi}}, {"seeds", seeds}});
      csv << task << "," << arm << "," << s.episodes << "," << s.successes << "," << s.rate() << "," << lo << ","
          << hi << "\n";
    }
  // Paired comparisons of every later arm against the first, per task and pooled: on all the
  // seeds both ran, and on each task's later half of them (where a learner that carries its
  // adapter over should show what it learned).
  using Pairing = void (*)(const ArmStats&, const ArmStats&, std::vector<int>&, std::vector<int>&);
  for (const auto& [key, pairing] : {std::pair<const char*, Pairing>{"comparisons", append_pairs},
                                     {"comparisons_second_half", append_second_half}}) {
    j[key] = nlohmann::json::array();
    for (size_t k = 1; k < arms.size(); ++k) {
      std::vector<int> pooled_first, pooled_second;  // every task's pairs
      for (const auto& task : tasks) {
        auto a = by.find({task, arms[0]}), b = by.find({task, arms[k]});
        if (a == by.end() || b == by.end()) continue;
        std::vector<int> first, second;
        pairing(a->second, b->second, first, second);
        nlohmann::json c = compare(first, second);
        c["task"] = task, c["first"] = arms[0], c["second"] = arms[k];
        j[key].push_back(c);
        pooled_first.insert(pooled_first.end(), first.begin(), first.end());
        pooled_second.insert(pooled_second.end(), second.begin(), second.end());
      }
      nlohmann::json pooled = compare(pooled_first, pooled_second);
      pooled["task"] = "pooled", pooled["first"] = arms[0], pooled["second"] = arms[k];
      j[key].push_back(pooled);
    }
  }
  j["learning_curves"] = nlohmann::json::array();
  for (const auto& task : tasks)
    for (const auto& arm : arms)
      if (auto it = by.find({task, arm}); it != by.end()) {
        nlohmann::json c = {{"task", task}, {"arm", arm}, {"block_episodes", kBlockEpisodes},
                            {"blocks", learning_curve(it->second)}};
        if (!it->second.final_kl.empty()) c["success_by_final_kl_to_base"] = kl_bins(it->second);
        j["learning_curves"].push_back(c);
      }
  j["episodes_not_finished"] = not_finished;
  const std::string path = dir + "/results.json";
  std::ofstream(path + ".tmp") << j.dump(2) << "\n";
  std::filesystem::rename(path + ".tmp", path);

  // results.md: Table 1's layout, one column per task, groups with their averages.
  std::ofstream md(dir + "/results.md");
  md << "# " << options.value("suite", "") << ": success rate (%), " << options.value("trials", 0)
     << " paired trials per task, seeds from " << options.value("seed", uint64_t{0}) << "\n\n";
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

  md << "\n## Learning curves: success per block of " << kBlockEpisodes << " episodes in seed order (%)\n\n";
  for (const auto& c : j["learning_curves"]) {
    md << "- " << c["task"].get<std::string>() << ", " << c["arm"].get<std::string>() << ":";
    for (const auto& b : c["blocks"])
      md << " " << percent(b["successes"].get<double>() / b["episodes"].get<double>());
    md << "\n";
  }
  if (j.contains("comparisons_second_half"))
    for (const auto& c : j["comparisons_second_half"])
      if (c["task"] == "pooled")
        md << "\nSecond half of the seeds, " << c["second"].get<std::string>() << " against " << c["first"].get<std::string>()
           << ": delta " << percent(c["delta"].get<double>()) << " points (95% CI " << percent(c["delta_ci95"][0].get<double>())
           << " to " << percent(c["delta_ci95"][1].get<double>()) << "), McNemar exact p = " << c["mcnemar_p"].get<double>()
           << " (" << c["pairs"] << " pairs).\n";

  // kl.png: how far each learning arm's adapter had moved the policy, per update (x = the
  // update's step in its episode, y = kl_to_base), the mean over episodes.
  LinePlot kl;
  kl.title = "KL(adapted || base) after each update, mean over episodes (nats)";
  kl.x_label = "step of the episode";
  kl.y_label = "kl_to_base";
  for (size_t k = 0; k < arms.size(); ++k) {
    std::map<int, std::pair<double, int>> at_step;
    for (const auto& r : records)
      if (r.arm == arms[k])
        for (const auto& u : r.updates)
          if (u.contains("shift")) {
            auto& [sum, n] = at_step[u.value("after_step", 0)];
            sum += u["shift"].value("kl_to_base", 0.0), ++n;
          }
    if (at_step.empty()) continue;
    PlotSeries sr{arms[k], {}, {}, colours_of(k)[0], colours_of(k)[1], colours_of(k)[2], true, true};
    for (const auto& [step, sn] : at_step) sr.x.push_back(step), sr.y.push_back(sn.first / sn.second);
    kl.series.push_back(sr);
  }
  if (!kl.series.empty()) kl.save(dir + "/kl.png");

  // success.png: one series per arm over the tasks (x = task index), with interval whiskers as
  // separate two-point series.
  LinePlot plot;
  plot.title = "success rate per task (95% Wilson intervals)";
  plot.x_label = "task";
  plot.y_label = "success";
  plot.x_categories = tasks;
  plot.width = std::max(900, 100 + 70 * static_cast<int>(tasks.size()));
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

  // learning.png, where an arm learns: success per block of kBlockEpisodes in seed order, pooled
  // over the tasks (block b holds each task's episodes b * kBlockEpisodes ...), every arm.
  const bool any_learns = std::any_of(arms.begin(), arms.end(), [](const std::string& a) { return a != "baseline"; });
  if (any_learns) {
    LinePlot learning;
    learning.title = "success per block of " + std::to_string(kBlockEpisodes) + " episodes in seed order, all tasks";
    learning.x_label = "first episode of the block (per task)";
    learning.y_label = "success";
    size_t most_blocks = 0;
    for (size_t k = 0; k < arms.size(); ++k) {
      std::map<int, std::pair<int, int>> block;  // block -> (successes, episodes)
      for (const auto& task : tasks)
        if (auto it = by.find({task, arms[k]}); it != by.end()) {
          int index = 0;
          for (const auto& [seed, ok] : it->second.by_seed) {
            auto& [s, n] = block[index++ / kBlockEpisodes];
            s += ok, ++n;
          }
        }
      PlotSeries sr{arms[k], {}, {}, colours[k % 4][0], colours[k % 4][1], colours[k % 4][2], true, true};
      for (const auto& [b, sn] : block) {
        const double x = b * kBlockEpisodes + 0.6 * k;  // arms side by side, so their whiskers show
        sr.x.push_back(x), sr.y.push_back(double(sn.first) / sn.second);
        const auto [lo, hi] = stats::wilson_interval(sn.first, sn.second);
        learning.series.push_back({"", {x, x}, {lo, hi}, colours[k % 4][0], colours[k % 4][1], colours[k % 4][2]});
      }
      most_blocks = std::max(most_blocks, block.size());
      learning.series.push_back(sr);
    }
    if (most_blocks >= 2) learning.save(dir + "/learning.png");
  }
}

}  // namespace ttvla::cli
