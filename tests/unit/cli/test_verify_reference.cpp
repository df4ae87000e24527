// `ttvla verify-reference` on tests/data/ppo_lora_reference_large.json (d_in 20, hidden 24,
// rank 8, batch 8, where the elementwise rule called float32 rounding a MISMATCH): the command
// agrees with the file, exit 0, and its verdict still catches errors: a copy with one expected
// number moved by an error gives MISMATCH and exit 1, a copy moved by rounding does not.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../../support/scratch.h"

namespace {

using nlohmann::json;

const std::string kBin = std::string(TTVLA_BINARY_DIR) + "/bin/ttvla";
const std::string kLarge = std::string(TTVLA_SOURCE_DIR) + "/tests/data/ppo_lora_reference_large.json";

struct CommandResult {
  int status = -1;  // exit code; 128 + signal when killed
  std::string output;
};

// `ttvla verify-reference IN OUT`, stdout and stderr together.
CommandResult verify(const std::string& in) {
  const std::string out = ttvla::test::scratch_path("verify_answers.json");
  CommandResult r;
  FILE* pipe = popen((kBin + " verify-reference " + in + " " + out + " 2>&1").c_str(), "r");
  if (!pipe) return r;
  char buffer[4096];
  while (size_t n = fread(buffer, 1, sizeof buffer, pipe)) r.output.append(buffer, n);
  const int status = pclose(pipe);
  r.status = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  std::filesystem::remove(out);
  return r;
}

json large() {
  std::ifstream f(kLarge);
  if (!f) throw std::runtime_error("cannot open " + kLarge);
  return json::parse(f);
}

// The output line of quantity `key` (empty when there is none).
std::string row(const std::string& output, const std::string& key) {
  const size_t at = output.find("\n" + key + " ");
  if (at == std::string::npos) return "";
  return output.substr(at + 1, output.find('\n', at + 1) - at - 1);
}

class VerifyReference : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_TRUE(std::filesystem::exists(kBin)) << kBin << " is not built"; }
  void TearDown() override {
    for (const std::string& p : written_) std::filesystem::remove(p);
  }
  // `in` written to a scratch file, for the command to read.
  std::string write(const json& in, const std::string& name) {
    const std::string path = ttvla::test::scratch_path(name);
    std::ofstream(path) << in.dump();
    written_.push_back(path);
    return path;
  }

 private:
  std::vector<std::string> written_;
};

TEST_F(VerifyReference, AgreesWithTheLargeReference) {
  const CommandResult r = verify(kLarge);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("AGREE: 41 quantities"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("MISMATCH"), std::string::npos) << r.output;
  EXPECT_NE(row(r.output, "cases[1].after_adamw.B2").find(" step "), std::string::npos) << r.output;
}

// One gradient element far below its tensor's largest moved by 3e-6 of that largest (the float32
// rounding the issue saw) agrees; moved by 1e-3 of it, it is a MISMATCH of that tensor alone.
TEST_F(VerifyReference, CatchesAGradientErrorButNotItsRounding) {
  json in = large();
  json& g = in["cases"][2]["expected"]["grad"]["B1"];
  double largest = 0.0;
  size_t small = 0;
  for (size_t i = 0; i < g.size(); ++i) {
    largest = std::max(largest, std::abs(g[i].get<double>()));
    if (std::abs(g[i].get<double>()) < std::abs(g[small].get<double>())) small = i;
  }
  const double original = g[small].get<double>();
  g[small] = original + 3e-6 * largest;
  CommandResult r = verify(write(in, "rounded.json"));
  EXPECT_EQ(r.status, 0) << r.output;

  g[small] = original + 1e-3 * largest;
  r = verify(write(in, "wrong_grad.json"));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(row(r.output, "cases[2].grad.B1").find("MISMATCH"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("MISMATCH: 1 of 41 quantities disagree"), std::string::npos) << r.output;
}

// An after-AdamW value moved by 10% of its step (1e-5 on a parameter of 0.16, which the
// elementwise and the first normwise rule both let through) is a MISMATCH.
TEST_F(VerifyReference, CatchesAnAfterAdamWErrorOfATenthOfTheStep) {
  json in = large();
  const double before = in["cases"][1]["inputs"]["A2"][7].get<double>();
  json& after = in["cases"][1]["expected"]["after_adamw"]["A2"][7];
  after = after.get<double>() + 0.1 * (after.get<double>() - before);
  const CommandResult r = verify(write(in, "wrong_step.json"));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(row(r.output, "cases[1].after_adamw.A2").find("MISMATCH"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("MISMATCH: 1 of 41 quantities disagree"), std::string::npos) << r.output;
}

}  // namespace
