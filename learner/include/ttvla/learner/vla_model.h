// CompactVla as a PpoModel for test-time learning. While the adapter lives above the vision
// trunk (CompactVla::features_frozen()), an observation's fusion inputs do not change during
// learning, so the learner runs the trunk once per observation (add_observation: O(1) per frame)
// and every update recomputes log-probabilities and gradients from fc1 up on the stored rows.
#pragma once

#include <cstdint>
#include <vector>

#include "ttvla/learner/ppo_update.h"
#include "ttvla/learner/transition_buffer.h"
#include "ttvla/policy/model.h"

namespace ttvla::learner {

class VlaPpoModel : public PpoModel {
 public:
  // `model` must carry its adapter already, above the trunk (else std::invalid_argument); it must
  // outlive this object, and re-attaching the adapter invalidates trainable(). `capacity`
  // observations are kept (a ring; the TransitionBuffer's capacity is a sensible value).
  VlaPpoModel(policy::CompactVla& model, size_t capacity);

  // Runs the trunk on `input` (validated: std::invalid_argument with the reason) and keeps its
  // fusion row; the handle goes into ObservationPart::handle.
  ObservationHandle add_observation(const policy::VlaInput& input);
  // Forgets every stored observation (per-episode reset); handles keep increasing.
  void clear();
  // True while the handle's row is still stored.
  bool holds(ObservationHandle handle) const { return handle >= first_valid_ && handle < next_handle_; }

  // Throws std::invalid_argument for a handle no longer (or never) stored, or tokens that are not
  // 7 bins each.
  Eigen::VectorXd log_prob(const std::vector<Transition>& batch) override;
  void backward(const Eigen::VectorXd& dloss_dlogp) override;
  // Per-group log-softmax (batch x 7*256) of the last log_prob() call: the policy's action
  // distribution at those observations (TTRL samples its candidate actions from it).
  const policy::Matrix& last_log_probs() const { return ws_.log_probs; }
  // The stored fusion row of a held observation (holds(handle) must be true).
  auto feature_row(ObservationHandle handle) const { return features_.row(static_cast<Eigen::Index>(handle % capacity_)); }
  // Per-group log-probabilities of the batch's observations under another model with the same
  // fusion layout (the base weights without an adapter: the reference of the KL diagnostics).
  void log_probs_under(const policy::CompactVla& other, const std::vector<Transition>& batch, policy::VlaWorkspace& ws,
                       policy::Matrix& out);
  std::vector<policy::ParamRef> trainable() override;

 private:
  void gather(const std::vector<Transition>& batch);  // batch_features_ and tokens_ of the batch

  policy::CompactVla& model_;
  size_t capacity_;
  policy::Matrix features_;  // capacity x fusion_features, row = handle % capacity
  ObservationHandle next_handle_ = 0, first_valid_ = 0;
  policy::VlaWorkspace trunk_ws_, ws_;
  policy::Matrix batch_features_;
  policy::TokenMatrix tokens_;
  policy::Vector logp_, weight_;
  policy::CompactVlaGrad grad_;
};

}  // namespace ttvla::learner
