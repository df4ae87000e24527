// `ttvla`: the command line of the project (DESIGN section 9).
#include <malloc.h>

#include <cstdio>
#include <exception>

#include "commands.h"
#include "ttvla/common/log.h"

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
  ttvla::cli::add_record_commands(app);
  ttvla::cli::add_train_command(app, argc, argv);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ttvla: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
