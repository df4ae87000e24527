// The mapping file and the conversions: see mapping.h.
#include "ttvla/openpi/mapping.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <set>
#include <stdexcept>

namespace ttvla::openpi {
namespace {

StateField state_field(const std::string& name, const std::string& where) {
  if (name == "ee_position") return StateField::ee_position;
  if (name == "ee_quaternion_wxyz") return StateField::ee_quaternion_wxyz;
  if (name == "ee_axis_angle") return StateField::ee_axis_angle;
  if (name == "gripper_opening") return StateField::gripper_opening;
  if (name == "gripper_fingers") return StateField::gripper_fingers;
  throw std::invalid_argument(where + ": unknown state field '" + name +
                              "' (known: ee_position, ee_quaternion_wxyz, ee_axis_angle, gripper_opening, gripper_fingers)");
}

size_t field_size(StateField f) {
  switch (f) {
    case StateField::ee_position: return 3;
    case StateField::ee_quaternion_wxyz: return 4;
    case StateField::ee_axis_angle: return 3;
    case StateField::gripper_opening: return 1;
    case StateField::gripper_fingers: return 2;
  }
  return 0;
}

}  // namespace

Mapping Mapping::load(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const std::exception& e) {
    throw std::invalid_argument("mapping " + path + ": " + e.what());
  }
  Mapping m;
  const std::set<std::string> request_keys = {"image", "wrist_image", "image_size", "state", "state_layout", "prompt",
                                               "forward_progress"};
  const std::set<std::string> action_keys = {"translation_scale_m", "rotation_scale_rad", "gripper_open_sign",
                                              "replan_steps"};
  auto check_keys = [&](const YAML::Node& node, const std::string& section, const std::set<std::string>& known) {
    if (!node) return;
    if (!node.IsMap()) throw std::invalid_argument("mapping " + path + ": '" + section + "' is not a map");
    for (const auto& kv : node) {
      const std::string key = kv.first.as<std::string>();
      if (!known.count(key)) throw std::invalid_argument("mapping " + path + ": unknown key '" + section + "." + key + "'");
    }
  };
  for (const auto& kv : root) {
    const std::string key = kv.first.as<std::string>();
    if (key != "request" && key != "action")
      throw std::invalid_argument("mapping " + path + ": unknown section '" + key + "' (known: request, action)");
  }
  const YAML::Node request = root["request"], action = root["action"];
  check_keys(request, "request", request_keys);
  check_keys(action, "action", action_keys);
  auto read = [&](const YAML::Node& section, const std::string& name, const char* key, auto& value) {
    if (!section || !section[key]) return;
    try {
      value = section[key].as<std::decay_t<decltype(value)>>();
    } catch (const std::exception&) {
      throw std::invalid_argument("mapping " + path + ": '" + name + "." + key + "' has the wrong type");
    }
  };
  read(request, "request", "image", m.image_key);
  read(request, "request", "wrist_image", m.wrist_image_key);
  read(request, "request", "state", m.state_key);
  read(request, "request", "prompt", m.prompt_key);
  read(request, "request", "forward_progress", m.forward_progress);
  std::vector<int> size = {m.image_height, m.image_width};
  read(request, "request", "image_size", size);
  if (size.size() != 2 || size[0] < 8 || size[1] < 8 || size[0] > 2048 || size[1] > 2048)
    throw std::invalid_argument("mapping " + path + ": 'request.image_size' must be [height, width], each 8..2048");
  m.image_height = size[0];
  m.image_width = size[1];
  if (request && request["state_layout"]) {
    std::vector<std::string> names;
    read(request, "request", "state_layout", names);
    m.state_layout.clear();
    for (const auto& n : names) m.state_layout.push_back(state_field(n, "mapping " + path + ": 'request.state_layout'"));
  }
  read(action, "action", "translation_scale_m", m.translation_scale_m);
  read(action, "action", "rotation_scale_rad", m.rotation_scale_rad);
  read(action, "action", "gripper_open_sign", m.gripper_open_sign);
  read(action, "action", "replan_steps", m.replan_steps);
  if (m.image_key.empty() || m.state_key.empty() || m.prompt_key.empty())
    throw std::invalid_argument("mapping " + path + ": 'request.image', 'request.state' and 'request.prompt' must not be empty");
  if (!(m.translation_scale_m > 0) || !(m.rotation_scale_rad > 0) || !std::isfinite(m.translation_scale_m) ||
      !std::isfinite(m.rotation_scale_rad))
    throw std::invalid_argument("mapping " + path + ": the action scales must be finite and > 0");
  if (m.gripper_open_sign != 1 && m.gripper_open_sign != -1)
    throw std::invalid_argument("mapping " + path + ": 'action.gripper_open_sign' must be 1 or -1");
  if (m.replan_steps < 1 || m.replan_steps > 1000)
    throw std::invalid_argument("mapping " + path + ": 'action.replan_steps' must be in 1..1000");
  return m;
}

