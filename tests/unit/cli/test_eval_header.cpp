// results.json's header from `ttvla eval`'s and `ttvla up`'s own command definitions
// (report_header): every option of the command under "options", keyed by its name without the
// dashes, as JSON of its type, at the value it had (given, or the command's default); and the
// report reads the run's suite, trials, seed and policy from there.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include <nlohmann/json.hpp>

#include "../../support/scratch.h"
#include "commands.h"
#include "eval_report.h"

namespace ttvla::cli {
namespace {

// The eval and up commands as `ttvla` defines them, parsed from `command_line` without running.
// The commands' callbacks stay: they own the options' storage (replacing them freed it before
// the parse wrote the values: a heap use after free AddressSanitizer found). The app's own
// parse-complete callback runs after the values are stored and before the commands' callbacks;
// it stops there.
struct ParsedCommands {
  struct Parsed {};
  CLI::App app;
  CLI::App* command = nullptr;
  explicit ParsedCommands(const std::string& command_line) {
    add_eval_command(app);
    add_up_command(app);
    app.parse_complete_callback([] { throw Parsed{}; });
    try {
      app.parse(command_line, false);
      ADD_FAILURE() << "the command would have run";
    } catch (const Parsed&) {
    }
    command = app.get_subcommands().front();
  }
};

// The JSON types the header must give, by option; any other option is text.
const std::set<std::string> kIntegers = {"trials", "seed", "horizon", "update-interval", "epochs", "restarts",
                                         "retries", "workers", "domain", "deploy-epochs", "deploy-replay-episodes",
                                         "deploy-minibatch", "deploy-warmup-episodes", "deploy-guard-window"};
const std::set<std::string> kFloats = {"lr", "temperature", "episode-timeout", "join-timeout", "deploy-lr",
                                       "deploy-kl-coef", "deploy-kl-max", "deploy-guard-z", "deploy-guard-margin"};
const std::set<std::string> kFlags = {"greedy", "continual", "resume"};

TEST(EvalHeader, HoldsEveryOptionOfTheCommandAsJsonOfItsType) {
  for (const char* name : {"eval", "up"}) {
    ParsedCommands parsed(std::string(name) + " --out /tmp/somewhere");
    const nlohmann::json header = report_header(*parsed.command);
    ASSERT_EQ(header.size(), 1u) << header.dump(1);
    const nlohmann::json& options = header.at("options");
    size_t long_options = 0;
    for (const CLI::Option* option : parsed.command->get_options()) {
      const std::string flag = option->get_name();
      if (flag == "--help") continue;
      ++long_options;
      ASSERT_EQ(flag.rfind("--", 0), 0u) << flag;
      const std::string key = flag.substr(2);
      ASSERT_TRUE(options.contains(key)) << name << ": " << flag << " is not in " << options.dump(1);
      const nlohmann::json& value = options[key];
      if (kIntegers.count(key))
        EXPECT_TRUE(value.is_number_integer()) << key << ": " << value;
      else if (kFloats.count(key))
        EXPECT_TRUE(value.is_number()) << key << ": " << value;
      else if (kFlags.count(key))
        EXPECT_TRUE(value.is_boolean()) << key << ": " << value;
      else
        EXPECT_TRUE(value.is_string()) << key << ": " << value << " (a new number option? list it above)";
    }
    EXPECT_EQ(options.size(), long_options) << "one key per option, no other";
    for (const auto& set : {kIntegers, kFloats, kFlags})
      for (const auto& key : set) EXPECT_TRUE(options.contains(key)) << key << ": the test's list names a gone option";
  }
}

TEST(EvalHeader, GivenOptionsShowTheirValuesAndTheOthersTheirDefaults) {
  ParsedCommands parsed(
      "eval --out /tmp/run --horizon 20 --greedy --seed 18446744073709551615 --deploy-lr 3e-7 --suite vision "
      "--policy vla --arms baseline,deploy --temperature 0.5");
  const nlohmann::json options = report_header(*parsed.command).at("options");
  EXPECT_EQ(options["out"], "/tmp/run");
  EXPECT_EQ(options["horizon"], 20);
  EXPECT_EQ(options["greedy"], true);
  EXPECT_EQ(options["seed"].get<uint64_t>(), 18446744073709551615ull) << "every bit of a 64-bit seed";
  EXPECT_EQ(options["deploy-lr"].get<double>(), 3e-7) << "as written, not rounded to the float it sets";
  EXPECT_EQ(options["temperature"].get<double>(), 0.5);
  EXPECT_EQ(options["suite"], "vision");
  EXPECT_EQ(options["policy"], "vla");
  EXPECT_EQ(options["arms"], "baseline,deploy");
  // Defaults: EvalOptions' and the learner's.
  EXPECT_EQ(options["trials"], 10);
  EXPECT_EQ(options["update-interval"], 8);
  EXPECT_EQ(options["lr"].get<double>(), 1e-4);
  EXPECT_EQ(options["continual"], false);
  EXPECT_EQ(options["resume"], false);
  EXPECT_EQ(options["domain"], -1);
  EXPECT_EQ(options["mode"], "lockstep");
  EXPECT_EQ(options["mapping"], "") << "no default, a text option";
  EXPECT_EQ(options["tasks"], sim::TaskSuite::default_path()) << "--tasks, the suite file";
  EXPECT_FALSE(options["deploy-credit"].get<std::string>().empty());
}

TEST(EvalHeader, UpRecordsItsOwnDefaults) {
  ParsedCommands parsed("up --trials 3");
  const nlohmann::json options = report_header(*parsed.command).at("options");
  EXPECT_EQ(options["trials"], 3);
  EXPECT_EQ(options["suite"], "unseen");
  EXPECT_EQ(options["policy"], "vla");
  EXPECT_EQ(options["arms"], "baseline,deploy");
  EXPECT_EQ(options["estimator"], "oracle");
  EXPECT_EQ(options["workers"], 2);
  EXPECT_EQ(options["out"], "out/up");
}

// A number option neither given nor with its default on record cannot be written down: the
// header refuses it (at the start of the command) instead of recording a made-up 0.
TEST(EvalHeader, ANumberOptionWithoutItsDefaultIsRefused) {
  CLI::App command;
  int count = 5;
  std::string name;
  command.add_option("--count", count);
  command.add_option("--name", name);
  command.parse("", false);
  EXPECT_THROW(report_header(command), std::logic_error);
  command.parse("--count 6", false);
  const nlohmann::json options = report_header(command).at("options");
  EXPECT_EQ(options["count"], 6);
  EXPECT_EQ(options["name"], "");
}

// results.json: the header's options beside the report's own keys, even where an option has the
// name of one (--tasks and the per-task results); the rows and results.md read the run's policy,
// suite, trials and seed from the options.
TEST(EvalHeader, TheReportKeepsTheOptionsApartFromItsOwnKeys) {
  ParsedCommands parsed("eval --out /tmp/run --policy vla --suite obj_pos --trials 2 --seed 40");
  const std::string dir = ttvla::test::scratch_path("eval-header");
  std::filesystem::create_directories(dir);
  std::vector<EpisodeRecord> records(2);
  for (size_t i = 0; i < records.size(); ++i) {
    records[i].task = "obj_pos", records[i].arm = "baseline", records[i].policy = "vla";
    records[i].seed = 40 + i, records[i].success = i == 0, records[i].finished = true;
  }
  write_eval_report(dir, report_header(*parsed.command), {"obj_pos"}, {"baseline"}, records,
                    {{"execution", {"obj_pos"}}}, 8);
  std::ifstream in(dir + "/results.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["format"], "ttvla-results/2");
  EXPECT_EQ(j["options"]["tasks"], sim::TaskSuite::default_path());
  ASSERT_TRUE(j["tasks"].is_array());
  ASSERT_EQ(j["tasks"].size(), 1u);
  EXPECT_EQ(j["tasks"][0]["policy"], "vla");
  EXPECT_EQ(j["tasks"][0]["successes"], 1);
  std::ifstream md(dir + "/results.md");
  std::string title;
  std::getline(md, title);
  EXPECT_EQ(title, "# obj_pos: success rate (%), 2 paired trials per task, seeds from 40");
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace ttvla::cli
