// The math of test-time learning pinned to PyTorch: every problem of
// tests/data/ppo_lora_reference.json (two LoRA layers, value-free PPO, gradient clipping, AdamW,
// GAE; made with torch autograd in float64) solved by the project's code and compared key by key
// within 1e-4 relative (1e-6 absolute for tiny values).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>
#include <regex>
#include <stdexcept>
#include <string>

#include "ttvla/learner/reference.h"

using nlohmann::json;
using ttvla::learner::compare_reference;
using ttvla::learner::ReferenceAgreement;
using ttvla::learner::solve_reference;

namespace {

const json& reference() {
  static const json in = [] {
    const std::string path = TTVLA_SOURCE_DIR "/tests/data/ppo_lora_reference.json";
    std::ifstream f(path);
    if (!f) throw std::runtime_error("cannot open " + path);
    return json::parse(f);
  }();
  return in;
}

const json& answers() {
  static const json out = solve_reference(reference());
  return out;
}

// The error message of solve_reference on `in`, or a test failure.
std::string error_of(const json& in) {
  try {
    solve_reference(in);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  ADD_FAILURE() << "no error";
  return "";
}

}  // namespace

TEST(Reference, EveryCaseAgreesWithPyTorch) {
  const auto agreements = compare_reference(reference(), answers());
  // 3 cases x (logp, ratio, clipped_fraction, loss, 4 grads, grad norm, 4 parameters) + 2 GAE.
  ASSERT_EQ(agreements.size(), 3u * 13u + 2u);
  // Worst agreement per quantity over the cases, printed for the record.
  std::map<std::string, ReferenceAgreement> worst;
  for (const auto& a : agreements) {
    EXPECT_TRUE(a.ok()) << a.key << ": " << a.failures << " of " << a.count << " numbers off, max abs error "
                        << a.max_abs_error << ", max rel error " << a.max_rel_error << ", tolerance used "
                        << a.max_tolerance_used;
    const std::string quantity = std::regex_replace(a.key, std::regex(R"(^\w+\[\d+\]\.)"), "");
    auto& w = worst[quantity];
    w.key = quantity;
    w.count += a.count;
    w.failures += a.failures;
    w.max_abs_error = std::max(w.max_abs_error, a.max_abs_error);
    w.max_rel_error = std::max(w.max_rel_error, a.max_rel_error);
    w.max_tolerance_used = std::max(w.max_tolerance_used, a.max_tolerance_used);
  }
  std::printf("%-22s %7s %12s %12s %9s\n", "quantity", "numbers", "max abs err", "max rel err", "tol used");
  for (const auto& [quantity, w] : worst) {
    std::printf("%-22s %7zu %12.3g %12.3g %9.3f\n", quantity.c_str(), w.count, w.max_abs_error, w.max_rel_error,
                w.max_tolerance_used);
  }
}

TEST(Reference, TheClippedCasesExerciseTheClip) {
  // The file's modes: ratio_one has ratio 1 and no clipping; the clipped cases do clip, and the
  // third one's max_grad_norm is below the gradient norm.
  const json& cases = reference()["cases"];
  for (size_t i = 0; i < cases.size(); ++i) {
    const json& got = answers()["cases"][i];
    if (cases[i]["mode"] == "ratio_one") {
      EXPECT_EQ(got["clipped_fraction"].get<double>(), 0.0);
    } else {
      EXPECT_GT(got["clipped_fraction"].get<double>(), 0.0) << "case " << i;
    }
  }
  EXPECT_GT(answers()["cases"][2]["grad_norm_before_clip"].get<double>(),
            cases[2]["hyper"]["max_grad_norm"].get<double>());
}

TEST(Reference, ADisagreementIsReportedUnderItsKey) {
  json wrong = answers();
  for (auto& v : wrong["cases"][1]["grad"]["B1"]) v = v.get<double>() * 1.001;
  wrong["gae"][0].erase("expected_advantage");
  int failed = 0;
  for (const auto& a : compare_reference(reference(), wrong)) {
    if (a.ok()) continue;
    ++failed;
    EXPECT_TRUE(a.key == "cases[1].grad.B1" || a.key == "gae[0].expected_advantage") << a.key;
  }
  EXPECT_EQ(failed, 2);
}

TEST(Reference, MalformedInputNamesTheCaseAndKey) {
  json in = reference();
  in["cases"][1]["inputs"]["W1"].erase(static_cast<size_t>(0));
  EXPECT_NE(error_of(in).find("cases[1].inputs.W1"), std::string::npos) << error_of(in);

  in = reference();
  in["cases"][0]["hyper"].erase("lr");
  EXPECT_NE(error_of(in).find("cases[0].hyper.lr"), std::string::npos) << error_of(in);

  in = reference();
  in["cases"][2]["inputs"]["actions"][3] = 256;  // bins = 256
  EXPECT_NE(error_of(in).find("cases[2].inputs.actions[3]"), std::string::npos) << error_of(in);

  in = reference();
  in["gae"][1]["values"].erase(static_cast<size_t>(0));
  EXPECT_NE(error_of(in).find("gae[1].values"), std::string::npos) << error_of(in);

  in = reference();
  in["format"] = "something-else/2";
  EXPECT_NE(error_of(in).find("format"), std::string::npos) << error_of(in);
}

// float32 rounding on an element far below its tensor's largest (the 1-3e-6 gradient elements
// of a d_in 20, hidden 24, rank 8, batch 8 problem next to elements ~1) agrees; an error on the
// tensor's scale does not.
TEST(Reference, AgreementIsNormwiseSoRoundingOfSmallElementsPasses) {
  json in = reference();
  json expected = json::array();
  for (int i = 0; i < 480; ++i) expected.push_back(i == 0 ? 1.0 : 1e-5 * (i % 7));
  in["cases"][0]["expected"] = {{"grad", {{"A1", expected}}}};
  json answer = answers();
  json rounded = expected;
  rounded[3] = rounded[3].get<double>() + 3e-6;  // 10% of the element, 3e-6 of the tensor
  answer["cases"][0]["grad"]["A1"] = rounded;
  auto agreement = [&] {
    for (const auto& a : compare_reference(in, answer))
      if (a.key == "cases[0].grad.A1") return a;
    return ReferenceAgreement{};
  };
  EXPECT_TRUE(agreement().ok()) << agreement().max_tolerance_used;
  EXPECT_NEAR(agreement().max_rel_error, 3e-6, 1e-9);
  rounded[3] = rounded[3].get<double>() + 1e-3;  // 1e-3 of the tensor: an error, not rounding
  answer["cases"][0]["grad"]["A1"] = rounded;
  EXPECT_FALSE(agreement().ok());
}

