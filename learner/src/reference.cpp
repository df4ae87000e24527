// Solves `ttvla-ppo-reference/1` problems with the project's code and compares the answers with
// the file's expected values (see reference.h).
#include "ttvla/learner/reference.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "ttvla/learner/gae.h"
#include "ttvla/learner/ppo_update.h"
#include "ttvla/policy/lora_linear.h"
#include "ttvla/policy/optim.h"

namespace ttvla::learner {

namespace {

using nlohmann::json;
using policy::Matrix;
using policy::Vector;

[[noreturn]] void fail(const std::string& where, const std::string& what) {
  throw std::invalid_argument(where + ": " + what);
}

// Reads the members of one JSON object, naming `where` (e.g. "cases[1].inputs") in every error.
class Reader {
 public:
  Reader(const json& obj, std::string where) : obj_(obj), where_(std::move(where)) {
    if (!obj_.is_object()) fail(where_, "expected an object");
  }

  const json& member(const char* key) const {
    auto it = obj_.find(key);
    if (it == obj_.end()) fail(at(key), "missing");
    return *it;
  }
  Reader object(const char* key) const { return Reader(member(key), at(key)); }
  std::string at(const char* key) const { return where_ + "." + key; }

  double number(const char* key) const {
    const json& v = member(key);
    if (!v.is_number()) fail(at(key), "expected a number");
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(at(key), "not finite");
    return d;
  }
  double positive(const char* key) const {
    const double d = number(key);
    if (!(d > 0.0)) fail(at(key), "must be > 0, got " + std::to_string(d));
    return d;
  }
  int integer(const char* key, int min) const {
    const json& v = member(key);
    if (!v.is_number_integer()) fail(at(key), "expected an integer");
    const long long i = v.get<long long>();
    if (i < min || i > (1 << 24)) fail(at(key), "out of range: " + std::to_string(i));
    return static_cast<int>(i);
  }
  std::vector<double> numbers(const char* key, size_t n, const std::string& shape) const {
    const json& v = member(key);
    if (!v.is_array()) fail(at(key), "expected an array of " + shape + " = " + std::to_string(n) + " numbers");
    if (v.size() != n) {
      fail(at(key), "expected " + shape + " = " + std::to_string(n) + " numbers, got " + std::to_string(v.size()));
    }
    std::vector<double> out(n);
    for (size_t i = 0; i < n; ++i) {
      if (!v[i].is_number()) fail(at(key) + "[" + std::to_string(i) + "]", "expected a number");
      out[i] = v[i].get<double>();
      if (!std::isfinite(out[i])) fail(at(key) + "[" + std::to_string(i) + "]", "not finite");
    }
    return out;
  }
  // A row-major rows x cols matrix in float (the precision of the project's layers).
  Matrix matrix(const char* key, int rows, int cols, const std::string& shape) const {
    const std::vector<double> v = numbers(key, static_cast<size_t>(rows) * cols, shape);
    Matrix m(rows, cols);
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c) m(r, c) = static_cast<float>(v[static_cast<size_t>(r) * cols + c]);
    return m;
  }
  Vector vector(const char* key, int n, const std::string& shape) const {
    const std::vector<double> v = numbers(key, static_cast<size_t>(n), shape);
    Vector out(n);
    for (int i = 0; i < n; ++i) out[i] = static_cast<float>(v[i]);
    return out;
  }

 private:
  const json& obj_;
  std::string where_;
};

json to_json(const Matrix& m) {
  json a = json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r)
    for (Eigen::Index c = 0; c < m.cols(); ++c) a.push_back(static_cast<double>(m(r, c)));
  return a;
}

