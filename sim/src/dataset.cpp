// Reading and writing the demonstration dataset (format documented in dataset.h).
#include "ttvla/sim/dataset.h"

#include <nlohmann/json.hpp>
#include <zstd.h>

#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <stdexcept>

namespace ttvla::sim {
namespace {

constexpr char kMagic[4] = {'T', 'T', 'V', 'D'};
constexpr uint32_t kVersion = 2;
constexpr int kZstdLevel = 3;

template <typename T>
void put(std::vector<uint8_t>& out, const T& v) {
  const auto* p = reinterpret_cast<const uint8_t*>(&v);
  out.insert(out.end(), p, p + sizeof(T));
}

struct Cursor {
  const std::string& path;
  const std::vector<uint8_t>& bytes;
  size_t offset = 0;
  void read(void* dst, size_t n) {
    if (offset + n > bytes.size())
      throw std::runtime_error("demo episode " + path + ": truncated at byte " + std::to_string(offset) +
                               " (needs " + std::to_string(n) + " more, file has " + std::to_string(bytes.size()) + ")");
    std::memcpy(dst, bytes.data() + offset, n);
    offset += n;
  }
  template <typename T>
  T get() {
    T v;
    read(&v, sizeof(T));
    return v;
  }
};

}  // namespace

void write_demo_episode(const std::string& path, const DemoEpisode& ep) {
  const size_t frame_bytes = size_t(ep.frame_width) * ep.frame_height * 3;
  std::vector<uint8_t> raw;
  raw.reserve(24 + ep.instruction.size() + ep.steps.size() * (frame_bytes + 100));
  raw.insert(raw.end(), kMagic, kMagic + 4);
  put(raw, kVersion);
  put(raw, ep.frame_width);
  put(raw, ep.frame_height);
  put(raw, static_cast<uint32_t>(ep.steps.size()));
  put(raw, static_cast<uint32_t>(ep.instruction.size()));
  raw.insert(raw.end(), ep.instruction.begin(), ep.instruction.end());
  for (const auto& s : ep.steps) {
    if (s.rgb.size() != frame_bytes) throw std::invalid_argument("demo episode " + path + ": frame of wrong size");
    raw.insert(raw.end(), s.rgb.begin(), s.rgb.end());
    for (float v : s.proprio) put(raw, v);
    for (float v : s.action) put(raw, v);
    for (float v : s.expert_action) put(raw, v);
    for (float v : s.object_position_m) put(raw, v);
    put(raw, s.stage);
    put(raw, s.expert_phase);
    put(raw, s.progress);
  }
  std::vector<uint8_t> packed(ZSTD_compressBound(raw.size()));
  const size_t n = ZSTD_compress(packed.data(), packed.size(), raw.data(), raw.size(), kZstdLevel);
  if (ZSTD_isError(n)) throw std::runtime_error("demo episode " + path + ": zstd: " + ZSTD_getErrorName(n));
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(packed.data()), static_cast<std::streamsize>(n));
  if (!out) throw std::runtime_error("demo episode " + path + ": cannot write");
}

