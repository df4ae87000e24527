// Staged task progress from privileged simulator state, in [0, 1]: what the oracle progress
// estimator publishes and the label the learned estimator is trained on. Stages (object 0 into
// receptacle 0):
//   reach    not grasped:  0.3 * approach + 0.5 * carry      approach = 1 - |ee - object| / d0
//   grasped:               0.3 + 0.1 * lift + 0.5 * carry    carry = 1 - xy(object, receptacle) / c0
//   placed   (the success test):  1                          lift = object rise / 4 cm
// with d0, c0 the distances at the episode start; every fraction is clamped to [0, 1].
#pragma once

#include "ttvla/sim/physics.h"

namespace ttvla::sim {

class StagedProgress {
 public:
  // Takes the episode's reference distances from the world's current state.
  void reset(const PhysicsWorld& world);
  double operator()(const PhysicsWorld& world) const;

  static constexpr double kLiftFullM = 0.04;

 private:
  double reach0_m_ = 1.0, carry0_m_ = 1.0, object_z0_m_ = 0.0;
};

}  // namespace ttvla::sim
