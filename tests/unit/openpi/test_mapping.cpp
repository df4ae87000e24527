// The mapping between the cell and an openpi server: the shipped LIBERO file, errors that name
// the key, openpi's resize with padding, the state layout, the action scale and the queue.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "ttvla/openpi/mapping.h"

using namespace ttvla::openpi;

namespace {

std::string write_mapping(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + name;
  std::ofstream(path) << text;
  return path;
}

std::string load_error(const std::string& path) {
  try {
    Mapping::load(path);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "loaded";
}

}  // namespace

TEST(OpenpiMapping, TheShippedLiberoFileIsTheDefaults) {
  const Mapping m = Mapping::load(std::string(TTVLA_SOURCE_DIR) + "/deploy/openpi/libero.yaml");
  const Mapping d;
  EXPECT_EQ(m.image_key, d.image_key);
  EXPECT_EQ(m.wrist_image_key, d.wrist_image_key);
  EXPECT_EQ(m.image_height, 224);
  EXPECT_EQ(m.image_width, 224);
  EXPECT_EQ(m.state_layout, d.state_layout);
  EXPECT_EQ(m.state_size(), 8u);
  EXPECT_EQ(m.replan_steps, 5);
  EXPECT_EQ(m.gripper_open_sign, -1);
  EXPECT_FALSE(m.forward_progress);
}

TEST(OpenpiMapping, ErrorsNameTheFileAndTheKey) {
  const std::string unknown = write_mapping("unknown.yaml", "request:\n  imag: x\n");
  EXPECT_NE(load_error(unknown).find(unknown + ": unknown key 'request.imag'"), std::string::npos) << load_error(unknown);
  EXPECT_NE(load_error(write_mapping("field.yaml", "request:\n  state_layout: [ee_velocity]\n")).find("unknown state field 'ee_velocity'"),
            std::string::npos);
  EXPECT_NE(load_error(write_mapping("sign.yaml", "action:\n  gripper_open_sign: 0\n")).find("'action.gripper_open_sign' must be 1 or -1"),
            std::string::npos);
  EXPECT_NE(load_error(write_mapping("type.yaml", "action:\n  replan_steps: many\n")).find("'action.replan_steps' has the wrong type"),
            std::string::npos);
  EXPECT_NE(load_error(write_mapping("size.yaml", "request:\n  image_size: [224]\n")).find("'request.image_size'"),
            std::string::npos);
  EXPECT_NE(load_error("/nonexistent/mapping.yaml").find("mapping /nonexistent/mapping.yaml"), std::string::npos);
}

TEST(OpenpiMapping, ResizeWithPadKeepsTheAspectRatioCentredOnBlack) {
  // 640 x 480 -> 224 x 224: ratio 640 / 224, so 224 x 168 of picture and 28 black rows above and below.
  std::vector<uint8_t> frame(640 * 480 * 3, 200), out;
  resize_with_pad(frame.data(), 640, 480, 224, 224, out);
  ASSERT_EQ(out.size(), 224u * 224 * 3);
  auto pixel = [&](int row, int col) { return out[(static_cast<size_t>(row) * 224 + col) * 3]; };
  EXPECT_EQ(pixel(0, 112), 0);
  EXPECT_EQ(pixel(27, 112), 0);
  EXPECT_EQ(pixel(28, 0), 200);
  EXPECT_EQ(pixel(195, 223), 200);
  EXPECT_EQ(pixel(196, 112), 0);
  EXPECT_EQ(pixel(223, 112), 0);
}

TEST(OpenpiMapping, TheStateFollowsTheLayout) {
  const double half = std::sqrt(0.5);
  // 90 degrees about z: (w, x, y, z) = (cos 45, 0, 0, sin 45); a 6 cm gap.
  const float proprio[8] = {0.1f, -0.2f, 0.3f, static_cast<float>(half), 0, 0, static_cast<float>(half), 0.06f};
  const Mapping m;
  const auto s = state_of(m, proprio);
  ASSERT_EQ(s.size(), 8u);
  EXPECT_FLOAT_EQ(s[0], 0.1f);
  EXPECT_NEAR(s[3], 0.0, 1e-6);
  EXPECT_NEAR(s[5], M_PI / 2, 1e-5);
  EXPECT_FLOAT_EQ(s[6], 0.03f);
  EXPECT_FLOAT_EQ(s[7], -0.03f);
  Mapping raw;
  raw.state_layout = {StateField::ee_quaternion_wxyz, StateField::gripper_opening};
  const auto r = state_of(raw, proprio);
  ASSERT_EQ(r.size(), 5u);
  EXPECT_FLOAT_EQ(r[3], static_cast<float>(half));
  EXPECT_FLOAT_EQ(r[4], 0.06f);
  // The identity has no axis: all zeros, not NaN.
  const float identity[8] = {0, 0, 0, 1, 0, 0, 0, 0};
  for (const double v : state_of(m, identity)) EXPECT_EQ(v, 0.0);
}

TEST(OpenpiMapping, AServerRowBecomesTheCellsControl) {
  const Mapping m;  // LIBERO: 1 = 5 cm, 1 = 0.5 rad, -1 opens
  const double open_row[7] = {1, -0.5, 0, 0.2, 0, -1, -1};
  const auto c = control_of(m, open_row);
  EXPECT_FLOAT_EQ(c[0], 0.05f);
  EXPECT_FLOAT_EQ(c[1], -0.025f);
  EXPECT_FLOAT_EQ(c[3], 0.1f);
  EXPECT_FLOAT_EQ(c[5], -0.5f);
  EXPECT_GE(c[6], 0.0f) << "LIBERO's -1 opens; the cell opens at >= 0";
  const double close_row[7] = {0, 0, 0, 0, 0, 0, 1};
  EXPECT_LT(control_of(m, close_row)[6], 0.0f);
}

TEST(OpenpiMapping, TheQueueKeepsTheFirstReplanStepsOfEachChunk) {
  ActionQueue q(3);
  Reply chunk;
  chunk.rows = 5;
  chunk.dims = 8;  // columns past the seventh are ignored
  for (int i = 0; i < 40; ++i) chunk.actions.push_back(i);
  q.push_chunk(chunk);
  EXPECT_EQ(q.pop()[0], 0.0);
  EXPECT_EQ(q.pop()[0], 8.0);
  const auto third = q.pop();
  EXPECT_EQ(third[0], 16.0);
  EXPECT_EQ(third[6], 22.0);
  EXPECT_TRUE(q.empty()) << "rows 3 and 4 are replanned, not executed";
  q.push_chunk(chunk);
  q.reset();
  EXPECT_TRUE(q.empty());
  Reply narrow;
  narrow.rows = 1;
  narrow.dims = 6;
  narrow.actions.resize(6);
  EXPECT_THROW(q.push_chunk(narrow), ProtocolError);
}

TEST(OpenpiMapping, ResizeWithPadKeepsLeftAndRight) {
  std::vector<uint8_t> frame(640 * 480 * 3, 0), out;
  for (int row = 0; row < 480; ++row)
    for (int col = 320; col < 640; ++col) frame[(static_cast<size_t>(row) * 640 + col) * 3] = 255;
  resize_with_pad(frame.data(), 640, 480, 224, 224, out);
  auto red = [&](int row, int col) { return out[(static_cast<size_t>(row) * 224 + col) * 3]; };
  EXPECT_EQ(red(112, 10), 0);
  EXPECT_EQ(red(112, 213), 255);
  EXPECT_EQ(red(10, 213), 0) << "padding, not picture";
}

TEST(OpenpiProgressLog, RewardsCarryTheirStepsAndAnEpisodesTailGoesWithTheNextRequest) {
  ProgressLog log;
  log.add(7, 0, 0.0f);
  log.add(7, 1, 0.25f);
  log.add(7, 3, 0.5f);  // step 2 never came
  const ProgressSince first = log.take_unsent(7);
  EXPECT_EQ(first.steps, (std::vector<int64_t>{0, 1, 3}));
  EXPECT_EQ(first.reward_steps, (std::vector<int64_t>{1}));
  EXPECT_DOUBLE_EQ(first.reward[0], 0.25);
  EXPECT_TRUE(log.take_unsent(7).empty()) << "sent once";
  log.add(7, 4, 1.0f);  // the final observation's, after the episode's last request
  log.add(8, 0, 0.0f);
  const ProgressSince tail = log.take_unsent_before(8);
  EXPECT_EQ(tail.episode_id, 7u);
  EXPECT_EQ(tail.steps, (std::vector<int64_t>{4}));
  EXPECT_EQ(tail.reward_steps, (std::vector<int64_t>{4}));
  EXPECT_DOUBLE_EQ(tail.reward[0], 0.5);
  EXPECT_TRUE(log.take_unsent_before(8).empty());
  EXPECT_EQ(log.take_unsent(8).steps, (std::vector<int64_t>{0}));
  log.add(9, 0, 0.1f);
  log.add(7, 5, 0.9f);  // older than the two kept: dropped
  EXPECT_TRUE(log.take_unsent_before(8).empty());
}
