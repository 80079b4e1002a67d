// The app's own configuration key (train.checkpoint_every) and the list of
// every key kerb reads, by section, as `kerb keys` prints it (docs/config.md is that output).
#pragma once

#include <cstdint>
#include <string>

#include "kerb/sim/config.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/keys.hpp"
#include "kerb/tasks/task.hpp"

namespace kerb::cli {

using tasks::kSchemaVersion;
using tasks::PresetHeader;
using tasks::schema_keys;
using tasks::task_keys;

using algorithms::checkpoint_keys;
using algorithms::CheckpointSettings;

/// When `config` (read by a command) is not a shipped preset: a note naming the keys it left out
/// whose defaults differ from what the shipped preset of its task sets, with both values; empty when
/// there are none. (A preset written from scratch otherwise trains on kerb's defaults unawares.)
std::string defaults_note(const sim::Config& config, const std::string& task);

/// Every configuration key, by section, as Markdown tables: name, default (with no preset), values,
/// unit and meaning.
std::string keys_markdown();

}  // namespace kerb::cli
