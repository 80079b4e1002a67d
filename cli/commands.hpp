// The kerb verbs, called by main.cpp after parsing.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "kerb/sim/config.hpp"

namespace kerb::cli {

/// Options every verb that reads a preset shares.
struct PresetOptions {
  std::string config_path;             ///< --config
  std::string task;                    ///< --task (shorthand for the task's preset)
  std::vector<std::string> overrides;  ///< --set key=value, in order
};

/// Loads the preset named by --config/--task (default: lane keeping) and applies the overrides.
sim::Config load_preset(const PresetOptions& options, const std::string& default_path = "");

/// Options of `kerb train`.
struct TrainOptions {
  PresetOptions preset;
  std::string algo = "ppo";
  std::string out;
  std::int64_t seed = -1;    ///< -1: the preset's train.seed
  std::int64_t epochs = -1;  ///< -1: the preset's train.epochs
  int threads = 0;           ///< 0: all cores
  bool force = false;        ///< write into a run folder that already holds a run
};

/// `kerb train`: trains and writes the run folder. Returns the exit code.
int run_train(const TrainOptions& options);

/// Options of `kerb eval` with a checkpoint.
struct CheckpointEvalOptions {
  PresetOptions preset;
  std::string checkpoint;
  int episodes = 10;
  std::uint64_t seed = 1;
};

/// `kerb eval --checkpoint`: evaluates a trained policy's mean action. Returns the exit code.
int run_checkpoint_eval(const CheckpointEvalOptions& options);

}  // namespace kerb::cli