size_t Mapping::state_size() const {
  size_t n = 0;
  for (const StateField f : state_layout) n += field_size(f);
  return n;
}

void resize_with_pad(const uint8_t* rgb, int width, int height, int out_width, int out_height, std::vector<uint8_t>& out) {
  // openpi: ratio = max(w / W, h / H); the resized size truncates (int()); the padding is the
  // truncated half of what is left on each axis.
  const double ratio = std::max(static_cast<double>(width) / out_width, static_cast<double>(height) / out_height);
  const int resized_w = std::max(1, static_cast<int>(width / ratio));
  const int resized_h = std::max(1, static_cast<int>(height / ratio));
  const int pad_x = std::max(0, (out_width - resized_w) / 2);
  const int pad_y = std::max(0, (out_height - resized_h) / 2);
  out.assign(static_cast<size_t>(out_width) * out_height * 3, 0);
  const cv::Mat src(height, width, CV_8UC3, const_cast<uint8_t*>(rgb));
  cv::Mat dst(out_height, out_width, CV_8UC3, out.data());
  cv::Mat roi = dst(cv::Rect(pad_x, pad_y, std::min(resized_w, out_width - pad_x), std::min(resized_h, out_height - pad_y)));
  // Shrinking: first by the whole factor k = floor(ratio) by averaging k x k blocks (OpenCV's
  // fast path for integer factors; INTER_AREA at 640 -> 224 directly costs 6x more), then
  // bilinear for the rest (a factor below 2): close to PIL's antialiased bilinear, which
  // openpi uses, at a sixth of the cost.
  const int k = std::min({static_cast<int>(ratio), width, height});
  if (k >= 2) {
    thread_local cv::Mat reduced;
    cv::resize(src, reduced, cv::Size(width / k, height / k), 0, 0, cv::INTER_AREA);
    cv::resize(reduced, roi, roi.size(), 0, 0, cv::INTER_LINEAR);
  } else {
    cv::resize(src, roi, roi.size(), 0, 0, cv::INTER_LINEAR);
  }
}

std::vector<double> state_of(const Mapping& m, const float* p) {
  std::vector<double> s;
  s.reserve(m.state_size());
  for (const StateField f : m.state_layout) {
    switch (f) {
      case StateField::ee_position: s.insert(s.end(), {p[0], p[1], p[2]}); break;
      case StateField::ee_quaternion_wxyz: s.insert(s.end(), {p[3], p[4], p[5], p[6]}); break;
      case StateField::ee_axis_angle: {
        // LIBERO's quat2axisangle (robosuite): angle 2 acos(w), axis xyz / sin(angle / 2).
        const double w = std::clamp(static_cast<double>(p[3]), -1.0, 1.0);
        const double den = std::sqrt(1.0 - w * w);
        if (den < 1e-10) {
          s.insert(s.end(), {0.0, 0.0, 0.0});
        } else {
          const double angle = 2.0 * std::acos(w);
          s.insert(s.end(), {p[4] * angle / den, p[5] * angle / den, p[6] * angle / den});
        }
        break;
      }
      case StateField::gripper_opening: s.push_back(p[7]); break;
      case StateField::gripper_fingers: s.insert(s.end(), {p[7] / 2.0, -p[7] / 2.0}); break;
    }
  }
  return s;
}

