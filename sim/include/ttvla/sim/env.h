// The cell as one environment: a task episode sampled from (task, seed), ODE physics, the
// OSMesa camera frame with the task's visual perturbations, and the success test of
// sim/README.md. This is the pure core the ttvla-sim service wraps; it knows nothing of policies or DDS.
//
// Lifecycle: construct once (loads meshes/textures, creates the GL context), then for each
// episode reset(task, seed) and step(action) until done(). Buffers are allocated at start-up.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "ttvla/common/rng.h"
#include "ttvla/sim/catalog.h"
#include "ttvla/sim/expert.h"
#include "ttvla/sim/physics.h"
#include "ttvla/sim/progress.h"
#include "ttvla/sim/renderer.h"
#include "ttvla/sim/task_suite.h"

namespace ttvla::sim {

// Wall time of the parts of the last reset() or step(), for benchmarks.
struct StepTiming {
  double physics_ms = 0;
  double render_ms = 0;   // GL draw + readback, both passes
  double overlay_ms = 0;  // the task's blend
};

struct EnvOptions {
  bool render = true;  // false: physics only (frames stay black), for fast expert trials
  CameraIntrinsics intrinsics;
  PhysicsParams physics;
  int settle_substeps = 100;  // after placing assets, before the first observation
  int horizon_steps = kDefaultHorizonSteps;
};

class Env {
 public:
  Env(const Catalog& catalog, const TaskSuite& suite, const EnvOptions& options = {});
  ~Env();
  Env(const Env&) = delete;
  Env& operator=(const Env&) = delete;

  // Starts an episode; throws (naming the task) for unknown task ids.
  void reset(const std::string& task_id, uint64_t seed);
  void reset(const EpisodeSetup& setup);
  // Applies one action (clamped by the physics; its xy translation turned by the task's
  // action_rotation_deg), runs 100 physics substeps, applies the task's mid-episode events and
  // renders the next observation.
  void step(const Action& action);

  int step_index() const { return step_index_; }  // actions applied so far
  bool done() const { return step_index_ >= options_.horizon_steps; }
  const EpisodeSetup& setup() const { return setup_; }
  const TaskSpec& task() const { return *task_; }
  const EnvOptions& options() const { return options_; }

  int width() const { return options_.intrinsics.width; }
  int height() const { return options_.intrinsics.height; }
  // Current observation frame, RGB8, top row first, after the task's overlays.
  const std::vector<uint8_t>& rgb() const { return rgb_; }
  // Segment ids of the current frame (SegmentId), before overlays.
  const std::vector<uint8_t>& segmentation() const { return segmentation_; }
  // The frame as rendered, before overlays, and this step's resized overlay crop (nullptr when
  // the task has none): what the blend mixed, for tests and debugging.
  const std::vector<uint8_t>& rendered_rgb() const { return rendered_rgb_; }
  const uint8_t* overlay_rgb() const;
  Proprio proprio() const { return physics_->proprio(); }
  const std::string& instruction() const { return setup_.instruction; }

  const StepTiming& last_timing() const { return timing_; }

  SuccessCheck check_success() const;
  // Staged progress of the task in [0, 1] (progress.h): privileged, the oracle's estimate.
  double staged_progress() const { return progress_(*physics_); }
  ExpertInput expert_input() const;
  const PhysicsWorld& physics() const { return *physics_; }
  const Catalog& catalog() const { return catalog_; }
  const Camera& camera() const { return camera_; }

  // The cell's third-person camera.
  static Camera default_camera(const CameraIntrinsics& intrinsics = {});

 private:
  void render_frame();
  void apply_overlay();

  const Catalog& catalog_;
  const TaskSuite& suite_;
  EnvOptions options_;
  Camera camera_;
  std::unique_ptr<PhysicsWorld> physics_;
  std::unique_ptr<Renderer> renderer_;

  // GPU handles, created at start-up, indexed like the catalog's vectors.
  std::vector<int> object_meshes_, object_textures_;
  std::vector<int> receptacle_meshes_, receptacle_textures_;
  std::vector<int> table_textures_;
  std::vector<int> link_meshes_;
  int table_mesh_ = -1;
  struct OverlaySource;
  std::vector<std::unique_ptr<OverlaySource>> overlay_sources_;

  // Episode state.
  const TaskSpec* task_ = nullptr;
  EpisodeSetup setup_;
  std::vector<int> object_catalog_index_, receptacle_catalog_index_;
  int table_catalog_index_ = 0;
  int overlay_index_ = -1;
  int step_index_ = 0;
  Rng overlay_rng_{0};
  StagedProgress progress_;

  StepTiming timing_;
  std::vector<Drawable> drawables_;
  std::vector<uint8_t> rendered_rgb_, rgb_, segmentation_;
};

}  // namespace ttvla::sim
