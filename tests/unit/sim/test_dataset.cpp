// The demonstration dataset: write/read round trip byte for byte, and clear errors on bad files.
#include <gtest/gtest.h>

#include <filesystem>
#include <cmath>
#include <fstream>

#include <zstd.h>

#include "ttvla/sim/dataset.h"
#include "../../support/scratch.h"

using namespace ttvla::sim;

namespace {

DemoEpisode small_episode() {
  DemoEpisode ep;
  ep.frame_width = 4;
  ep.frame_height = 3;
  ep.instruction = "put carrot on yellow plate";
  for (int t = 0; t < 5; ++t) {
    DemoStep s;
    s.rgb.resize(4 * 3 * 3);
    for (size_t i = 0; i < s.rgb.size(); ++i) s.rgb[i] = static_cast<uint8_t>(t * 31 + i);
    s.proprio = {0.1f * t, 0.2f, 0.3f, 1, 0, 0, 0, 0.05f};
    s.action = {0.01f, -0.02f, 0.0f, 0, 0, 0.1f, t > 2 ? -1.0f : 1.0f};
    s.expert_action = s.action;
    s.object_position_m = {0.01f * t, 0.0f, 0.02f};
    s.stage = static_cast<uint8_t>(t / 2);
    s.expert_phase = static_cast<uint8_t>(t);
    s.progress = 0.2f * t;
    ep.steps.push_back(s);
  }
  return ep;
}

}  // namespace

TEST(Dataset, EpisodeRoundTripsExactly) {
  const std::string path = ttvla::test::scratch_path("episode_rt.ttvd.zst");
  const DemoEpisode ep = small_episode();
  write_demo_episode(path, ep);
  const DemoEpisode back = read_demo_episode(path);
  EXPECT_EQ(back.frame_width, 4u);
  EXPECT_EQ(back.frame_height, 3u);
  EXPECT_EQ(back.instruction, ep.instruction);
  ASSERT_EQ(back.steps.size(), ep.steps.size());
  for (size_t t = 0; t < ep.steps.size(); ++t) {
    EXPECT_EQ(back.steps[t].rgb, ep.steps[t].rgb);
    EXPECT_EQ(back.steps[t].proprio, ep.steps[t].proprio);
    EXPECT_EQ(back.steps[t].action, ep.steps[t].action);
    EXPECT_EQ(back.steps[t].object_position_m, ep.steps[t].object_position_m);
    EXPECT_EQ(back.steps[t].stage, ep.steps[t].stage);
    EXPECT_EQ(back.steps[t].expert_phase, ep.steps[t].expert_phase);
    EXPECT_EQ(back.steps[t].progress, ep.steps[t].progress);
  }
  EXPECT_TRUE(back.has_progress);
}

// Version 1 files (no progress field) stay readable: progress is NaN and has_progress false.
TEST(Dataset, ReadsVersionOneWithoutProgress) {
  const DemoEpisode ep = small_episode();
  std::vector<uint8_t> raw = {'T', 'T', 'V', 'D'};
  auto put = [&raw](const auto& v) {
    const auto* p = reinterpret_cast<const uint8_t*>(&v);
    raw.insert(raw.end(), p, p + sizeof(v));
  };
  put(uint32_t{1});
  put(ep.frame_width);
  put(ep.frame_height);
  put(static_cast<uint32_t>(ep.steps.size()));
  put(static_cast<uint32_t>(ep.instruction.size()));
  raw.insert(raw.end(), ep.instruction.begin(), ep.instruction.end());
  for (const DemoStep& s : ep.steps) {
    raw.insert(raw.end(), s.rgb.begin(), s.rgb.end());
    put(s.proprio);
    put(s.action);
    put(s.expert_action);
    put(s.object_position_m);
    put(s.stage);
    put(s.expert_phase);
  }
  std::vector<uint8_t> packed(ZSTD_compressBound(raw.size()));
  packed.resize(ZSTD_compress(packed.data(), packed.size(), raw.data(), raw.size(), 1));
  const std::string path = ttvla::test::scratch_path("episode_v1.ttvd.zst");
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(packed.data()), packed.size());
  const DemoEpisode back = read_demo_episode(path);
  EXPECT_FALSE(back.has_progress);
  ASSERT_EQ(back.steps.size(), ep.steps.size());
  EXPECT_EQ(back.steps[4].action, ep.steps[4].action);
  EXPECT_TRUE(std::isnan(back.steps[4].progress));
}

TEST(Dataset, ProgressOutsideTheUnitIntervalIsRejected) {
  DemoEpisode ep = small_episode();
  ep.steps[2].progress = 1.5f;
  const std::string path = ttvla::test::scratch_path("episode_bad_progress.ttvd.zst");
  write_demo_episode(path, ep);
  try {
    read_demo_episode(path);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("progress 1.5"), std::string::npos) << e.what();
  }
}

TEST(Dataset, ManifestRoundTrips) {
  const std::string dir = ttvla::test::scratch_path("dataset_manifest");
  std::filesystem::create_directories(dir);
  write_demo_manifest(dir, 160, 120, {{"episode_000000.ttvd.zst", "training", "put a on b", "carrot", "yellow_plate", 7, 160, true}});
  uint32_t w = 0, h = 0;
  const auto infos = read_demo_manifest(dir, &w, &h);
  EXPECT_EQ(w, 160u);
  EXPECT_EQ(h, 120u);
  ASSERT_EQ(infos.size(), 1u);
  EXPECT_EQ(infos[0].seed, 7u);
  EXPECT_TRUE(infos[0].success);
  EXPECT_EQ(infos[0].object, "carrot");
}

TEST(Dataset, CorruptFilesGiveErrorsNamingThePath) {
  const std::string garbage = ttvla::test::scratch_path("garbage.ttvd.zst");
  std::ofstream(garbage) << "not zstd at all";
  try {
    read_demo_episode(garbage);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(garbage), std::string::npos) << e.what();
  }
  EXPECT_THROW(read_demo_episode(ttvla::test::scratch_path("missing.ttvd.zst")), std::runtime_error);
  EXPECT_THROW(read_demo_manifest(ttvla::test::scratch_path("no_such_dir"), nullptr, nullptr), std::runtime_error);
}
