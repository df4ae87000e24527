// `ttvla verify-reference IN.json OUT.json`: solves every problem of a `ttvla-ppo-reference/1`
// file (tests/data/ppo_lora_reference.json or any file of that format) with the project's
// learner math and writes the answers under the keys of the file's expected values. Where the
// input has expected values it also prints the agreement per quantity and a verdict: AGREE, or
// MISMATCH and exit 1. The rule, normwise so that float32 rounding agrees and errors do not, is
// learner::compare_reference's (reference.h); scripts/make-ppo-reference.py makes such files.
#include <nlohmann/json.hpp>

#include <cstdio>
#include <fstream>
#include <memory>
#include <stdexcept>

#include "commands.h"
#include "ttvla/learner/reference.h"

namespace ttvla::cli {
namespace {

struct VerifyOptions {
  std::string in, out;
  double rel_tol = 1e-4, abs_tol = 1e-6;
};

void run_verify(const VerifyOptions& o) {
  std::ifstream f(o.in);
  if (!f) throw std::runtime_error("cannot open " + o.in);
  nlohmann::json in;
  try {
    in = nlohmann::json::parse(f);
  } catch (const nlohmann::json::parse_error& e) {
    throw std::runtime_error(o.in + ": not JSON: " + e.what());
  }
  nlohmann::json answers;
  try {
    answers = learner::solve_reference(in);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(o.in + ": " + e.what());
  }
  std::ofstream out(o.out);
  out << answers.dump(1) << "\n";
  if (!out) throw std::runtime_error("cannot write " + o.out);
  std::printf("%s: %zu cases, %zu GAE problems answered\n", o.out.c_str(), answers["cases"].size(),
              answers["gae"].size());

  const auto agreements = learner::compare_reference(in, answers, o.rel_tol, o.abs_tol);
  if (agreements.empty()) return;  // the file pins no expected values
  int failed = 0;
  // scale: what each error is divided by (normwise err), the quantity's largest magnitude or, for
  // an after-AdamW tensor (marked "step"), its largest step.
  std::printf("%-30s %7s %12s %14s %12s %9s\n", "quantity", "numbers", "max abs err", "scale", "normwise err",
              "tol used");
  for (const auto& a : agreements) {
    std::printf("%-30s %7zu %12.3g %9.3g%5s %12.3g %9.3f%s\n", a.key.c_str(), a.count, a.max_abs_error, a.scale,
                a.step ? " step" : "", a.max_rel_error, a.max_tolerance_used, a.ok() ? "" : "  MISMATCH");
    failed += a.ok() ? 0 : 1;
  }
  if (failed > 0) {
    std::fflush(stdout);  // the table before the error
    throw std::runtime_error(o.in + ": MISMATCH: " + std::to_string(failed) + " of " +
                             std::to_string(agreements.size()) + " quantities disagree with the expected values");
  }
  std::printf("AGREE: %zu quantities within %g of their largest magnitude (%g absolute for tiny values), "
              "after-AdamW values within %g of their largest step plus 4 float32 ulps\n",
              agreements.size(), o.rel_tol, o.abs_tol, o.rel_tol);
}

}  // namespace

void add_verify_reference_command(CLI::App& app) {
  auto opts = std::make_shared<VerifyOptions>();
  CLI::App* cmd = app.add_subcommand(
      "verify-reference", "solve a ttvla-ppo-reference/1 file (PPO + LoRA + AdamW + GAE) and write the answers");
  cmd->add_option("IN", opts->in, "reference problems (JSON)")->required()->check(CLI::ExistingFile);
  cmd->add_option("OUT", opts->out, "answers (JSON, the keys of the expected values)")->required();
  cmd->add_option("--rel-tol", opts->rel_tol,
                  "tolerance relative to each quantity's largest magnitude (normwise; for after-AdamW values, "
                  "to their largest step)")
      ->capture_default_str();
  cmd->add_option("--abs-tol", opts->abs_tol, "absolute tolerance for tiny values (after-AdamW values: 4 float32 ulps)")
      ->capture_default_str();
  cmd->callback([opts] { run_verify(*opts); });
}

}  // namespace ttvla::cli
