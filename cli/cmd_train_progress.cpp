// `ttvla train progress`: the learned progress estimator from `ttvla collect` datasets
// (demonstrations, perturbed and failed rollouts) with the simulator's staged progress as labels.
// Writes OUT (weights, the command and validation summary in the metadata), OUT.log.csv,
// OUT.loss.png and OUT.train.json.
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "commands.h"
#include "demo_data.h"
#include "plot.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/progress/trainer.h"
#include "ttvla/sim/dataset.h"

namespace ttvla::cli {
namespace {

struct TrainProgressOptions {
  std::vector<std::string> data;
  std::string out;
  progress::ProgressTrainConfig train;
  int max_idle_steps = 8;
  int log_every = 25;
};

progress::ProgressData load(const std::vector<std::string>& dirs, int max_idle_steps, size_t* idle_dropped) {
  progress::ProgressData data;
  for_each_demo_episode(
      dirs, max_idle_steps, &data.frame_w, &data.frame_h, &data.instructions, idle_dropped,
      [](const sim::DemoEpisodeInfo&) { return true; },
      [&](const DemoVisit& v) {
        if (!v.episode.has_progress)
          throw std::invalid_argument("--data: " + v.path + " has no progress labels (a version 1 file; collect it again)");
        const int32_t e = static_cast<int32_t>(data.episodes());
        const size_t first = data.size();
        for (size_t t = 0; t < v.episode.steps.size(); ++t) {
          if (!v.keep[t]) continue;
          const sim::DemoStep& s = v.episode.steps[t];
          if (!std::isfinite(s.progress) || s.progress < 0 || s.progress > 1)
            throw std::invalid_argument("--data: " + v.path + ": step " + std::to_string(t) + ": progress label " +
                                        std::to_string(s.progress) + " outside [0, 1]");
          data.frames.insert(data.frames.end(), s.rgb.begin(), s.rgb.end());
          data.labels.push_back(s.progress);
          data.episode.push_back(e);
        }
        if (data.size() == first) return;  // nothing kept of it
        data.episode_first.push_back(first);
        data.instruction.push_back(v.instruction);
      });
  return data;
}

void run(const TrainProgressOptions& o, const std::string& command_line) {
  install_shutdown_handlers();
  const auto t0 = std::chrono::steady_clock::now();
  size_t idle_dropped = 0;
  const progress::ProgressData data = load(o.data, o.max_idle_steps, &idle_dropped);
  std::fprintf(stderr, "loaded %zu frames of %zu episodes (%dx%d, %zu instructions; %zu idle frames left out)\n",
               data.size(), data.episodes(), data.frame_w, data.frame_h, data.instructions.size(), idle_dropped);
  progress::ProgressNet net;
  Rng init_rng = Rng(o.train.seed).fork(1);
  net.init_base(init_rng);
  progress::ProgressTrainer trainer(data, net, o.train);
  std::fprintf(stderr, "training: %zu train frames / %zu val episodes, %d steps (%d per epoch), batch %d, %d threads\n",
               trainer.train_samples(), trainer.val_episodes(), trainer.total_steps(), trainer.steps_per_epoch(),
               o.train.batch, o.train.threads);

  const std::string log_path = o.out + ".log.csv";
  std::ofstream log(log_path);
  log << "step,epoch,lr,split,loss,mae,step_diff_correlation,interval_diff_correlation,grad_norm\n";
  auto log_row = [&](const char* split, const progress::ProgressMetrics& m, double grad_norm) {
    log << trainer.step_index() << "," << double(trainer.step_index()) / trainer.steps_per_epoch() << ","
        << trainer.current_lr() << "," << split << "," << m.loss << "," << m.mae << "," << m.step_diff_correlation
        << "," << m.interval_diff_correlation << "," << grad_norm << "\n";
    log.flush();
  };

  ProgressBar bar("steps", trainer.total_steps());
  PlotSeries train_curve{"train (mean of " + std::to_string(o.log_every) + " steps)", {}, {}, 40, 90, 200};
  PlotSeries val_curve{"validation", {}, {}, 220, 80, 30, true};
  progress::ProgressMetrics window{}, val{};
  int window_n = 0;
  double window_norm = 0;
  bool have_val = false;
  while (trainer.step_index() < trainer.total_steps()) {
    if (shutdown_requested()) throw std::runtime_error("interrupted at step " + std::to_string(trainer.step_index()));
    float norm = 0;
    const progress::ProgressMetrics m = trainer.step(&norm);
    window.loss += m.loss, window.mae += m.mae, window_norm += norm, ++window_n;
    const int step = trainer.step_index();
    const double epoch = double(step) / trainer.steps_per_epoch();
    if (step % o.log_every == 0 || step == trainer.total_steps()) {
      window.loss /= window_n, window.mae /= window_n;
      log_row("train", window, window_norm / window_n);
      train_curve.x.push_back(epoch), train_curve.y.push_back(window.loss);
      char suffix[160];
      std::snprintf(suffix, sizeof suffix, "loss %.4f mae %.3f lr %.1e%s", window.loss, window.mae,
                    trainer.current_lr(),
                    have_val ? (" | val mae " + std::to_string(val.mae).substr(0, 5) + " K-diff r " +
                                std::to_string(val.interval_diff_correlation).substr(0, 4)).c_str()
                             : "");
      bar.update(step, suffix);
      window = {}, window_n = 0, window_norm = 0;
    }
    if ((step % trainer.steps_per_epoch() == 0 || step == trainer.total_steps()) && trainer.val_episodes() > 0) {
      val = trainer.validate();
      have_val = true;
      log_row("val", val, 0);
      val_curve.x.push_back(epoch), val_curve.y.push_back(val.loss);
    }
  }

  const double minutes = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / 60;
  nlohmann::json summary = {{"command", command_line},
                            {"seed", o.train.seed},
                            {"episodes", data.episodes()},
                            {"frames", data.size()},
                            {"idle_frames_left_out", idle_dropped},
                            {"train_frames", trainer.train_samples()},
                            {"val_episodes", trainer.val_episodes()},
                            {"steps", trainer.total_steps()},
                            {"epochs", o.train.epochs},
                            {"batch", o.train.batch},
                            {"lr", o.train.lr},
                            {"threads", o.train.threads},
                            {"wall_minutes", minutes}};
  if (have_val)
    summary["val"] = {{"loss", val.loss},
                      {"mae", val.mae},
                      {"step_diff_correlation", val.step_diff_correlation},
                      {"interval_diff_correlation", val.interval_diff_correlation},
                      {"final_mae_success", val.final_mae_success},
                      {"final_mae_failure", val.final_mae_failure}};
  net.training_summary = summary.dump();
  net.save(o.out);
  summary["model_id"] = net.model_id();
  std::ofstream(o.out + ".train.json") << summary.dump(2) << "\n";

  LinePlot plot;
  plot.title = "progress estimator: binary cross-entropy with the staged progress label";
  plot.x_label = "epoch";
  plot.y_label = "loss";
  plot.series = {train_curve, val_curve};
  plot.save(o.out + ".loss.png");
  std::fprintf(stderr, "wrote %s (model_id %s), %s.loss.png, %s.train.json\n", o.out.c_str(), net.model_id().c_str(),
               o.out.c_str(), o.out.c_str());
  if (have_val)
    std::fprintf(stderr,
                 "validation: loss %.4f, mae %.4f, per-step difference r %.3f, %d-step difference r %.3f, final-frame "
                 "mae %.3f (successes) / %.3f (failures)\n",
                 val.loss, val.mae, val.step_diff_correlation, o.train.reward_interval, val.interval_diff_correlation,
                 val.final_mae_success, val.final_mae_failure);
}

}  // namespace

void add_train_progress_command(CLI::App& train, const std::string& command_line) {
  auto o = std::make_shared<TrainProgressOptions>();
  CLI::App* cmd = train.add_subcommand("progress", "the learned progress estimator (staged progress labels)");
  cmd->add_option("--data", o->data, "dataset folder(s) written by `ttvla collect`")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--out", o->out, "weights file (.safetensors)")->required();
  cmd->add_option("--epochs", o->train.epochs, "passes over the training split")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--batch", o->train.batch, "frames per step")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--lr", o->train.lr, "peak learning rate (AdamW, warm-up then cosine)")->capture_default_str();
  cmd->add_option("--threads", o->train.threads, "data-parallel threads")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--seed", o->train.seed, "initialisation, split, order and augmentation seed")->capture_default_str();
  cmd->add_option("--val-fraction", o->train.val_fraction, "episodes held out for validation")->capture_default_str();
  cmd->add_option("--max-idle-steps", o->max_idle_steps, "frames kept per episode once the expert is done (< 0: all)")
      ->capture_default_str();
  cmd->callback([o, command_line] { run(*o, command_line); });
}

}  // namespace ttvla::cli
