// A training run and its folder, as `kerb train` and the Python module's kerb.train run it: the
// preset and its overrides, the task, the trainer, and the folder it writes:
//   config.toml                 the fully resolved configuration (defaults included)
//   run.toml                    the build, the threads, the algorithm, the task, the seed, the start
//   progress.csv                one row per epoch (algorithms::progress_columns)
//   iterations.csv              one row per policy update with the algorithm's diagnostics
//   checkpoints/epoch_NNNN.kerbckpt  every train.checkpoint_every epochs
//   checkpoints/final.kerbckpt  the delivered policy, at the end
//   checkpoints/interrupted.kerbckpt and INCOMPLETE   after a stop, until the run is resumed to its end
//   videos/epoch_NNNN.mp4       when the caller renders videos (RunOptions::video_every)
// What is the caller's stays the caller's: printing, rendering, where the stop request comes from.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "kerb/algorithms/trainer.hpp"
#include "kerb/tasks/task.hpp"
#include "kerb/training/preset.hpp"

namespace kerb::training {

/// What a run is: `kerb train`'s options less the CLI's own.
struct RunOptions {
  PresetOptions preset;      ///< the preset and its overrides (a new run only)
  std::string algo = "ppo";  ///< the algorithm (algorithms::algorithm_names())
  std::string out;           ///< a new run's folder (exactly one of `out` and `resume`)
  std::int64_t seed = -1;    ///< train.seed; -1: the preset's
  std::int64_t epochs = -1;  ///< train.epochs; -1: the preset's
  int threads = 0;           ///< 0: all cores (results do not depend on it)
  bool force = false;        ///< write into a folder that already holds a run (its outputs go)
  int video_every = 0;       ///< every K epochs (and the last) RunHooks::render_video; 0: none
  std::string init_policy;   ///< a checkpoint whose policy parameters replace the initialization
  std::string resume;        ///< continue the run in this folder (its config.toml and run.toml)
  /// The ranks that train this run together (kerb train under mpirun; Trainer::set_collective): every
  /// rank calls train_run() with the same options, rank 0 writes the folder and calls the hooks (stop_flag
  /// and poll on every rank). nullptr: this process alone.
  const agents::Collective* collective = nullptr;
};

/// The largest seed a run takes: a preset's train.seed is a TOML integer, signed 64-bit.
inline constexpr std::int64_t kMaxSeed = std::numeric_limits<std::int64_t>::max();
/// The most epochs a run takes (RunOptions::epochs).
inline constexpr std::int64_t kMaxEpochs = 1000000;
/// The most threads a run takes (RunOptions::threads).
inline constexpr int kMaxThreads = 1024;

/// kerb train's refusal of a seed given as `text`: "'TEXT' is not a seed: give an integer from 0 to ...".
std::string not_a_seed(const std::string& text);

/// kerb train's refusal of a number given as `text` outside [min, max]: "Value TEXT not in range MIN to MAX".
std::string not_in_range(const std::string& text, std::int64_t min, std::int64_t max);

/// Throws sim::ConfigError with kerb train's message (as its command line refuses the same value) for
/// an algorithm it does not know, a seed below -1 or an epoch count out of [1, kMaxEpochs] (-1 for
/// both: the preset's) in a new run, or threads out of [0, kMaxThreads].
void check_run_options(const RunOptions& options);

/// One finished epoch, for RunHooks::on_epoch.
struct EpochReport {
  const algorithms::EpochStats& stats;                     ///< the epoch's row of progress.csv
  const std::vector<algorithms::ProgressColumn>& columns;  ///< progress.csv's columns
  const algorithms::Trainer& trainer;                      ///< the trainer, between two updates
  double elapsed_s;                                        ///< wall time since this call's training began, s
  int epochs_before;                                       ///< epochs done before this call (a resumed run's)
};

/// A video to render at an epoch, for RunHooks::render_video.
struct VideoRequest {
  const tasks::Task& task;             ///< the run's task
  const algorithms::Trainer& trainer;  ///< the trainer (its checkpoint(), learners and seed)
  const std::string& algorithm;        ///< the run's algorithm, for the video's label
  int epoch;                           ///< the epoch just finished
  const std::filesystem::path& path;   ///< where the video goes: DIR/videos/epoch_NNNN.mp4
};

/// What the caller does around a run. Every hook is called on the thread that called train_run().
struct RunHooks {
  /// A line saying what the run does (its settings, a resume, the end, a stop); `kerb train` prints it.
  std::function<void(const std::string& line)> say;
  /// A note on the configuration (keys of a preset written from scratch that take kerb's defaults);
  /// `kerb train` prints it to stderr.
  std::function<void(const std::string& line)> note;
  /// After every epoch, once its row is in progress.csv and before its checkpoint.
  std::function<void(const EpochReport& epoch)> on_epoch;
  /// Renders VideoRequest::path; needed when RunOptions::video_every > 0.
  std::function<void(const VideoRequest& video)> render_video;
  /// Once raised, the run stops at the next iteration boundary (read once per iteration) and keeps
  /// what it trained (checkpoints/interrupted.kerbckpt, INCOMPLETE); nullptr: never stops early.
  const std::atomic<bool>* stop_flag = nullptr;
  /// Called once before the first policy update and once after each, e.g. to look for a stop request
  /// and raise the stop flag.
  std::function<void()> poll;
  /// What stopped the run, for the messages ("SIGINT"); empty function: "a stop request".
  std::function<std::string()> stop_cause;
};

/// How a run ended (train_run() returns only when it finished or was stopped).
struct RunResult {
  std::filesystem::path dir;         ///< the run folder
  std::filesystem::path checkpoint;  ///< checkpoints/final.kerbckpt, or interrupted.kerbckpt after a stop
  bool stopped = false;              ///< stopped at the stop flag before its last epoch
  std::string cause;                 ///< what stopped it (RunHooks::stop_cause), empty if it finished
  int epochs = 0;                    ///< the run's epochs (train.epochs)
  int epochs_done = 0;               ///< epochs complete (progress.csv's rows)
  std::int64_t iterations_done = 0;  ///< policy updates (iterations.csv's rows)
  std::optional<algorithms::EpochStats> last_epoch;  ///< the last epoch this call trained, if any
  std::vector<algorithms::ProgressColumn> columns;   ///< progress.csv's columns
  std::string message;                               ///< the last line said: the run's end or its stop
};

/// The error for a run folder that already holds a run (a new run without `force`).
class RunFolderError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The error every rank of a run (RunOptions::collective) throws when one of them could not set the run
/// up: the first failing rank's message, `silent` on every rank but 0 (rank 0 reports it).
class RankError : public std::runtime_error {
 public:
  /// The failing rank's message; `silent`: leave the report to rank 0.
  RankError(const std::string& message, bool silent) : std::runtime_error(message), silent_(silent) {}
  /// Whether rank 0 reports the error (this rank need not).
  bool silent() const { return silent_; }

