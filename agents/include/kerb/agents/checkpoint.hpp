// Versioned binary checkpoints of an agent: the policy (sizes, action bounds, settings, parameters),
// its observation normalizer, named critics, the algorithm's state and, for resuming a run, the
// training state (named 64-bit words: random streams, optimizer moments, counters, the learners'
// episodes in progress). Doubles are stored as their raw IEEE-754 bits, so a round trip is bit-exact.
//
// Format version 3 (versions 1, without the algorithm state, and 2, without the training state, are
// still read). Every integer is an unsigned 64-bit little-endian number (u64) unless marked u8 or
// u32; every real is an IEEE-754 double stored as its 64 bits, little-endian (f64):
//
//   "KERBCKPT"  8 bytes            magic
//   u32         format version     (3)
//   policy:     u64 obs_dim, u64 act_dim, u64 hidden_count, u64 hidden[hidden_count],
//               f64 init_std, f64 std_floor, f64 output_scale,
//               f64 action_low[act_dim], f64 action_high[act_dim],
//               u64 param_count, f64 params[param_count]
//   u8          has_normalizer (0 or 1); if 1:
//               u64 dim, f64 clip, f64 epsilon, u8 frozen, u64 count, f64 mean[dim], f64 m2[dim]
//   u64         critic_count; per critic:
//               u64 name_length, name bytes, u64 state_dim, u64 hidden_count, u64 hidden[hidden_count],
//               f64 output_scale, u64 param_count, f64 params[param_count]
//   u64         state_count (version 2 on); per entry of the algorithm's state:
//               u64 name_length, name bytes, u64 value_count, f64 values[value_count]
//   u64         training_entry_count (version 3); per entry of the training state:
//               u64 name_length, name bytes, u64 word_count, u64 words[word_count]
//   u64         FNV-1a (64-bit) hash of every byte before it
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "kerb/agents/critic.hpp"
#include "kerb/agents/normalizer.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/agents/state_words.hpp"

namespace kerb::agents {

/// Checkpoint format version written by this build (it reads this one and versions 1 and 2).
inline constexpr unsigned kCheckpointFormatVersion = 3;

/// Named vectors of reals: an algorithm's own state (e.g. a Lagrange multiplier) in a checkpoint.
using NamedValues = std::vector<std::pair<std::string, std::vector<double>>>;

/// A critic with the name it is saved under ("value", "risk", ...).
struct NamedCritic {
  std::string name;  ///< identifies the critic in the file (any bytes; unique names are the caller's job)
  Critic critic;     ///< the critic itself
};

/// What a checkpoint holds.
struct Checkpoint {
  GaussianPolicy policy;                        ///< the policy (its settings and bounds included)
  std::optional<RunningNormalizer> normalizer;  ///< the observation normalizer of the policy's inputs, if any
  std::vector<NamedCritic> critics;             ///< value and risk critics, in order
  NamedValues algorithm_state;                  ///< the algorithm's own state (empty for most; version 1: empty)
  NamedWords training_state;  ///< what a resumed run needs besides the above (algorithms::Trainer::checkpoint());
                              ///< empty: not resumable (a policy alone, or versions 1 and 2)
  unsigned format_version = kCheckpointFormatVersion;  ///< the version the file was written in (load_checkpoint())
};

/// Writes `checkpoint` to `path`: first to a temporary file beside it, flushed to disk, then renamed
/// over `path`, so an existing checkpoint is replaced whole or not at all. Throws std::runtime_error
/// naming the file and the reason (a non-finite value, which is never written; an I/O error).
void save_checkpoint(const std::filesystem::path& path, const Checkpoint& checkpoint);

/// Reads a checkpoint written by save_checkpoint(). Throws std::runtime_error naming the file and the
/// problem: missing or unreadable file, wrong magic, unsupported format version, truncated file, sizes
/// that do not fit together, settings out of range, non-finite values, checksum mismatch, trailing bytes.
Checkpoint load_checkpoint(const std::filesystem::path& path);

}  // namespace kerb::agents
