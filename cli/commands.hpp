// The kerb verbs, called by main.cpp after parsing.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "kerb/agents/checkpoint.hpp"
#include "kerb/algorithms/behaviour_cloning.hpp"
#include "kerb/algorithms/registry.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/training/preset.hpp"
#include "kerb/training/run.hpp"
#include "tasks.hpp"

namespace kerb::cli {

using training::load_preset;    // the preset of --config/--task (default: lane keeping) with the overrides
using training::PresetOptions;  // --config, --task and --set, which every verb that reads a preset shares

using tasks::check_schema;  // ConfigError unless the config's schema_version is the one this build reads

/// The preset of `preset`, checked for its schema; with a checkpoint inside a run folder
/// (RUN/checkpoints/X.kerbckpt) and no --config or --task, that run's config.toml.
sim::Config load_config_for(const PresetOptions& preset, const std::string& checkpoint);

using algorithms::read_training_keys;  // every training key checked; returns [train]

using training::format_number;  // a number for a CSV cell: 6 significant digits, "nan" when not finite
using training::write_file;     // a file written through a temporary file and a rename

/// A risk estimate J_risk as printed for a reader: J_risk estimates an expected sum of risks, none
/// negative, so an estimate below 0 (the bootstrapped critic undershooting) shows as 0, never as
/// "-0.009" or "-0.000"; nan stays nan. Files (CSV, JSON) keep the estimate as computed.
double risk_for_display(double estimate);

/// The folder of kerb's Python scripts (KERB_SCRIPTS overrides the build's scripts/).
std::string scripts_dir();

/// The Python interpreter for the figures: KERB_PYTHON, else /usr/bin/python3 (Debian's, which sees
/// python3-matplotlib), else python3 on PATH.
std::string python();

/// `s` quoted for /bin/sh.
std::string shell_quote(const std::string& s);

/// The checkpoint's mean action as a policy (the checkpoint must outlive it).
ObservationPolicy mean_action_policy(const agents::Checkpoint& checkpoint);

/// Options of `kerb train`: the run's (training::RunOptions) and the training videos' camera.
struct TrainOptions : training::RunOptions {
  std::string camera = "chase";  ///< the training videos' camera
};

using training::checkpoint_epoch;   // the epoch of an epoch checkpoint's name epoch_NNNN.kerbckpt, or -1
using training::resume_checkpoint;  // the checkpoint kerb train --resume DIR continues from

/// `kerb train`: trains and writes the run folder. Returns the exit code.
int run_train(const TrainOptions& options);

/// Options of `kerb eval` with a checkpoint.
struct CheckpointEvalOptions {
  PresetOptions preset;
  std::string checkpoint;
  int episodes = 10;
  std::uint64_t seed = 1;
  std::string episodes_csv;  ///< also one row per episode here (intersection); empty: none
};

/// `kerb eval --checkpoint`: evaluates a trained policy's mean action. Returns the exit code.
int run_checkpoint_eval(const CheckpointEvalOptions& options);

/// Options of `kerb inspect`.
struct InspectOptions {
  std::string checkpoint;                 ///< a trained policy
  std::vector<std::string> observations;  ///< each "v1,v2,..." in the task's observation units
};

/// `kerb inspect`: the policy's mean action and std at given observations. Returns the exit code.
int run_inspect(const InspectOptions& options);

/// Options of `kerb render`.
struct RenderOptions {
  PresetOptions preset;
  std::string checkpoint;  ///< a trained policy; empty: the task's baseline controller
  std::string out;         ///< video file (.mp4 or .avi)
  std::string still;       ///< optional PNG of one frame
  std::string camera = "chase";
  int episodes = 1;
  std::uint64_t seed = 1;
  int width = 640, height = 480;
  std::string anti_aliasing = "supersample";  ///< supersample (2 x 2), multisample (4 x) or none
};

/// `kerb render`: an episode video (and still) of a checkpoint or the baseline. Returns the exit code.
int run_render(const RenderOptions& options);

/// Options of `kerb validate`.
struct ValidateOptions {
  PresetOptions preset;
  std::string out;
  std::vector<double> speeds_kmh;  ///< empty: 30, 50, 70, 90
  double tolerance = 0.05;
  bool fit = false;
  std::string checkpoint;  ///< a trained policy for the transfer study (optional)
  int episodes = 20;
  std::uint64_t seed = 1;
  bool plots = true;
  bool force = false;
};

/// `kerb validate`: the fidelity study and the transfer study. Returns the exit code.
int run_validate(const ValidateOptions& options);

/// Options of `kerb clone`.
struct CloneOptions {
  PresetOptions preset;
  std::string out;              ///< folder to write (config.toml, clone.csv, checkpoints/final.kerbckpt)
  int episodes = 200;           ///< episodes per round
  int rounds = 10;              ///< DAgger rounds after the expert's own round (0: plain behaviour cloning)
  algorithms::CloneConfig fit;  ///< the supervised fit after every round
  std::uint64_t seed = 1;       ///< the network's initialization, the rounds' starts, the minibatches
  int eval_episodes = 1000;     ///< evaluation episodes of the final policy (kerb eval's starts)
  std::uint64_t eval_seed = 1;  ///< seed of the evaluation's starts (kerb eval's default)
  bool force = false;           ///< overwrite a folder that already holds a cloned policy
};

/// `kerb clone`: behaviour cloning of the task's baseline controller with DAgger; writes a checkpoint
/// that kerb eval, render and inspect read. Returns the exit code.
int run_clone(const CloneOptions& options);

/// Options of `kerb compare`.
struct CompareOptions {
  PresetOptions preset;  ///< the task's preset and overrides, for every run
  std::vector<std::string> algorithms{"pcpo", "cpo", "ppo"};  ///< --algos
  int seeds = 5;                                              ///< seeds 1..seeds per algorithm
  std::int64_t epochs = -1;                                   ///< -1: the preset's train.epochs
  std::string out;                                            ///< the comparison's folder
  int jobs = 0;                    ///< runs at once (one thread each); 0: all cores
  bool force = false;              ///< train every run again
  bool resume = false;             ///< keep finished runs, train the rest
  bool plots = true;               ///< draw the figures (scripts/plot_compare.py)
  bool video = true;               ///< render the first algorithm's seed-1 final policy
  int final_eval_episodes = 1000;  ///< episodes of each final policy's evaluation (seed 1 on); 0: none
};

/// `kerb compare`: trains every (algorithm, seed) pair and writes curves, summaries, figures and a
/// video. Returns the exit code.
int run_compare(const CompareOptions& options);

}  // namespace kerb::cli