DemoEpisode read_demo_episode(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("demo episode " + path + ": cannot open");
  const std::vector<uint8_t> packed((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const unsigned long long size = ZSTD_getFrameContentSize(packed.data(), packed.size());
  if (size == ZSTD_CONTENTSIZE_ERROR || size == ZSTD_CONTENTSIZE_UNKNOWN)
    throw std::runtime_error("demo episode " + path + ": not a zstd frame with a known size");
  std::vector<uint8_t> raw(size);
  const size_t n = ZSTD_decompress(raw.data(), raw.size(), packed.data(), packed.size());
  if (ZSTD_isError(n)) throw std::runtime_error("demo episode " + path + ": zstd: " + ZSTD_getErrorName(n));

  Cursor c{path, raw};
  char magic[4];
  c.read(magic, 4);
  if (std::memcmp(magic, kMagic, 4) != 0) throw std::runtime_error("demo episode " + path + ": bad magic at byte 0");
  const uint32_t version = c.get<uint32_t>();
  if (version != 1 && version != kVersion)
    throw std::runtime_error("demo episode " + path + ": version " + std::to_string(version) + " at byte 4, expected 1 or 2");
  DemoEpisode ep;
  ep.has_progress = version >= 2;
  ep.frame_width = c.get<uint32_t>();
  ep.frame_height = c.get<uint32_t>();
  const uint32_t steps = c.get<uint32_t>();
  const uint32_t len = c.get<uint32_t>();
  if (ep.frame_width == 0 || ep.frame_height == 0 || ep.frame_width > 4096 || ep.frame_height > 4096)
    throw std::runtime_error("demo episode " + path + ": implausible frame size at byte 8");
  ep.instruction.resize(len);
  c.read(ep.instruction.data(), len);
  ep.steps.resize(steps);
  for (auto& s : ep.steps) {
    s.rgb.resize(size_t(ep.frame_width) * ep.frame_height * 3);
    c.read(s.rgb.data(), s.rgb.size());
    c.read(s.proprio.data(), sizeof(float) * s.proprio.size());
    c.read(s.action.data(), sizeof(float) * s.action.size());
    c.read(s.expert_action.data(), sizeof(float) * s.expert_action.size());
    c.read(s.object_position_m.data(), sizeof(float) * s.object_position_m.size());
    s.stage = c.get<uint8_t>();
    s.expert_phase = c.get<uint8_t>();
    s.progress = ep.has_progress ? c.get<float>() : std::numeric_limits<float>::quiet_NaN();
    if (ep.has_progress && !(s.progress >= 0.0f && s.progress <= 1.0f))
      throw std::runtime_error("demo episode " + path + ": progress " + std::to_string(s.progress) + " at byte " +
                               std::to_string(c.offset - 4) + " is not in [0, 1]");
  }
  if (c.offset != raw.size())
    throw std::runtime_error("demo episode " + path + ": " + std::to_string(raw.size() - c.offset) + " trailing bytes");
  return ep;
}

void write_demo_manifest(const std::string& dir, uint32_t frame_width, uint32_t frame_height,
                         const std::vector<DemoEpisodeInfo>& episodes) {
  nlohmann::json j;
  j["format"] = "ttvla-demos/1";
  j["frame_width"] = frame_width;
  j["frame_height"] = frame_height;
  j["episodes"] = nlohmann::json::array();
  for (const auto& e : episodes)
    j["episodes"].push_back({{"file", e.file}, {"task", e.task}, {"seed", e.seed}, {"instruction", e.instruction},
                             {"steps", e.steps}, {"success", e.success}, {"object", e.object},
                             {"receptacle", e.receptacle}});
  const std::string path = dir + "/manifest.json";
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    out << j.dump(1) << "\n";
    if (!out) throw std::runtime_error("dataset manifest " + path + ": cannot write");
  }
  // Atomic replace: a stopped collection never leaves a half-written manifest.
  if (std::rename(tmp.c_str(), path.c_str()) != 0) throw std::runtime_error("dataset manifest " + path + ": cannot rename");
}

std::vector<DemoEpisodeInfo> read_demo_manifest(const std::string& dir, uint32_t* frame_width,
                                                uint32_t* frame_height) {
  const std::string path = dir + "/manifest.json";
  std::ifstream in(path);
  if (!in) throw std::runtime_error("dataset manifest " + path + ": cannot open");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error("dataset manifest " + path + ": " + e.what());
  }
  if (j.value("format", "") != "ttvla-demos/1") throw std::runtime_error("dataset manifest " + path + ": format is not ttvla-demos/1");
  if (frame_width) *frame_width = j.at("frame_width").get<uint32_t>();
  if (frame_height) *frame_height = j.at("frame_height").get<uint32_t>();
  std::vector<DemoEpisodeInfo> out;
  for (const auto& e : j.at("episodes")) {
    DemoEpisodeInfo info;
    info.file = e.at("file");
    info.task = e.at("task");
    info.seed = e.at("seed");
    info.instruction = e.at("instruction");
    info.steps = e.at("steps");
    info.success = e.at("success");
    info.object = e.value("object", "");
    info.receptacle = e.value("receptacle", "");
    out.push_back(info);
  }
  return out;
}

}  // namespace ttvla::sim
