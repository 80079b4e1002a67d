// The configuration of a run: a preset (a shipped one by name, or a file) with `--set KEY=VALUE`
// overrides, as every verb of the CLI and the Python module's kerb.train read it.
#pragma once

#include <string>
#include <vector>

#include "kerb/sim/config.hpp"

namespace kerb::training {

/// Where a configuration comes from: a preset file or a shipped preset, and overrides.
struct PresetOptions {
  std::string config_path;             ///< --config: a preset file
  std::string task;                    ///< --task: a shipped preset's name (shorthand for its file)
  std::vector<std::string> overrides;  ///< --set KEY=VALUE, applied in order
};

/// Loads the preset named by `options` (with neither a file nor a task: `default_path`, else the lane
/// keeping preset) and applies the overrides. Throws sim::ConfigError for both a file and a task, a
/// preset that does not load, or a bad override (naming it).
sim::Config load_preset(const PresetOptions& options, const std::string& default_path = "");

/// When `config` (read by a command) is not a shipped preset: a note naming the keys it left out
/// whose defaults differ from what the shipped preset of `task` sets, with both values; empty when
/// there are none. (A preset written from scratch otherwise trains on kerb's defaults unawares.)
std::string defaults_note(const sim::Config& config, const std::string& task);

}  // namespace kerb::training
