// `ttvla train policy`: behaviour cloning of the compact VLA on `ttvla collect` datasets.
// Loads the demonstrations into memory, trains with policy::BcTrainer on all cores, checkpoints
// to OUT.ckpt (resumable with --resume), and writes OUT (the base weights with the training
// command and summary in the metadata), OUT.log.csv (loss curve), OUT.loss.png and OUT.train.json.
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "commands.h"
#include "demo_data.h"
#include "plot.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/policy/bc.h"
#include "ttvla/sim/dataset.h"

namespace ttvla::cli {
namespace {

struct TrainPolicyOptions {
  std::vector<std::string> data;
  std::string out;
  policy::BcConfig bc;
  int checkpoint_every = 500;
  int log_every = 25;
  bool resume = false;
  bool successful_only = false;
  int max_idle_steps = 8;
  std::string init;  // start from these weights (fine-tuning) instead of a fresh initialisation
};

// Loads the demonstrations. An expert episode is finished in ~30 of its 160 steps and holds still
// afterwards; only the first `max_idle_steps` of those frames are kept (< 0: all), or the
// zero-motion label would be 80% of the data and dominate the policy's mode.
policy::BcData load_demos(const std::vector<std::string>& dirs, bool successful_only, int max_idle_steps,
                          int* episodes_out, size_t* idle_dropped) {
  policy::BcData data;
  int episode_index = 0;
  for_each_demo_episode(
      dirs, max_idle_steps, &data.frame_w, &data.frame_h, &data.instructions, idle_dropped,
      [&](const sim::DemoEpisodeInfo& info) { return !successful_only || info.success; },
      [&](const DemoVisit& v) {
        for (size_t t = 0; t < v.episode.steps.size(); ++t) {
          if (!v.keep[t]) continue;
          const sim::DemoStep& s = v.episode.steps[t];
          data.frames.insert(data.frames.end(), s.rgb.begin(), s.rgb.end());
          data.proprio.push_back(s.proprio);
          data.labels.push_back(s.expert_action);
          data.object_offset_m.push_back({s.object_position_m[0] - s.proprio[0],
                                          s.object_position_m[1] - s.proprio[1],
                                          s.object_position_m[2] - s.proprio[2]});
          data.instruction.push_back(v.instruction);
          data.episode.push_back(episode_index);
        }
        ++episode_index;
      });
  *episodes_out = episode_index;
  return data;
}

void run_train_policy(const TrainPolicyOptions& o, const std::string& command_line) {
  install_shutdown_handlers();
  const std::string ckpt = o.out + ".ckpt";
  if (o.resume && !std::filesystem::exists(ckpt))
    throw std::invalid_argument("--resume: no checkpoint '" + ckpt + "' to resume from");
  const auto t0 = std::chrono::steady_clock::now();
  int episodes = 0;
  size_t idle_dropped = 0;
  const policy::BcData data = load_demos(o.data, o.successful_only, o.max_idle_steps, &episodes, &idle_dropped);
  std::fprintf(stderr, "loaded %zu samples from %d episodes (%dx%d frames, %zu instructions; %zu idle frames left out)\n",
               data.size(), episodes, data.frame_w, data.frame_h, data.instructions.size(), idle_dropped);

  policy::CompactVla model;
  if (o.init.empty()) {
    Rng init_rng = Rng(o.bc.seed).fork(1);
    model.init_base(init_rng);
  } else {
    // Fine-tuning keeps the starting weights' action tokenizer and proprio statistics: its heads'
    // bins mean those values.
    model = policy::CompactVla::load(o.init);
    std::fprintf(stderr, "starting from %s (base_model_id %s)\n", o.init.c_str(), model.base_model_id().c_str());
  }
  policy::BcTrainer trainer(data, model, o.bc, /*fit_statistics=*/o.init.empty());
  if (data.frame_w < model.config().image_w || data.frame_h < model.config().image_h)
    throw std::invalid_argument("--data: frames are " + std::to_string(data.frame_w) + "x" +
                                std::to_string(data.frame_h) + ", smaller than the model's input");
  if (o.resume) {
    trainer.resume(ckpt);
    std::fprintf(stderr, "resumed from %s at step %d\n", ckpt.c_str(), trainer.step_index());
  }
  std::fprintf(stderr, "training: %zu train / %zu val samples, %d steps (%d per epoch), batch %d, %d threads\n",
               trainer.train_samples(), trainer.val_samples(), trainer.total_steps(), trainer.steps_per_epoch(),
               o.bc.batch, o.bc.threads);

  // The CSV log survives resumes: it is appended to and read back for the plot.
  const std::string log_path = o.out + ".log.csv";
  if (!o.resume || !std::filesystem::exists(log_path)) {
    std::ofstream(log_path)
        << "step,epoch,lr,split,loss,token_accuracy,gripper_accuracy,within_2_bins,grad_norm,object_offset_rmse_m\n";
  }
  std::ofstream log(log_path, std::ios::app);
  auto log_row = [&](const char* split, const policy::BcMetrics& m, double grad_norm) {
    log << trainer.step_index() << "," << double(trainer.step_index()) / trainer.steps_per_epoch() << ","
        << trainer.current_lr() << "," << split << "," << m.loss << "," << m.token_accuracy << "," << m.gripper_accuracy
        << "," << m.within_2_bins << "," << grad_norm << "," << m.object_offset_rmse_m << "\n";
    log.flush();
  };

  ProgressBar bar("steps", trainer.total_steps());
  policy::BcMetrics window{}, val{};
  int window_n = 0;
  double window_norm = 0;
  bool have_val = false;
  while (trainer.step_index() < trainer.total_steps()) {
    if (shutdown_requested()) {
      trainer.save_checkpoint(ckpt);
      std::fprintf(stderr, "\ninterrupted: checkpoint at step %d in %s (continue with --resume)\n",
                   trainer.step_index(), ckpt.c_str());
      return;
    }
    float norm = 0;
    const policy::BcMetrics m = trainer.step(&norm);
    window += m;
    window_norm += norm, ++window_n;
    const int step = trainer.step_index();
    if (step % o.log_every == 0 || step == trainer.total_steps()) {
      const double n = window_n;
      window /= n;
      log_row("train", window, window_norm / n);
      char localisation[32] = "";
      if (o.bc.aux_weight > 0)
        std::snprintf(localisation, sizeof localisation, " loc %.1f cm", 100 * window.object_offset_rmse_m);
      char suffix[192];
      std::snprintf(suffix, sizeof suffix, "loss %.3f acc %.3f grip %.3f%s lr %.1e%s", window.loss,
                    window.token_accuracy, window.gripper_accuracy, localisation, trainer.current_lr(),
                    have_val ? (" | val loss " + std::to_string(val.loss).substr(0, 5)).c_str() : "");
      bar.update(step, suffix);
      window = {}, window_n = 0, window_norm = 0;
    }
    if (step % trainer.steps_per_epoch() == 0 || step == trainer.total_steps()) {
      if (trainer.val_samples() > 0) {
        val = trainer.validate();
        have_val = true;
        log_row("val", val, 0);
      }
    }
    if (step % o.checkpoint_every == 0 || step == trainer.total_steps()) trainer.save_checkpoint(ckpt);
  }

  // Final weights: the base model, with how it was made in the metadata (not in its id).
  policy::Safetensors st = model.to_safetensors();
  const double minutes = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / 60;
  nlohmann::json summary = {{"command", command_line},
                            {"seed", o.bc.seed},
                            {"episodes", episodes},
                            {"samples", data.size()},
                            {"idle_frames_left_out", idle_dropped},
                            {"max_idle_steps", o.max_idle_steps},
                            {"train_samples", trainer.train_samples()},
                            {"val_samples", trainer.val_samples()},
                            {"steps", trainer.total_steps()},
                            {"epochs", o.bc.epochs},
                            {"batch", o.bc.batch},
                            {"lr", o.bc.lr},
                            {"aux_weight", o.bc.aux_weight},
                            {"gripper_open_weight", o.bc.gripper_open_weight},
                            {"init", o.init},
                            {"threads", o.bc.threads},
                            {"wall_minutes_this_run", minutes},
                            {"base_model_id", model.base_model_id()}};
  if (have_val)
    summary["val"] = {{"loss", val.loss},
                      {"token_accuracy", val.token_accuracy},
                      {"gripper_accuracy", val.gripper_accuracy},
                      {"within_2_bins", val.within_2_bins},
                      {"object_offset_rmse_m", val.object_offset_rmse_m}};
  st.metadata["training"] = summary.dump();
  policy::save_safetensors(o.out, st);
  std::ofstream(o.out + ".train.json") << summary.dump(2) << "\n";

  // Loss curve from the whole CSV (all resumed segments).
  LinePlot plot;
  plot.title = "behaviour cloning: -log pi(a*|o) per sample (nats, 7 dimensions)";
  plot.x_label = "epoch";
  plot.y_label = "loss";
  plot.log_y = true;
  PlotSeries train{"train (mean of " + std::to_string(o.log_every) + " steps)", {}, {}, 40, 90, 200};
  PlotSeries valid{"validation", {}, {}, 220, 80, 30, true};
  std::ifstream in(log_path);
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string step, epoch, lr, split, loss;
    std::getline(ss, step, ','), std::getline(ss, epoch, ','), std::getline(ss, lr, ','), std::getline(ss, split, ',');
    std::getline(ss, loss, ',');
    PlotSeries& s = split == "val" ? valid : train;
    s.x.push_back(std::stod(epoch));
    s.y.push_back(std::stod(loss));
  }
  plot.series = {train, valid};
  plot.save(o.out + ".loss.png");
  std::fprintf(stderr, "wrote %s (base_model_id %s), %s.loss.png, %s.train.json\n", o.out.c_str(),
               model.base_model_id().c_str(), o.out.c_str(), o.out.c_str());
  if (have_val)
    std::fprintf(stderr,
                 "validation: loss %.4f, token accuracy %.4f, gripper accuracy %.4f, within 2 bins %.4f, "
                 "object offset rmse %.4f m\n",
                 val.loss, val.token_accuracy, val.gripper_accuracy, val.within_2_bins, val.object_offset_rmse_m);
}

}  // namespace

