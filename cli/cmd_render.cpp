// `ttvla render`: a task's first frame as PNG, or an episode of the scripted expert as video.
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <memory>
#include <stdexcept>

#include "commands.h"
#include "ttvla/sim/env.h"

namespace ttvla::cli {
namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

cv::Mat to_bgr(const sim::Env& env) {
  cv::Mat rgb(env.height(), env.width(), CV_8UC3, const_cast<uint8_t*>(env.rgb().data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

struct RenderOptions {
  CellFiles files;
  std::string task = "training";
  uint64_t seed = 0;
  std::string out;
  std::string segmentation_out;
  int steps = sim::kDefaultHorizonSteps;
};

void run_render(const RenderOptions& o) {
  const bool video = ends_with(o.out, ".mp4") || ends_with(o.out, ".avi");
  if (!video && !ends_with(o.out, ".png"))
    throw std::invalid_argument("--out '" + o.out + "': expected a .png (first frame) or .mp4/.avi (episode) file");
  const sim::Catalog catalog = sim::load_catalog(o.files.catalog);
  const sim::TaskSuite suite = sim::TaskSuite::load(o.files.tasks);
  sim::Env env(catalog, suite);
  env.reset(o.task, o.seed);
  if (!o.segmentation_out.empty()) {
    // Ids scaled for viewing: id * 36.
    cv::Mat ids(env.height(), env.width(), CV_8UC1, const_cast<uint8_t*>(env.segmentation().data()));
    cv::Mat view = ids * 36;
    if (!cv::imwrite(o.segmentation_out, view)) throw std::runtime_error("cannot write " + o.segmentation_out);
  }
  if (!video) {
    if (!cv::imwrite(o.out, to_bgr(env))) throw std::runtime_error("cannot write " + o.out);
    std::printf("%s: task %s seed %llu: \"%s\"\n", o.out.c_str(), o.task.c_str(),
                static_cast<unsigned long long>(o.seed), env.instruction().c_str());
    return;
  }
  const int fourcc = ends_with(o.out, ".mp4") ? cv::VideoWriter::fourcc('m', 'p', '4', 'v')
                                              : cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
  cv::VideoWriter writer(o.out, fourcc, 1.0 / sim::kControlDtS, cv::Size(env.width(), env.height()));
  if (!writer.isOpened()) throw std::runtime_error("cannot open a video writer for " + o.out);
  sim::ScriptedExpert expert;
  writer.write(to_bgr(env));
  for (int t = 0; t < o.steps && !env.done(); ++t) {
    env.step(expert.act(env.expert_input()));
    writer.write(to_bgr(env));
  }
  const sim::SuccessCheck check = env.check_success();
  const std::string outcome = check.success ? "success" : "failure: " + check.reason;
  std::printf("%s: task %s seed %llu: \"%s\": %d steps, %s\n", o.out.c_str(), o.task.c_str(),
              static_cast<unsigned long long>(o.seed), env.instruction().c_str(), env.step_index(), outcome.c_str());
}

}  // namespace

void add_render_command(CLI::App& app) {
  auto opts = std::make_shared<RenderOptions>();
  CLI::App* cmd = app.add_subcommand("render", "render a task's first frame (.png) or an expert episode (.mp4)");
  opts->files.add_options(cmd);
  cmd->add_option("--task", opts->task, "task id")->capture_default_str();
  cmd->add_option("--seed", opts->seed, "episode seed")->capture_default_str();
  cmd->add_option("--out", opts->out, "output .png or .mp4")->required();
  cmd->add_option("--segmentation", opts->segmentation_out, "also write the segmentation of the first frame (.png)");
  cmd->add_option("--steps", opts->steps, "video: steps to run")->capture_default_str();
  cmd->callback([opts] { run_render(*opts); });
}

}  // namespace ttvla::cli
