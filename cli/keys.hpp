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

/// Every configuration key, by section, as Markdown tables: name, default (with no preset), values,
/// unit and meaning.
std::string keys_markdown();

}  // namespace kerb::cli
