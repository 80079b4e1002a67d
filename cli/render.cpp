// kerb render: episode videos and stills of a checkpoint or of the task's baseline controller.
#include <fmt/format.h>

#include <cctype>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>

#include "commands.hpp"
#include "kerb/agents/checkpoint.hpp"
#include "render_module.hpp"
#include "tasks.hpp"

namespace kerb::cli {

namespace fs = std::filesystem;

namespace {

/// The HUD's name of a checkpoint: inside a run folder the run's algorithm and seed (its run.toml);
/// elsewhere the file's name. Sets `epoch` from the file's name (epoch_NNNN) or, for the final
/// checkpoint, to the run's epochs.
std::string checkpoint_label(const std::string& checkpoint, int run_epochs, int& epoch) {
  const fs::path file = fs::absolute(checkpoint);
  const std::string name = file.filename().string();
  if (const int e = checkpoint_epoch(name); e >= 0) epoch = e;
  const fs::path run_toml = file.parent_path().parent_path() / "run.toml";
  if (!fs::exists(run_toml)) return name;
  std::string algorithm;
  std::int64_t seed = -1;
  try {  // read as kerb train --resume reads it; a damaged run.toml only costs the label
    sim::Config run_info = sim::Config::load(run_toml.string());
    algorithm = run_info.get_string("algorithm", "");
    seed = run_info.get_int("seed", -1, -1, std::numeric_limits<std::int64_t>::max());
  } catch (const std::exception&) {
    return name;
  }
  if (algorithm.empty() || seed < 0) return name;
  if (name == "final.kerbckpt") epoch = run_epochs;
  for (char& c : algorithm) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return fmt::format("{} seed {}{}", algorithm, seed, name == "interrupted.kerbckpt" ? "  interrupted" : "");
}

}  // namespace

int run_render(const RenderOptions& o) {
  // A checkpoint inside a run folder renders on that run's configuration, as kerb eval does.
  sim::Config config = load_config_for(o.preset, o.checkpoint);
  const std::unique_ptr<Task> task = load_task(config);
  const algorithms::TrainerConfig train = read_training_keys(config);
  config.check_all_used();

  const RenderModule& renderer = render_module();
  render::VideoSettings settings;
  settings.camera = renderer.parse_camera(o.camera);
  settings.width = o.width;
  settings.height = o.height;
  if (o.anti_aliasing == "multisample") settings.anti_aliasing = {4, 1};
  if (o.anti_aliasing == "none") settings.anti_aliasing = {1, 1};
  std::unique_ptr<agents::Checkpoint> checkpoint;
  ObservationPolicy policy;
  if (!o.checkpoint.empty()) {
    checkpoint = std::make_unique<agents::Checkpoint>(agents::load_checkpoint(o.checkpoint));
    const auto probe = task->make_env(0, 1);
    if (checkpoint->policy.observation_dim() != static_cast<Eigen::Index>(probe->spec().observation_dim()) ||
        checkpoint->policy.action_dim() != static_cast<Eigen::Index>(probe->spec().action_dim())) {
      throw std::runtime_error(
          fmt::format("checkpoint '{}': its policy does not fit the task {}", o.checkpoint, task->name()));
    }
    policy = mean_action_policy(*checkpoint);
    settings.label = checkpoint_label(o.checkpoint, train.epochs, settings.epoch);
  } else {
    settings.label = "baseline";
  }
  const fs::path parent = fs::path(o.out).parent_path();
  if (!parent.empty() && !fs::is_directory(parent))
    throw render::RenderError(
        fmt::format("--out '{}': the folder '{}' does not exist", o.out, parent.string()));
  const render::RenderSummary r =
      renderer.render_task(*task, policy ? &policy : nullptr, o.episodes, o.seed, settings, o.out, o.still);
  fmt::print(
      "kerb render: {} | {} | {} episode(s), {} steps, {} frames {} x {} ({}) "
      "in {:.2f} s ({:.0f} frames/s)\n",
      task->name(), settings.label, o.episodes, r.steps, r.frames, o.width, o.height, r.codec, r.seconds,
      static_cast<double>(r.frames) / r.seconds);
  fmt::print("  wrote {}{}\n", r.path, o.still.empty() ? "" : fmt::format(" and {}", o.still));
  if (r.path != o.out) fmt::print("  (H.264 and MPEG-4 writers did not open; wrote Motion JPEG instead)\n");
  return 0;
}

}  // namespace kerb::cli