 private:
  bool silent_;
};

/// Trains the run of `options` and writes its folder, as `kerb train` does: a new run into
/// `options.out`, refused if the folder holds one (progress.csv) unless `options.force`; or, with
/// `options.resume`, the run in that folder from its latest checkpoint (resume_checkpoint()), with
/// its own configuration and algorithm, to the bit as if it had not stopped. Holds the folder's lock
/// (FolderLock) while it writes. Throws sim::ConfigError for a bad preset, key, value or algorithm
/// (naming it), RunFolderError for a folder that holds a run, std::runtime_error for anything else
/// that stops it before or while it trains (what was written stays).
RunResult train_run(const RunOptions& options, const RunHooks& hooks = {});

/// The epoch of an epoch checkpoint's file name epoch_NNNN.kerbckpt (up to 9 digits), or -1 for any
/// other file name.
int checkpoint_epoch(const std::string& filename);

/// The checkpoint a resumed run continues from: the later (in policy updates) of DIR's
/// highest-numbered epoch checkpoint and its interruption checkpoint. Throws std::runtime_error saying
/// why there is none: no run in DIR, the run finished (checkpoints/final.kerbckpt), no checkpoint, or
/// only checkpoints without a training state (format versions 1 and 2); a checkpoint that does not
/// load (e.g. a checksum mismatch) names its file.
std::filesystem::path resume_checkpoint(const std::filesystem::path& dir);

/// Writes `text` to `path` through a temporary file and a rename (never a half-written file).
void write_file(const std::filesystem::path& path, const std::string& text);

/// A number for a CSV cell: 6 significant digits, "nan" when not finite.
std::string format_number(double value);

/// The build that made this kerb, as run.toml records it.
struct BuildInfo {
  std::string kerb_version;  ///< the project's version
  std::string git_commit;    ///< the source tree's commit at build time ("-dirty" with changes)
  std::string compiler;      ///< compiler and version
  std::string build_type;    ///< CMAKE_BUILD_TYPE
  std::string cxx_flags;     ///< the compiler flags that change results (instruction set, optimization)
};

/// This build's BuildInfo.
const BuildInfo& build_info();

}  // namespace kerb::training
