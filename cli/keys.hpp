// The app's own configuration keys (task, schema_version, train.checkpoint_every) and the list of
// every key kerb reads, by section, as `kerb keys` prints it (docs/config.md is that output).
#pragma once

#include <cstdint>
#include <string>

#include "kerb/sim/config.hpp"
#include "kerb/sim/keys.hpp"

namespace kerb::cli {

/// The preset format this kerb reads (schema_version).
inline constexpr std::int64_t kSchemaVersion = 1;

/// The keys every preset may hold whatever its task.
struct PresetHeader {
  std::string task = "lane_keeping";         ///< which task the preset configures
  std::int64_t schema_version = kSchemaVersion;  ///< the preset format the file follows
};

/// The task key (task).
const sim::KeyTable<PresetHeader>& task_keys();
/// The preset format key (schema_version).
const sim::KeyTable<PresetHeader>& schema_keys();

/// How often kerb train writes a checkpoint.
struct CheckpointSettings {
  int every = 10;  ///< epochs between checkpoints (0: only the final one and an interruption's)
};

/// The checkpoint key (train.checkpoint_every).
const sim::KeyTable<CheckpointSettings>& checkpoint_keys();

/// When `config` (read by a command) is not a shipped preset: a note naming the keys it left out
/// whose defaults differ from what the shipped preset of its task sets, with both values; empty when
/// there are none. (A preset written from scratch otherwise trains on kerb's defaults unawares.)
std::string defaults_note(const sim::Config& config, const std::string& task);

/// Every configuration key, by section, as Markdown tables: name, default (with no preset), values,
/// unit and meaning.
std::string keys_markdown();

}  // namespace kerb::cli
