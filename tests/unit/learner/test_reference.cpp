// The math of test-time learning pinned to PyTorch: every problem of
// tests/data/ppo_lora_reference.json and of the larger ppo_lora_reference_large.json (two LoRA
// layers, value-free PPO, gradient clipping, AdamW, GAE; made with torch autograd in float64 by
// scripts/make-ppo-reference.py) solved by the project's code and compared key by key, normwise
// (reference.h); and controls that the rule tells float32 rounding from errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <stdexcept>
#include <string>

#include "ttvla/learner/reference.h"

using nlohmann::json;
using ttvla::learner::compare_reference;
using ttvla::learner::ReferenceAgreement;
using ttvla::learner::solve_reference;

namespace {

json load(const std::string& name) {
  const std::string path = TTVLA_SOURCE_DIR "/tests/data/" + name;
  std::ifstream f(path);
  if (!f) throw std::runtime_error("cannot open " + path);
  return json::parse(f);
}

const json& reference() {
  static const json in = load("ppo_lora_reference.json");
  return in;
}

const json& answers() {
  static const json out = solve_reference(reference());
  return out;
}

// d_in 20, hidden 24, rank 8, batch 8, advantages ~0.5 (gradients ~1): where the elementwise
// rule called float32 rounding a mismatch.
const json& large() {
  static const json in = load("ppo_lora_reference_large.json");
  return in;
}

const json& large_answers() {
  static const json out = solve_reference(large());
  return out;
}

// The keys that disagree.
std::set<std::string> mismatches(const json& in, const json& answer) {
  std::set<std::string> keys;
  for (const auto& a : compare_reference(in, answer))
    if (!a.ok()) keys.insert(a.key);
  return keys;
}

double largest(const json& v) {
  double m = 0.0;
  for (const json& x : v) m = std::max(m, std::abs(x.get<double>()));
  return m;
}

// Index of the element of `v` (an array of numbers) closest in magnitude to `fraction` of its
// largest: a small element, next to which float32 rounding is large.
size_t element_near(const json& v, double fraction) {
  const double target = fraction * largest(v);
  size_t best = 0;
  for (size_t i = 0; i < v.size(); ++i)
    if (std::abs(std::abs(v[i].get<double>()) - target) < std::abs(std::abs(v[best].get<double>()) - target)) best = i;
  return best;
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

// Worst agreement per quantity over a file's cases, printed for the record (the margins).
void print_margins(const std::vector<ReferenceAgreement>& agreements) {
  std::map<std::string, ReferenceAgreement> worst;
  for (const auto& a : agreements) {
    const std::string quantity = std::regex_replace(a.key, std::regex(R"(^\w+\[\d+\]\.)"), "");
    auto& w = worst[quantity];
    w.key = quantity;
    w.count += a.count;
    w.max_abs_error = std::max(w.max_abs_error, a.max_abs_error);
    w.max_rel_error = std::max(w.max_rel_error, a.max_rel_error);
    w.max_tolerance_used = std::max(w.max_tolerance_used, a.max_tolerance_used);
  }
  std::printf("%-22s %7s %12s %12s %9s\n", "quantity", "numbers", "max abs err", "normwise err", "tol used");
  for (const auto& [quantity, w] : worst) {
    std::printf("%-22s %7zu %12.3g %12.3g %9.3f\n", quantity.c_str(), w.count, w.max_abs_error, w.max_rel_error,
                w.max_tolerance_used);
  }
}

}  // namespace

TEST(Reference, EveryCaseAgreesWithPyTorch) {
  const auto agreements = compare_reference(reference(), answers());
  // 3 cases x (logp, ratio, clipped_fraction, loss, 4 grads, grad norm, 4 parameters) + 2 GAE.
  ASSERT_EQ(agreements.size(), 3u * 13u + 2u);
  for (const auto& a : agreements) {
    EXPECT_TRUE(a.ok()) << a.key << ": " << a.failures << " of " << a.count << " numbers off, max abs error "
                        << a.max_abs_error << ", normwise error " << a.max_rel_error << ", tolerance used "
                        << a.max_tolerance_used;
  }
  print_margins(agreements);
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

TEST(ReferenceLarge, EveryCaseAgreesWithPyTorch) {
  const auto agreements = compare_reference(large(), large_answers());
  ASSERT_EQ(agreements.size(), 3u * 13u + 2u);
  for (const auto& a : agreements) {
    EXPECT_TRUE(a.ok()) << a.key << ": " << a.failures << " of " << a.count << " numbers off, normwise error "
                        << a.max_rel_error << ", tolerance used " << a.max_tolerance_used;
    EXPECT_EQ(a.step, a.key.find(".after_adamw.") != std::string::npos) << a.key;
  }
  print_margins(agreements);
}

// The file is the issue's problem: some gradient elements are further from float64 than the
// elementwise rule allowed (1e-4 of the element or 1e-6), though they agree normwise above.
TEST(ReferenceLarge, HoldsRoundingTheElementwiseRuleRejected) {
  size_t rejected = 0;
  for (size_t c = 0; c < 3; ++c) {
    for (const char* t : {"A1", "B1", "A2", "B2"}) {
      const json& e = large()["cases"][c]["expected"]["grad"][t];
      const json& a = large_answers()["cases"][c]["grad"][t];
      for (size_t i = 0; i < e.size(); ++i) {
        const double ev = e[i].get<double>();
        if (std::abs(a[i].get<double>() - ev) > std::max(1e-4 * std::abs(ev), 1e-6)) ++rejected;
      }
    }
  }
  EXPECT_GT(rejected, 0u);
}

// The issue's elements: gradient elements far below their tensor's largest differ from float64
// by 1-3e-6 of it. One such difference, put in a copy of the expected values, still agrees; an
// error of 1e-3 of the tensor's largest magnitude on the same element does not, and is the only
// disagreement.
TEST(ReferenceLarge, RoundingOfASmallGradientElementAgreesAnErrorDoesNot) {
  for (const char* tensor : {"A1", "B2"}) {
    json in = large();
    json& g = in["cases"][1]["expected"]["grad"][tensor];
    const size_t i = element_near(g, 1e-3);
    const double scale = largest(g), original = g[i].get<double>();
    g[i] = original + 3e-6 * scale;
    EXPECT_TRUE(mismatches(in, large_answers()).empty()) << tensor << "[" << i << "]";
    g[i] = original + 1e-3 * scale;
    EXPECT_EQ(mismatches(in, large_answers()), std::set<std::string>{std::string("cases[1].grad.") + tensor});
  }
}

// After-AdamW values are judged by their step (~1e-4 per element on parameters ~1): a value off
// by 10% of the step disagrees, one off by a float32 ulp of the parameter agrees.
TEST(ReferenceLarge, AnAfterAdamWValueOffByATenthOfItsStepDisagrees) {
  json in = large();
  const json& before = in["cases"][0]["inputs"]["B2"];
  json& after = in["cases"][0]["expected"]["after_adamw"]["B2"];
  const size_t i = 1234;
  const double original = after[i].get<double>(), step = original - before[i].get<double>();
  ASSERT_GT(std::abs(step), 5e-5);
  const float f = static_cast<float>(std::abs(original));
  after[i] = original + (std::nextafter(f, 2.0f * f + 1.0f) - f);
  EXPECT_TRUE(mismatches(in, large_answers()).empty());
  after[i] = original + 0.1 * step;
  EXPECT_EQ(mismatches(in, large_answers()), std::set<std::string>{"cases[0].after_adamw.B2"});
}

// A learner whose AdamW step is wrong, by running it with a wrong hyperparameter: no step (lr
// 1e-30), half the step, no weight decay. Against the parameters' largest magnitude (the first
// normwise rule) a missing step agreed for B2 and half a step everywhere; by the step, every
// after-AdamW tensor of every case disagrees, and nothing else does.
TEST(ReferenceLarge, AWrongAdamWStepDisagreesOnEveryTensor) {
  std::set<std::string> every_tensor;
  for (int c = 0; c < 3; ++c)
    for (const char* t : {"A1", "B1", "A2", "B2"})
      every_tensor.insert("cases[" + std::to_string(c) + "].after_adamw." + t);
  const std::vector<std::pair<const char*, double>> wrong = {{"lr", 1e-30}, {"lr", 0.5e-4}, {"weight_decay", 0.0}};
  for (const auto& [hyper, value] : wrong) {
    json learner_in = large();
    for (auto& c : learner_in["cases"]) c["hyper"][hyper] = value;
    EXPECT_EQ(mismatches(large(), solve_reference(learner_in)), every_tensor) << hyper << " = " << value;
  }
}
