// The cell environment: episode set-up from the task suite, physics stepping, rendering with the
// task's overlays, and the success test.
#include "ttvla/sim/env.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

namespace ttvla::sim {
namespace {

double ms_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

// Table slab drawn under the work area (the physics table is the plane z = 0).
const Eigen::Vector3d kTableSize_m(1.1, 1.0, 0.04);
// A crop of the overlay texture covers at least this fraction of each side.
constexpr double kOverlayMinCropFraction = 0.35;

template <typename Spec>
int catalog_index(const std::vector<Spec>& items, const std::string& id, const char* kind) {
  for (size_t i = 0; i < items.size(); ++i)
    if (items[i].id == id) return static_cast<int>(i);
  throw std::runtime_error(std::string("episode set-up names an unknown ") + kind + " '" + id + "'");
}

int load_texture_or(Renderer& renderer, const std::string& path) {
  return path.empty() ? -1 : renderer.add_texture_file(path);
}

}  // namespace

struct Env::OverlaySource {
  cv::Mat texture_rgb;  // the full overlay texture
  cv::Mat resized_rgb;  // this step's crop, resized to the frame (allocated once)
};

Camera Env::default_camera(const CameraIntrinsics& intrinsics) {
  return Camera::look_at(Eigen::Vector3d(0.50, -0.24, 0.54), Eigen::Vector3d(-0.09, 0.0, 0.08), intrinsics);
}

Env::Env(const Catalog& catalog, const TaskSuite& suite, const EnvOptions& options)
    : catalog_(catalog),
      suite_(suite),
      options_(options),
      camera_(default_camera(options.intrinsics)),
      physics_(std::make_unique<PhysicsWorld>(options.physics)) {
  const int w = options_.intrinsics.width, h = options_.intrinsics.height;
  rgb_.assign(static_cast<size_t>(w) * h * 3, 0);
  rendered_rgb_.assign(rgb_.size(), 0);
  segmentation_.assign(static_cast<size_t>(w) * h, 0);
  physics_->reset();
  if (!options_.render) return;

  renderer_ = std::make_unique<Renderer>(w, h);
  for (const auto& o : catalog_.objects) {
    object_meshes_.push_back(renderer_->add_mesh(load_mesh(o.mesh_path, o.mesh_scale)));
    object_textures_.push_back(load_texture_or(*renderer_, o.texture_path));
  }
  for (const auto& r : catalog_.receptacles) {
    receptacle_meshes_.push_back(renderer_->add_mesh(load_mesh(r.mesh_path, r.mesh_scale)));
    receptacle_textures_.push_back(load_texture_or(*renderer_, r.texture_path));
  }
  for (const auto& t : catalog_.tables) table_textures_.push_back(renderer_->add_texture_file(t.texture_path));
  CollisionShape table_shape;
  table_shape.kind = CollisionShape::Kind::Box;
  table_shape.box_size_m = kTableSize_m;
  // The table texture repeats every 0.4 m instead of stretching over the whole slab.
  table_mesh_ = renderer_->add_mesh(make_primitive_mesh(table_shape, 24, 0.4));
  for (const auto& link : physics_->robot_visuals())
    link_meshes_.push_back(renderer_->add_mesh(make_primitive_mesh(link.shape)));
  for (const auto& o : catalog_.overlay_textures) {
    auto source = std::make_unique<OverlaySource>();
    cv::Mat bgr = cv::imread(o.texture_path, cv::IMREAD_COLOR);
    if (bgr.empty()) throw std::runtime_error("overlay texture '" + o.id + "': cannot read " + o.texture_path);
    cv::cvtColor(bgr, source->texture_rgb, cv::COLOR_BGR2RGB);
    source->resized_rgb.create(h, w, CV_8UC3);
    overlay_sources_.push_back(std::move(source));
  }
}

Env::~Env() = default;

void Env::reset(const std::string& task_id, uint64_t seed) {
  const TaskSpec& task = suite_.task(task_id);
  reset(suite_.sample(task, catalog_, seed));
}

void Env::reset(const EpisodeSetup& setup) {
  task_ = &suite_.task(setup.task_id);
  setup_ = setup;
  step_index_ = 0;
  overlay_rng_ = Rng(setup.seed).fork(6);

  physics_->reset(setup.joint_offsets_rad);
  receptacle_catalog_index_.clear();
  object_catalog_index_.clear();
  for (const auto& r : setup.receptacles) {
    const int i = catalog_index(catalog_.receptacles, r.id, "receptacle");
    receptacle_catalog_index_.push_back(i);
    physics_->add_receptacle(catalog_.receptacles[i], r.x_m, r.y_m, r.yaw_rad);
  }
  for (const auto& o : setup.objects) {
    const int i = catalog_index(catalog_.objects, o.id, "object");
    object_catalog_index_.push_back(i);
    physics_->add_object(catalog_.objects[i], o.x_m, o.y_m, o.yaw_rad);
  }
  table_catalog_index_ = catalog_index(catalog_.tables, setup.table_id, "table");
  overlay_index_ = setup.overlay_texture_id.empty()
                       ? -1
                       : catalog_index(catalog_.overlay_textures, setup.overlay_texture_id, "overlay texture");
  physics_->settle(options_.settle_substeps);
  progress_.reset(*physics_);
  render_frame();
}

void Env::step(const Action& action) {
  if (!task_) throw std::logic_error("Env::step before reset");
  for (double v : action.values)
    if (!std::isfinite(v)) throw std::invalid_argument("action has a non-finite value");
  const auto start = std::chrono::steady_clock::now();
  if (task_->action_rotation_deg != 0.0) {
    // Calib. Shift: the policy's xy command, executed in a frame turned about z.
    const double a = task_->action_rotation_deg * M_PI / 180.0, c = std::cos(a), s = std::sin(a);
    Action turned = action;
    turned.values[0] = c * action.values[0] - s * action.values[1];
    turned.values[1] = s * action.values[0] + c * action.values[1];
    physics_->apply_action(turned);
  } else {
    physics_->apply_action(action);
  }
  physics_->step_control();
  ++step_index_;
  if (setup_.reposition_step == step_index_) {
    const auto& to = setup_.reposition_to;
    physics_->teleport_object(0, to.x_m, to.y_m, to.yaw_rad);
  }
  timing_.physics_ms = ms_since(start);
  render_frame();
}

void Env::render_frame() {
  if (!renderer_) return;
  drawables_.clear();
  Drawable table;
  table.mesh = table_mesh_;
  table.texture = table_textures_[table_catalog_index_];
  table.world_from_mesh = Eigen::Translation3d(0.0, 0.0, -kTableSize_m.z() / 2) * Eigen::Isometry3d::Identity();
  table.segment_id = kSegmentTable;
  table.casts_shadow = false;  // nothing is below it
  drawables_.push_back(table);
  auto add = [this](int mesh, int texture, const Eigen::Vector3f& color, const Eigen::Isometry3d& pose,
                    uint8_t segment) {
    Drawable d;
    d.mesh = mesh;
    d.texture = texture;
    d.color_rgb = color;
    d.world_from_mesh = pose;
    d.segment_id = segment;
    drawables_.push_back(d);
  };
  for (int r = 0; r < physics_->receptacle_count(); ++r) {
    const int i = receptacle_catalog_index_[r];
    add(receptacle_meshes_[i], receptacle_textures_[i], catalog_.receptacles[i].color_rgb, physics_->receptacle_pose(r),
        r == 0 ? kSegmentTargetReceptacle : kSegmentOtherReceptacle);
  }
  for (int o = 0; o < physics_->object_count(); ++o) {
    const int i = object_catalog_index_[o];
    add(object_meshes_[i], object_textures_[i], catalog_.objects[i].color_rgb, physics_->object_pose(o),
        o == 0 ? kSegmentTargetObject : kSegmentOtherObject);
  }
  const auto links = physics_->robot_visuals();
  for (size_t l = 0; l < links.size() && l < link_meshes_.size(); ++l)
    add(link_meshes_[l], -1, links[l].color_rgb, links[l].world_from_link, kSegmentRobot);
  const auto render_start = std::chrono::steady_clock::now();
  renderer_->render(camera_, drawables_, rendered_rgb_.data(), segmentation_.data());
  timing_.render_ms = ms_since(render_start);
  const auto overlay_start = std::chrono::steady_clock::now();
  std::copy(rendered_rgb_.begin(), rendered_rgb_.end(), rgb_.begin());
  apply_overlay();
  timing_.overlay_ms = ms_since(overlay_start);
}

// Texture / Noise tasks: a crop of the episode's overlay texture, re-drawn every step, resized to
// the frame and alpha-blended over the robot, objects and receptacles (Texture) or everything
// (Noise). The mask comes from the segmentation pass, so the blend follows the scene.
void Env::apply_overlay() {
  if (setup_.overlay == OverlayMode::None || overlay_index_ < 0) return;
  OverlaySource& src = *overlay_sources_[overlay_index_];
  const int tw = src.texture_rgb.cols, th = src.texture_rgb.rows;
  const int cw = std::max(8, static_cast<int>(tw * overlay_rng_.uniform(kOverlayMinCropFraction, 1.0)));
  const int ch = std::max(8, static_cast<int>(th * overlay_rng_.uniform(kOverlayMinCropFraction, 1.0)));
  const int cx = static_cast<int>(overlay_rng_.below(static_cast<uint32_t>(tw - cw + 1)));
  const int cy = static_cast<int>(overlay_rng_.below(static_cast<uint32_t>(th - ch + 1)));
  cv::resize(src.texture_rgb(cv::Rect(cx, cy, cw, ch)), src.resized_rgb, src.resized_rgb.size(), 0, 0,
             cv::INTER_LINEAR);

  const float a = static_cast<float>(setup_.overlay_alpha);
  const bool whole_frame = setup_.overlay == OverlayMode::Noise;
  const size_t pixels = segmentation_.size();
  const uint8_t* tex = src.resized_rgb.ptr<uint8_t>(0);
  for (size_t p = 0; p < pixels; ++p) {
    const uint8_t s = segmentation_[p];
    const bool masked = whole_frame || s == kSegmentRobot || s == kSegmentTargetObject ||
                        s == kSegmentOtherObject || s == kSegmentTargetReceptacle ||
                        s == kSegmentOtherReceptacle;
    if (!masked) continue;
    for (int c = 0; c < 3; ++c) {
      const float v = (1.0f - a) * rgb_[3 * p + c] + a * tex[3 * p + c];
      rgb_[3 * p + c] = static_cast<uint8_t>(std::lround(v));
    }
  }
}

const uint8_t* Env::overlay_rgb() const {
  if (setup_.overlay == OverlayMode::None || overlay_index_ < 0) return nullptr;
  return overlay_sources_[overlay_index_]->resized_rgb.ptr<uint8_t>(0);
}

SuccessCheck Env::check_success() const { return physics_->check_placement(0, 0); }

ExpertInput Env::expert_input() const { return observe_world(*physics_); }

}  // namespace ttvla::sim