void add_train_command(CLI::App& app, int argc, char** argv) {
  CLI::App* train = app.add_subcommand("train", "train the shipped models from demonstrations");
  train->require_subcommand(1);
  auto o = std::make_shared<TrainPolicyOptions>();
  CLI::App* cmd = train->add_subcommand("policy", "behaviour cloning of the compact VLA");
  cmd->add_option("--data", o->data, "dataset folder(s) written by `ttvla collect`")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--out", o->out, "weights file (.safetensors)")->required();
  cmd->add_option("--epochs", o->bc.epochs, "passes over the training split")->capture_default_str();
  cmd->add_option("--batch", o->bc.batch, "samples per step")->capture_default_str();
  cmd->add_option("--lr", o->bc.lr, "peak learning rate (AdamW, warm-up then cosine)")->capture_default_str();
  cmd->add_option("--weight-decay", o->bc.weight_decay, "AdamW weight decay")->capture_default_str();
  cmd->add_option("--aux-weight", o->bc.aux_weight,
                  "weight of the localisation loss (object offset from the gripper, regressed from fc1; 0: off)")
      ->check(CLI::Range(0.0f, 100.0f))
      ->capture_default_str();
  cmd->add_option("--gripper-open-weight", o->bc.gripper_open_weight,
                  "weight of the gripper's loss where the label is open (above 1: fewer closes where unsure)")
      ->check(CLI::Range(0.01f, 100.0f))
      ->capture_default_str();
  cmd->add_option("--threads", o->bc.threads, "data-parallel threads")->capture_default_str();
  cmd->add_option("--seed", o->bc.seed, "initialisation, split, order and augmentation seed")->capture_default_str();
  cmd->add_option("--val-fraction", o->bc.val_fraction, "episodes held out for validation")->capture_default_str();
  cmd->add_option("--checkpoint-every", o->checkpoint_every, "steps between checkpoints (OUT.ckpt)")->capture_default_str();
  cmd->add_flag("--resume", o->resume, "continue from OUT.ckpt");
  cmd->add_option("--init", o->init, "start from these weights (fine-tuning; keeps their action and proprio statistics)")
      ->check(CLI::ExistingFile);
  cmd->add_flag("--successful-only", o->successful_only, "skip episodes that did not succeed");
  cmd->add_option("--max-idle-steps", o->max_idle_steps, "frames kept per episode once the expert is done (< 0: all)")
      ->capture_default_str();
  std::string command_line = "ttvla";
  for (int i = 1; i < argc; ++i) command_line += std::string(" ") + argv[i];
  cmd->callback([o, command_line] { run_train_policy(*o, command_line); });
  add_train_progress_command(*train, command_line);
}

}  // namespace ttvla::cli
