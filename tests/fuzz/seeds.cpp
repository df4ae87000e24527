// ttvla-fuzz-seeds DIR: writes the fuzz targets' seed corpora into DIR/<target>/, made with the
// project's own writers from its test data: a sample of every topic type, a sealed LoraDelta,
// weights and an adapter as safetensors, a small MCAP recording, the shipped task file, catalog
// and bridge mapping, an episodes.jsonl, an openpi reply and metadata frame.
#include <filesystem>
#include <fstream>

#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/topics.h"
#include "ttvla/dds/validate.h"
#include "ttvla/mcap/mcap.h"
#include "ttvla/openpi/codec.h"
#include "ttvla/orchestrator/ledger.h"
#include "ttvla/record/record.h"
#include "fuzz_model.h"
#include "../support/messages.h"

using namespace ttvla;

namespace {

std::string dir;
int count = 0;

void seed(const std::string& target, const std::string& bytes, uint8_t selector = 0, bool with_selector = false) {
  std::filesystem::create_directories(dir + "/" + target);
  std::ofstream out(dir + "/" + target + "/seed-" + std::to_string(count++), std::ios::binary);
  if (with_selector) out.put(static_cast<char>(selector));
  out << bytes;
}
std::string str(const std::vector<uint8_t>& v) { return std::string(v.begin(), v.end()); }
std::string file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: ttvla-fuzz-seeds DIR\n");
    return 2;
  }
  dir = argv[1];
  const std::string src = TTVLA_SOURCE_DIR;
  // Topic samples, small but valid.
  auto obs = testing::observation(7, 3, 8, 6);
  auto action = dds::make_sample<msg::Action>();
  action.episode_id(7), action.step(3), action.logp(-2.0f), action.control()[6] = 1.0f;
  auto progress = dds::make_sample<msg::Progress>();
  progress.episode_id(7), progress.step(3), progress.estimate(0.25f), progress.estimator("oracle");
  const policy::CompactVla model = fuzz::small_adapted_vla();
  auto delta = dds::make_sample<msg::LoraDelta>();
  bridge::fill_lora_delta(model.export_adapter(), 1, 7, 8, delta);
  auto command = testing::start_command(7, "training", 0, 16);
  auto status = dds::make_sample<msg::EpisodeStatus>();
  status.episode_id(7), status.state(msg::FINISHED), status.step(16), status.reason("horizon");
  auto state = dds::make_sample<msg::SimState>();
  state.episode_id(7), state.step(3);
  state.ee_pose().orientation().w(1.0), state.ee_target_pose().orientation().w(1.0);
  const std::vector<std::string> cdr = {str(record::encode(obs)),     str(record::encode(action)),
                                        str(record::encode(progress)), str(record::encode(delta)),
                                        str(record::encode(command)),  str(record::encode(status)),
                                        str(record::encode(state))};
  for (size_t i = 0; i < cdr.size(); ++i) seed("topic_cdr", cdr[i], static_cast<uint8_t>(i), true);
  seed("lora_delta", cdr[3]);
  seed("safetensors", policy::to_safetensors_bytes(model.export_adapter()));
  seed("safetensors", policy::to_safetensors_bytes(testing::small_vla(1).to_safetensors()));
  {  // a small recording: one message of a few topics, zstd chunks
    const std::string path = dir + "/tmp.mcap";
    {
      mcap::Writer w(path, {.chunk_size_bytes = 4096});
      const uint16_t schema = w.add_schema("ttvla::msg::Progress", "omgidl", "module ttvla { };");
      const uint16_t channel = w.add_channel(schema, "ttvla/progress", "cdr", {{"qos_profile", "progress"}});
      for (uint32_t i = 0; i < 3; ++i) w.write(channel, i, 1000 + i, 1000 + i, reinterpret_cast<const uint8_t*>(cdr[2].data()), cdr[2].size());
      w.close();
    }
    seed("mcap", file(path));
    std::filesystem::remove(path);
  }
  seed("yaml", file(src + "/sim/tasks.yaml"), 0, true);
  seed("yaml", file(src + "/assets/catalog.yaml"), 1, true);
  seed("yaml", file(src + "/deploy/openpi/libero.yaml"), 2, true);
  orchestrator::EpisodeRecord r;
  r.task = "training", r.arm = "ttvla", r.policy = "vla", r.seed = 3, r.episode_id = 7, r.finished = true;
  r.reason = "horizon", r.progress = {0.0f, 0.1f};
  std::string jsonl = r.to_json().dump() + "\n";
  r.seed = 4, r.finished = false;
  jsonl += r.to_json().dump() + "\n";
  seed("ledger", jsonl);
  openpi::Request reply;
  reply.add("actions", openpi::Array{"<f8", {2, 7}, std::vector<uint8_t>(2 * 7 * 8, 0)});
  reply.add("adapter_version", int64_t{3});
  std::vector<uint8_t> bytes;
  openpi::encode(reply, bytes);
  seed("openpi_reply", str(bytes));
  seed("openpi_reply", std::string("\x80", 1));
  std::printf("wrote %d seeds under %s\n", count, dir.c_str());
  return 0;
}