json to_json(const Eigen::VectorXd& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

Eigen::VectorXd to_eigen(const std::vector<double>& v) {
  return Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}

// The reference network, h = relu(fc1(x)), z = fc2(h), logp = sum_d log_softmax(z_d)[a_d], as a
// PpoModel: an observation handle is a row of x (and of the actions). Only the adapters train.
class ReferenceNet : public PpoModel {
 public:
  ReferenceNet(policy::LoraLinear l1, policy::LoraLinear l2, Matrix inputs, std::vector<int> action_bins, int dims,
               int bins)
      : fc1(std::move(l1)), fc2(std::move(l2)), x_(std::move(inputs)), actions_(std::move(action_bins)),
        dims_(dims), bins_(bins) {
    size_grad(fc1, g1_);
    size_grad(fc2, g2_);
  }

  Eigen::VectorXd log_prob(const std::vector<Transition>& batch) override {
    rows_.clear();
    for (const Transition& t : batch) {
      assert(t.observation < static_cast<ObservationHandle>(x_.rows()));
      rows_.push_back(static_cast<int>(t.observation));
    }
    const int n = static_cast<int>(rows_.size()), d_out = dims_ * bins_;
    xb_.resize(n, x_.cols());
    for (int i = 0; i < n; ++i) xb_.row(i) = x_.row(rows_[i]);
    fc1.forward(xb_, h_pre_, xa1_);
    h_ = h_pre_.cwiseMax(0.0f);
    fc2.forward(h_, z_, xa2_);
    // The log-softmax is taken in double from the float logits so that logp (~ -50) keeps its
    // digits for the ratio.
    Eigen::VectorXd logp = Eigen::VectorXd::Zero(n);
    softmax_.resize(n, d_out);
    for (int i = 0; i < n; ++i) {
      for (int d = 0; d < dims_; ++d) {
        const int off = d * bins_;
        double m = -std::numeric_limits<double>::infinity();
        for (int j = 0; j < bins_; ++j) m = std::max(m, static_cast<double>(z_(i, off + j)));
        double sum = 0.0;
        for (int j = 0; j < bins_; ++j) sum += std::exp(static_cast<double>(z_(i, off + j)) - m);
        const double lse = m + std::log(sum);
        for (int j = 0; j < bins_; ++j) softmax_(i, off + j) = std::exp(static_cast<double>(z_(i, off + j)) - lse);
        logp[i] += static_cast<double>(z_(i, off + action(i, d))) - lse;
      }
    }
    if (first_logp.size() == 0) first_logp = logp;
    return logp;
  }

  void backward(const Eigen::VectorXd& dloss_dlogp) override {
    const int n = static_cast<int>(rows_.size()), d_out = dims_ * bins_;
    assert(dloss_dlogp.size() == n);
    // d logp_i / d z_(i,d,j) = [j == a_(i,d)] - softmax_(i,d,j).
    Matrix dz(n, d_out);
    for (int i = 0; i < n; ++i) {
      for (int d = 0; d < dims_; ++d) {
        const int off = d * bins_, a = action(i, d);
        for (int j = 0; j < bins_; ++j) {
          dz(i, off + j) = static_cast<float>(dloss_dlogp[i] * ((j == a ? 1.0 : 0.0) - softmax_(i, off + j)));
        }
      }
    }
    g1_.set_zero();
    g2_.set_zero();
    Matrix dh;
    fc2.backward(h_, xa2_, dz, g2_, &dh, /*train_base=*/false);
    const Matrix dh_pre = dh.cwiseProduct((h_pre_.array() > 0.0f).cast<float>().matrix());  // relu'
    fc1.backward(xb_, xa1_, dh_pre, g1_, nullptr, /*train_base=*/false);
    unclipped = {g1_.dA, g1_.dB, g2_.dA, g2_.dB};
  }

  std::vector<policy::ParamRef> trainable() override {
    return {
        {"A1", fc1.A.data(), g1_.dA.data(), static_cast<size_t>(fc1.A.size())},
        {"B1", fc1.B.data(), g1_.dB.data(), static_cast<size_t>(fc1.B.size())},
        {"A2", fc2.A.data(), g2_.dA.data(), static_cast<size_t>(fc2.A.size())},
        {"B2", fc2.B.data(), g2_.dB.data(), static_cast<size_t>(fc2.B.size())},
    };
  }

  policy::LoraLinear fc1, fc2;
  Eigen::VectorXd first_logp;     // of the first log_prob() call (before the step)
  std::vector<Matrix> unclipped;  // d loss / d {A1, B1, A2, B2} of the last backward()

 private:
  static void size_grad(const policy::LoraLinear& l, policy::LoraLinearGrad& g) {
    g.dW = Matrix::Zero(l.W.rows(), l.W.cols());
    g.db = Vector::Zero(l.b.size());
    g.dA = Matrix::Zero(l.A.rows(), l.A.cols());
    g.dB = Matrix::Zero(l.B.rows(), l.B.cols());
  }
  int action(int i, int d) const { return actions_[static_cast<size_t>(rows_[i]) * dims_ + d]; }

  Matrix x_;
  std::vector<int> actions_;
  int dims_, bins_;
  std::vector<int> rows_;
  Matrix xb_, h_pre_, xa1_, h_, z_, xa2_;
  Eigen::MatrixXd softmax_;
  policy::LoraLinearGrad g1_, g2_;
};

json solve_case(const json& c, const std::string& where) {
  const Reader rc(c, where);
  const Reader shapes = rc.object("shapes");
  const int d_in = shapes.integer("d_in", 1), d_hidden = shapes.integer("d_hidden", 1);
  const int dims = shapes.integer("dims", 1), bins = shapes.integer("bins", 2);
  const int rank = shapes.integer("rank", 1), batch_size = shapes.integer("batch", 1);
  const int d_out = dims * bins;

  const Reader hyper = rc.object("hyper");
  const double alpha = hyper.positive("alpha");
  const double clip_eps = hyper.number("clip_eps");
  if (!(clip_eps > 0.0 && clip_eps < 1.0)) fail(hyper.at("clip_eps"), "must be in (0, 1)");
  const std::vector<double> betas = hyper.numbers("betas", 2, "2");
  policy::AdamWConfig adam;
  adam.lr = static_cast<float>(hyper.positive("lr"));
  adam.beta1 = static_cast<float>(betas[0]);
  adam.beta2 = static_cast<float>(betas[1]);
  adam.eps = static_cast<float>(hyper.positive("adam_eps"));
  adam.weight_decay = static_cast<float>(hyper.number("weight_decay"));
  const double max_grad_norm = hyper.positive("max_grad_norm");

  const Reader in = rc.object("inputs");
  const std::string h_in = "d_hidden x d_in", o_h = "(dims*bins) x d_hidden";
  policy::LoraLinear fc1("fc1", d_in, d_hidden), fc2("fc2", d_hidden, d_out);
  policy::LoraConfig lora;
  lora.rank = rank;
  lora.alpha = static_cast<float>(alpha);
  fc1.W = in.matrix("W1", d_hidden, d_in, h_in);
  fc1.b = in.vector("b1", d_hidden, "d_hidden");
  fc1.A = in.matrix("A1", rank, d_in, "rank x d_in");
  fc1.B = in.matrix("B1", d_hidden, rank, "d_hidden x rank");
  fc1.lora = lora;
  fc2.W = in.matrix("W2", d_out, d_hidden, o_h);
  fc2.b = in.vector("b2", d_out, "dims*bins");
  fc2.A = in.matrix("A2", rank, d_hidden, "rank x d_hidden");
  fc2.B = in.matrix("B2", d_out, rank, "(dims*bins) x rank");
  fc2.lora = lora;
  const Matrix x = in.matrix("x", batch_size, d_in, "batch x d_in");
  const std::vector<double> actions_raw = in.numbers("actions", static_cast<size_t>(batch_size) * dims, "batch x dims");
  std::vector<int> actions(actions_raw.size());
  for (size_t i = 0; i < actions_raw.size(); ++i) {
    const double a = actions_raw[i];
    if (a != std::floor(a) || a < 0 || a >= bins) {
      fail(in.at("actions") + "[" + std::to_string(i) + "]", "expected a bin in [0, bins), got " + std::to_string(a));
    }
    actions[i] = static_cast<int>(a);
  }
  const Eigen::VectorXd advantage = to_eigen(in.numbers("advantage", batch_size, "batch"));
  const Eigen::VectorXd logp_old = to_eigen(in.numbers("logp_old", batch_size, "batch"));

  // The update under test is the learner's own: one PpoUpdater step with advantage = reward.
  std::vector<Transition> batch(static_cast<size_t>(batch_size));
  for (int i = 0; i < batch_size; ++i) {
    batch[i].step = static_cast<uint32_t>(i);
    batch[i].observation = static_cast<ObservationHandle>(i);  // row i of x and of actions
    batch[i].logp_old = logp_old[i];
    batch[i].reward = advantage[i];
  }
  ReferenceNet net(std::move(fc1), std::move(fc2), x, std::move(actions), dims, bins);
  PpoUpdateConfig config;
  config.clip_eps = clip_eps;
  config.epochs = 1;
  config.max_grad_norm = static_cast<float>(max_grad_norm);
  config.adam = adam;
  config.advantage = AdvantageMode::progress;
  PpoUpdater updater(net, config);
  const PpoUpdateStats stats = updater.update(batch);
  if (!stats.applied) fail(where, "the update was not applied: " + stats.skipped);

  json out;
  out["logp"] = to_json(net.first_logp);
  out["ratio"] = to_json(Eigen::VectorXd((net.first_logp - logp_old).array().exp()));
  out["clipped_fraction"] = stats.clipped_fraction;
  out["loss"] = stats.loss;
  out["grad"] = {{"A1", to_json(net.unclipped[0])},
                 {"B1", to_json(net.unclipped[1])},
                 {"A2", to_json(net.unclipped[2])},
                 {"B2", to_json(net.unclipped[3])}};
  out["grad_norm_before_clip"] = stats.grad_norm;
  out["after_adamw"] = {
      {"A1", to_json(net.fc1.A)}, {"B1", to_json(net.fc1.B)}, {"A2", to_json(net.fc2.A)}, {"B2", to_json(net.fc2.B)}};
  return out;
}

json solve_gae(const json& g, const std::string& where) {
  const Reader rg(g, where);
  const int T = rg.integer("T", 0);
  GaeConfig config;
  config.gamma = rg.number("gamma");
  config.lambda = rg.number("lambda");
  config.horizon = rg.integer("horizon", 0);
  if (!(config.gamma >= 0.0 && config.gamma <= 1.0)) fail(rg.at("gamma"), "must be in [0, 1]");
  if (!(config.lambda >= 0.0 && config.lambda <= 1.0)) fail(rg.at("lambda"), "must be in [0, 1]");
  const Eigen::VectorXd rewards = to_eigen(rg.numbers("rewards", T, "T"));
  const Eigen::VectorXd values = to_eigen(rg.numbers("values", T + 1, "T + 1"));
  return json{{"expected_advantage", to_json(gae_advantages(rewards, values, config))}};
}

const json& list(const json& in, const char* key) {
  auto it = in.find(key);
  if (it == in.end()) fail(key, "missing");
  if (!it->is_array()) fail(key, "expected an array");
  return *it;
}

// The numbers of `v` when it is an array of `n` numbers (or n == 1 and a number); else empty.
std::vector<double> numbers_of(const json* v, size_t n) {
  std::vector<double> out;
  if (!v) return out;
  if (v->is_number() && n == 1) return {v->get<double>()};
  if (!v->is_array() || v->size() != n) return out;
  for (const json& x : *v) {
    if (!x.is_number()) return {};
    out.push_back(x.get<double>());
  }
  return out;
}

const json* find(const json* obj, const char* key) {
  if (!obj || !obj->is_object()) return nullptr;
  auto it = obj->find(key);
  return it == obj->end() ? nullptr : &*it;
}

// An after-AdamW tensor is compared by the step it takes: its input, which it is mostly made
// of, says nothing about the update.
struct StepRule {
  std::vector<double> before;  // the parameter before the step (the case's input)
  std::vector<double> slack;   // how far the answer's gradient error can move its step
};

// One answered quantity against its expected value (a number or an array of numbers).
void compare_leaf(const std::string& key, const json& expected, const json* answer, double rel_tol, double abs_tol,
                  std::vector<ReferenceAgreement>& out, const StepRule* step = nullptr) {
  ReferenceAgreement a;
  a.key = key;
  std::vector<const json*> e, v;
  bool shaped = answer != nullptr;
  if (expected.is_array()) {
    shaped = shaped && answer->is_array() && answer->size() == expected.size();
    for (size_t i = 0; i < expected.size(); ++i) {
      e.push_back(&expected[i]);
      v.push_back(shaped ? &(*answer)[i] : nullptr);
    }
  } else {
    e.push_back(&expected);
    v.push_back(answer);
  }
  a.count = e.size();
  if (step && (step->before.size() != e.size() || step->slack.size() != e.size())) step = nullptr;
  // Normwise: each element's error against the quantity's largest magnitude (of the step, for
  // an after-AdamW tensor), so the float32 rounding of an element far below its tensor's largest
  // (a few 1e-6 where the tensor is ~1) agrees, while an error of a fraction of the tensor's
  // scale does not.
  double scale = 0.0;
  for (size_t i = 0; i < e.size(); ++i) {
    if (!e[i]->is_number()) continue;
    const double x = e[i]->get<double>();
    scale = std::max(scale, std::abs(step ? x - step->before[i] : x));
  }
  a.scale = scale;
  a.step = step != nullptr;
  for (size_t i = 0; i < e.size(); ++i) {
    if (!e[i]->is_number()) {  // a non-numeric expected value must match exactly
      if (!v[i] || *v[i] != *e[i]) ++a.failures;
      continue;
    }
    if (!v[i] || !v[i]->is_number()) {
      ++a.failures;
      a.max_abs_error = a.max_tolerance_used = std::numeric_limits<double>::infinity();
      continue;
    }
    const double ev = e[i]->get<double>(), av = v[i]->get<double>();
    double err = std::isnan(av) ? std::numeric_limits<double>::infinity() : std::abs(av - ev);
    a.max_abs_error = std::max(a.max_abs_error, err);
    double tolerance = std::max(rel_tol * scale, abs_tol);
    if (step) {
      // The learner's parameters are float32: rounding the input, the decay factor, the decay and
      // the update cost up to half an ulp of the value each; 4 ulps are allowed. What the
      // gradient's error explains is not the step's error.
      const float f = std::abs(static_cast<float>(ev));
      const double ulp = static_cast<double>(std::nextafter(f, std::numeric_limits<float>::infinity()) - f);
      tolerance = rel_tol * scale + 4.0 * ulp;
      err = std::max(0.0, err - step->slack[i]);
    }
    if (!(err <= tolerance)) ++a.failures;
    a.max_tolerance_used = std::max(a.max_tolerance_used, err == 0.0 ? 0.0 : err / tolerance);
    if (scale > 0.0 && (step || scale >= abs_tol)) a.max_rel_error = std::max(a.max_rel_error, err / scale);
  }
  out.push_back(std::move(a));
}

void compare_tree(const std::string& key, const json& expected, const json* answer, double rel_tol, double abs_tol,
                  std::vector<ReferenceAgreement>& out) {
  if (expected.is_object()) {
    for (auto it = expected.begin(); it != expected.end(); ++it) {
      compare_tree(key + "." + it.key(), it.value(), find(answer, it.key().c_str()), rel_tol, abs_tol, out);
    }
    return;
  }
  compare_leaf(key, expected, answer, rel_tol, abs_tol, out);
}

// AdamW's first step moves an element by lr g / (|g| + eps) (m_hat = g, sqrt(v_hat) = |g|), g
// the clipped gradient; where |g| is near eps, a gradient that agrees normwise can still move
// it by up to 2 lr, so each element may be off by what the answer's gradient moves it by.
std::vector<double> gradient_slack(const json& c, const json& expected, const json* answer, const char* tensor,
                                   size_t n) {
  std::vector<double> slack(n, 0.0);
  const json* hyper = find(&c, "hyper");
  const std::vector<double> lr = numbers_of(find(hyper, "lr"), 1), eps = numbers_of(find(hyper, "adam_eps"), 1),
                            max_norm = numbers_of(find(hyper, "max_grad_norm"), 1);
  if (lr.empty() || eps.empty() || max_norm.empty()) return slack;
  // torch's clip_grad_norm_: every gradient times min(1, max_norm / (norm + 1e-6)).
  auto clipped = [&](const json* side) {
    std::vector<double> g = numbers_of(find(find(side, "grad"), tensor), n);
    const std::vector<double> norm = numbers_of(find(side, "grad_norm_before_clip"), 1);
    if (g.empty() || norm.empty()) return std::vector<double>{};
    const double coef = std::min(1.0, max_norm[0] / (norm[0] + 1e-6));
    for (double& x : g) x *= coef;
    return g;
  };
  const std::vector<double> ge = clipped(&expected), ga = clipped(answer);
  if (ge.empty() || ga.empty()) return slack;
  auto f = [&](double g) { return g / (std::abs(g) + eps[0]); };
  for (size_t i = 0; i < n; ++i) slack[i] = lr[0] * std::abs(f(ga[i]) - f(ge[i]));
  return slack;
}

// One case's expected values; after_adamw by its step (StepRule).
void compare_case(const std::string& where, const json& c, const json* answer, double rel_tol, double abs_tol,
                  std::vector<ReferenceAgreement>& out) {
  const json& expected = c.at("expected");
  if (!expected.is_object()) {
    compare_leaf(where, expected, answer, rel_tol, abs_tol, out);
    return;
  }
  for (auto it = expected.begin(); it != expected.end(); ++it) {
    const std::string key = where + "." + it.key();
    const json* sub = find(answer, it.key().c_str());
    if (it.key() != "after_adamw" || !it.value().is_object()) {
      compare_tree(key, it.value(), sub, rel_tol, abs_tol, out);
      continue;
    }
    for (auto t = it.value().begin(); t != it.value().end(); ++t) {
      const size_t n = t.value().is_array() ? t.value().size() : 1;
      StepRule rule{numbers_of(find(find(&c, "inputs"), t.key().c_str()), n),
                    gradient_slack(c, expected, answer, t.key().c_str(), n)};
      compare_leaf(key + "." + t.key(), t.value(), find(sub, t.key().c_str()), rel_tol, abs_tol, out,
                   rule.before.empty() ? nullptr : &rule);
    }
  }
}

const json* answer_at(const json& answers, const char* list_key, size_t i) {
  auto it = answers.find(list_key);
  if (it == answers.end() || !it->is_array() || i >= it->size()) return nullptr;
  return &(*it)[i];
}

}  // namespace

