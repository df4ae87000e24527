// `ttvla`: the command line of the project (README, "The `ttvla` command").
#include <malloc.h>

#include <cstdio>
#include <exception>

#include <nlohmann/json.hpp>

#include "commands.h"
#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/policy/actor.h"
#include "ttvla/policy/model.h"

namespace {

// `ttvla version`: what a recording or a benchmark depends on: the build's SIMD level (floating
// point results are exact only between builds of one level) and the shipped policy.
void add_version_command(CLI::App& app) {
  static std::string weights = ttvla::policy::default_model_path();
  static bool as_json = false;
  CLI::App* cmd = app.add_subcommand("version", "the version, SIMD level and shipped policy of this build");
  cmd->add_option("--weights", weights, "policy weights to identify")->capture_default_str();
  cmd->add_flag("--json", as_json, "print JSON");
  cmd->callback([] {
    const std::string id = ttvla::policy::CompactVla::load(weights).base_model_id();
    if (as_json) {
      std::printf("%s\n", nlohmann::json{{"version", TTVLA_VERSION}, {"simd_level", TTVLA_SIMD_LEVEL},
                                         {"weights", weights}, {"base_model_id", id}}.dump(1).c_str());
    } else {
      std::printf("ttvla %s, SIMD level %s\npolicy %s: base_model_id %s\n", TTVLA_VERSION, TTVLA_SIMD_LEVEL,
                  weights.c_str(), id.c_str());
    }
  });
}

}  // namespace

int main(int argc, char** argv) {
  ttvla::init_logging("ttvla");
  // Training and benchmarks allocate large short-lived buffers (Eigen temporaries of batch
  // backward passes); keep them on the heap instead of mmap/munmap and their page faults.
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  CLI::App app{"ttvla: test-time reinforcement learning of vision-language-action policies"};
  app.require_subcommand(1);
  ttvla::cli::add_render_command(app);
  ttvla::cli::add_collect_command(app);
  ttvla::cli::add_eval_command(app);
  ttvla::cli::add_bench_command(app);
  ttvla::cli::add_up_command(app);
  ttvla::cli::add_verify_reference_command(app);
  ttvla::cli::add_soak_command(app);
  ttvla::cli::add_record_commands(app);
  ttvla::cli::add_train_command(app, argc, argv);
  add_version_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ttvla: error: %s\n", e.what());
    return ttvla::exit_status() != 0 ? ttvla::exit_status() : 1;
  }
  return ttvla::exit_status();  // 0, or a fault only a new process mends (common/shutdown.h)
}
