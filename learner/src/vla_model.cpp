// CompactVla as a PpoModel over stored fusion inputs (see vla_model.h).
#include "ttvla/learner/vla_model.h"

#include <stdexcept>
#include <string>

namespace ttvla::learner {

VlaPpoModel::VlaPpoModel(policy::CompactVla& model, size_t capacity) : model_(model), capacity_(capacity) {
  if (!model_.has_lora()) throw std::invalid_argument("VlaPpoModel: the model has no adapter to train");
  if (!model_.features_frozen()) {
    throw std::invalid_argument("VlaPpoModel: an adapter below fc1 changes the fusion inputs; only fc1 and up");
  }
  if (capacity_ == 0) throw std::invalid_argument("VlaPpoModel: capacity must be > 0");
  features_.resize(static_cast<Eigen::Index>(capacity_), model_.fusion_features());
  model_.init_grad(grad_);
}

ObservationHandle VlaPpoModel::add_observation(const policy::VlaInput& input) {
  const std::string why = model_.check_input(input);
  if (!why.empty()) throw std::invalid_argument("VlaPpoModel: observation rejected: " + why);
  model_.forward({input}, trunk_ws_);
  const ObservationHandle handle = next_handle_++;
  features_.row(static_cast<Eigen::Index>(handle % capacity_)) = trunk_ws_.fused.row(0);
  if (next_handle_ - first_valid_ > capacity_) first_valid_ = next_handle_ - capacity_;
  return handle;
}

void VlaPpoModel::clear() { first_valid_ = next_handle_; }

void VlaPpoModel::gather(const std::vector<Transition>& batch) {
  const Eigen::Index n = static_cast<Eigen::Index>(batch.size());
  batch_features_.resize(n, features_.cols());
  tokens_.resize(n, policy::ActionTokenizer::kDims);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Transition& t = batch[static_cast<size_t>(i)];
    if (!holds(t.observation)) {
      throw std::invalid_argument("VlaPpoModel: observation " + std::to_string(t.observation) +
                                  " is no longer stored (step " + std::to_string(t.step) + ")");
    }
    if (t.tokens.size() != static_cast<size_t>(policy::ActionTokenizer::kDims)) {
      throw std::invalid_argument("VlaPpoModel: step " + std::to_string(t.step) + " has " +
                                  std::to_string(t.tokens.size()) + " action tokens");
    }
    batch_features_.row(i) = features_.row(static_cast<Eigen::Index>(t.observation % capacity_));
    for (int d = 0; d < policy::ActionTokenizer::kDims; ++d) tokens_(i, d) = t.tokens[static_cast<size_t>(d)];
  }
}

Eigen::VectorXd VlaPpoModel::log_prob(const std::vector<Transition>& batch) {
  gather(batch);
  model_.forward_features(batch_features_, ws_);
  model_.log_prob(ws_, tokens_, logp_);
  return logp_.cast<double>();
}

void VlaPpoModel::log_probs_under(const policy::CompactVla& other, const std::vector<Transition>& batch,
                                  policy::VlaWorkspace& ws, policy::Matrix& out) {
  gather(batch);
  other.forward_features(batch_features_, ws);
  out = ws.log_probs;
}

void VlaPpoModel::backward(const Eigen::VectorXd& dloss_dlogp) {
  // d loss / d theta = sum_i (d loss / d logp_i) d logp_i / d theta: the weighted log-likelihood
  // gradient with the PPO coefficients as weights.
  weight_ = dloss_dlogp.cast<float>();
  grad_.set_zero();
  model_.backward_log_prob(tokens_, weight_, ws_, grad_, /*train_base=*/false);
}

std::vector<policy::ParamRef> VlaPpoModel::trainable() { return model_.lora_params(grad_); }

}  // namespace ttvla::learner