json solve_reference(const json& in) {
  if (!in.is_object()) fail("reference", "expected a JSON object");
  auto format = in.find("format");
  if (format == in.end() || !format->is_string() || format->get<std::string>() != "ttvla-ppo-reference/1") {
    fail("format", "expected \"ttvla-ppo-reference/1\"");
  }
  json out;
  out["format"] = "ttvla-ppo-reference-answers/1";
  out["cases"] = json::array();
  const json& cases = list(in, "cases");
  for (size_t i = 0; i < cases.size(); ++i) out["cases"].push_back(solve_case(cases[i], "cases[" + std::to_string(i) + "]"));
  out["gae"] = json::array();
  if (in.contains("gae")) {
    const json& gae = list(in, "gae");
    for (size_t i = 0; i < gae.size(); ++i) out["gae"].push_back(solve_gae(gae[i], "gae[" + std::to_string(i) + "]"));
  }
  return out;
}

std::vector<ReferenceAgreement> compare_reference(const json& in, const json& answers, double rel_tol,
                                                  double abs_tol) {
  std::vector<ReferenceAgreement> out;
  const json& cases = list(in, "cases");
  for (size_t i = 0; i < cases.size(); ++i) {
    const std::string where = "cases[" + std::to_string(i) + "]";
    if (!cases[i].is_object() || !cases[i].contains("expected")) continue;  // nothing pinned
    compare_case(where, cases[i], answer_at(answers, "cases", i), rel_tol, abs_tol, out);
  }
  if (in.contains("gae")) {
    const json& gae = list(in, "gae");
    for (size_t i = 0; i < gae.size(); ++i) {
      const std::string where = "gae[" + std::to_string(i) + "]";
      if (!gae[i].is_object() || !gae[i].contains("expected_advantage")) continue;
      const json* answer = answer_at(answers, "gae", i);
      const json* sub = nullptr;
      if (answer && answer->is_object() && answer->contains("expected_advantage")) sub = &answer->at("expected_advantage");
      compare_leaf(where + ".expected_advantage", gae[i].at("expected_advantage"), sub, rel_tol, abs_tol, out);
    }
  }
  return out;
}

}  // namespace ttvla::learner