std::array<float, 7> control_of(const Mapping& m, const double* row) {
  std::array<float, 7> c{};
  for (int i = 0; i < 3; ++i) c[i] = static_cast<float>(row[i] * m.translation_scale_m);
  for (int i = 3; i < 6; ++i) c[i] = static_cast<float>(row[i] * m.rotation_scale_rad);
  c[6] = static_cast<float>(row[6] * m.gripper_open_sign);  // the cell: >= 0 opens
  return c;
}

void ProgressLog::add(uint64_t episode_id, uint32_t step, float progress) {
  if (!episodes_.empty() && episode_id < episodes_.begin()->first && episodes_.size() >= 2) return;  // too old
  episodes_[episode_id].by_step[step] = progress;
  while (episodes_.size() > 2) episodes_.erase(episodes_.begin());
}

ProgressSince ProgressLog::take_unsent(uint64_t episode_id) {
  ProgressSince out;
  out.episode_id = episode_id;
  const auto e = episodes_.find(episode_id);
  if (e == episodes_.end()) return out;
  auto& [by_step, sent_through] = e->second;
  for (auto it = by_step.upper_bound(sent_through); it != by_step.end(); ++it) {
    out.steps.push_back(it->first);
    out.progress.push_back(it->second);
    if (const auto prev = by_step.find(it->first - 1); prev != by_step.end()) {
      out.reward_steps.push_back(it->first);
      out.reward.push_back(it->second - prev->second);
    }
    sent_through = it->first;
  }
  return out;
}

ProgressSince ProgressLog::take_unsent_before(uint64_t episode_id) {
  auto it = episodes_.lower_bound(episode_id);
  if (it == episodes_.begin()) return {};
  return take_unsent(std::prev(it)->first);
}

void make_request(const Mapping& m, const Frame& f, const ProgressSince* progress, const ProgressSince* previous,
                  std::vector<uint8_t>& scratch, Request& out) {
  out.fields.clear();
  resize_with_pad(f.rgb, f.width, f.height, m.image_width, m.image_height, scratch);
  const ArrayView image{"|u1", {m.image_height, m.image_width, 3}, scratch.data(), scratch.size()};
  out.add(m.image_key, image);
  if (!m.wrist_image_key.empty()) out.add(m.wrist_image_key, image);  // the cell has one camera
  out.add(m.state_key, float64_array(state_of(m, f.proprio)));
  out.add(m.prompt_key, f.instruction);
  if (!progress) return;
  out.add("ttvla/episode_id", static_cast<int64_t>(f.episode_id));
  out.add("ttvla/step", static_cast<int64_t>(f.step));
  out.add("ttvla/continual", int64_t{f.continual ? 1 : 0});
  auto add_progress = [&](const std::string& prefix, const ProgressSince& p) {
    out.add(prefix + "progress_steps", p.steps);
    out.add(prefix + "progress", p.progress);
    out.add(prefix + "reward_steps", p.reward_steps);
    out.add(prefix + "reward", p.reward);
  };
  add_progress("ttvla/", *progress);
  if (previous && !previous->empty()) {
    out.add("ttvla/previous_episode_id", static_cast<int64_t>(previous->episode_id));
    add_progress("ttvla/previous_", *previous);
  }
}

void ActionQueue::push_chunk(const Reply& reply) {
  if (reply.dims < 7) throw ProtocolError("'actions' rows have " + std::to_string(reply.dims) + " values, expected >= 7");
  const int n = std::min(reply.rows, replan_steps_);
  for (int r = 0; r < n; ++r) {
    std::array<double, 7> row;
    std::copy_n(reply.actions.begin() + static_cast<ptrdiff_t>(r) * reply.dims, 7, row.begin());
    rows_.push_back(row);
  }
}

std::array<double, 7> ActionQueue::pop() {
  const std::array<double, 7> row = rows_.front();
  rows_.pop_front();
  return row;
}

}  // namespace ttvla::openpi
