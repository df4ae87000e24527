// ttvla-progress-opencv: a third progress estimator in a process of its own, to show that any
// participant publishing ttvla/progress replaces ttvla-reward (docs/PROGRESS.md). Classical and
// deliberately simple: progress is the accumulated scene motion of the episode,
//   p_t = min(1, sum_{s <= t} mean|gray_s - gray_(s-1)| / motion_full)
// on 80x60 grey frames (OpenCV), so it rises while the arm works and never falls. It knows
// nothing of the task; it is a template for a user's own estimator, not a good reward.
#include <CLI/CLI.hpp>
#include <opencv2/imgproc.hpp>

#include <chrono>

#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/dds/endpoint.h"

int main(int argc, char** argv) {
  using namespace ttvla;
  init_logging("ttvla-progress-opencv");
  double motion_full = 400.0;  // summed mean grey-level change (0..255 per step) that counts as done
  CLI::App app{"ttvla-progress-opencv: accumulated scene motion as task progress (a swap example)"};
  app.add_option("--motion-full", motion_full, "accumulated motion at progress 1")->capture_default_str()
      ->check(CLI::PositiveNumber);
  CLI11_PARSE(app, argc, argv);
  install_shutdown_handlers();
  try {
    dds::Participant participant({.name = "ttvla-progress-opencv"});
    dds::Reader<msg::Observation> observations(participant);
    dds::Writer<msg::Progress> progress(participant);
    spdlog::info("ready on domain {}: estimator opencv-motion", participant.domain_id());
    msg::Observation o;
    cv::Mat rgb, gray, previous;
    uint64_t episode = ~0ull;
    double accumulated = 0;
    while (!shutdown_requested()) {
      if (!observations.take(o, std::chrono::milliseconds(200))) continue;
      const auto received = std::chrono::steady_clock::now();
      cv::Mat frame(static_cast<int>(o.height()), static_cast<int>(o.width()), CV_8UC3, o.pixels().data());
      cv::resize(frame, rgb, cv::Size(80, 60), 0, 0, cv::INTER_AREA);
      cv::cvtColor(rgb, gray, cv::COLOR_RGB2GRAY);
      if (o.episode_id() != episode) episode = o.episode_id(), accumulated = 0, previous.release();
      if (!previous.empty()) accumulated += cv::mean(cv::abs(gray - previous))[0];
      gray.copyTo(previous);
      msg::Progress& p = progress.sample();
      p.episode_id(o.episode_id());
      p.step(o.step());
      p.estimate(static_cast<float>(std::min(1.0, accumulated / motion_full)));
      p.estimator("opencv-motion");
      p.latency_us(static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                             std::chrono::steady_clock::now() - received).count()));
      if (!progress.write(p)) spdlog::warn("episode {} step {}: progress not published", o.episode_id(), o.step());
    }
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  return 0;
}
