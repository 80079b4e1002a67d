// kerb: the command-line entry point. Verbs: eval, train, compare, clone, inspect, render, validate, help.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <charconv>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "commands.hpp"
#include "guidance.hpp"
#include "keys.hpp"
#include "kerb/algorithms/registry.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/mpi/world.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/lane_keeping.hpp"
#include "kerb/sim/road.hpp"
#include "kerb/training/run.hpp"
#include "tasks.hpp"

namespace {

using kerb::cli::PresetOptions;
using kerb::sim::Config;

// Every verb's seeds range up to what kerb train's can be: a preset's train.seed is a TOML integer,
// signed 64-bit.
constexpr auto kMaxSeed = static_cast<std::uint64_t>(kerb::training::kMaxSeed);

// A seed, checked on the text before CLI11 converts it: a decimal integer from 0 to kMaxSeed. (CLI11's
// conversion would wrap "-1" to 2^64 - 1 and saturate anything past the type's range.)
CLI::Validator seed_text() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        std::uint64_t value = 0;
        const char* end = text.data() + text.size();
        const auto [stop, error] = std::from_chars(text.data(), end, value);
        if (text.empty() || error != std::errc() || stop != end || value > kMaxSeed) {
          return kerb::training::not_a_seed(text);
        }
        return {};
      },
      fmt::format("INT in [0 - {}]", kMaxSeed));
}

// A path that must not be empty (an empty --out would write into the current directory).
const CLI::Validator kNonEmptyPath(
    [](std::string& text) -> std::string { return text.empty() ? "the path must not be empty" : ""; },
    "PATH");

// --seed, of the same type and range in every verb (whatever the variable's type).
template <typename Seed>
CLI::Option* add_seed_option(CLI::App& cmd, Seed& seed, const std::string& description) {
  return cmd.add_option("--seed", seed, description)->check(seed_text())->type_name("INT");
}

// --config, --task (offering `presets`: the shipped presets the verb runs) and --set.
void add_preset_options(CLI::App& cmd, PresetOptions& o,
                        const std::vector<std::string>& presets = kerb::cli::preset_names()) {
  cmd.add_option("--config", o.config_path,
                 "Preset TOML file (default: the task's preset under assets/presets)")
      ->type_name("FILE");
  cmd.add_option("--task", o.task, "Shipped preset; shorthand for --config <assets>/presets/NAME.toml")
      ->check(CLI::IsMember(presets))
      ->type_name("NAME");
  cmd.add_option("--set", o.overrides, "Override a preset key, e.g. --set env.speed_kmh=60 (repeatable)")
      ->type_name("KEY=VALUE");
}

int run_eval(const PresetOptions& preset, const std::string& controller, int episodes, std::uint64_t seed,
             const std::string& episodes_csv) {
  Config config = kerb::cli::load_config_for(preset, "");
  const std::unique_ptr<kerb::cli::Task> task = kerb::cli::load_task(config);
  kerb::cli::read_training_keys(config);  // part of every preset: read so that each one is checked
  config.check_all_used();
  kerb::cli::print_controller(*task, controller, episodes, seed, episodes_csv);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // Under mpirun this process is one rank of the world (kerb compare spreads its runs over the ranks);
  // otherwise MPI is never initialized.
  const kerb::mpi::Session mpi_session(argc, argv);
  // The command as typed (build/release/kerb, ./kerb, kerb on the PATH): the help's examples are
  // commands to copy.
  const std::string program = argc > 0 ? argv[0] : "kerb";
  auto example = [&program](const std::string& args) { return "  " + program + " " + args + "\n"; };
  const std::string trained = "runs/pcpo/checkpoints/final.kerbckpt";
  // The examples that read a trained policy read the one kerb train's example writes.
  const std::string trained_note =
      fmt::format("the policy that kerb train's example writes (`{} help train`)", program);

  CLI::App app{"kerb: safe reinforcement learning for autonomous driving (PCPO, CPO, PPO)"};
  app.formatter(std::make_shared<kerb::cli::HelpFormatter>());  // before the verbs: they inherit it
  app.require_subcommand(0, 1);  // none: the list of verbs (kerb alone is a call for help)
  app.set_version_flag("--version", "kerb 0.1.0");
  // The list of verbs ends with the main job and a first run (the footer is set after the verbs).
  const std::string overview_footer =
      "The main job, the paper's lane-keeping comparison of PCPO, CPO and PPO over 5 seeds (about a "
      "minute on 2 cores); it ends by saying where its figures, summary and video are:\n" +
      example("compare --task lane_keeping --algos pcpo,cpo,ppo --seeds 5 --out runs/compare") +
      "\nA first training run, then its policy's evaluation:\n" +
      example("train --task lane_keeping --algo pcpo --out runs/pcpo") +
      example("eval --checkpoint " + trained + " --episodes 1000") +
      fmt::format(
          "\n`{0} help VERB` (or `{0} VERB --help`) prints a verb's options and an example. --task NAME "
          "picks a shipped preset: {1}.",
          program, CLI::detail::join(kerb::cli::preset_names(), ", "));

  PresetOptions eval_preset;
  std::string controller = "baseline";
  std::string checkpoint;
  int episodes = 10;
  std::uint64_t seed = 1;
  CLI::App* eval = app.add_subcommand("eval", "Evaluate a controller or a trained checkpoint on a task");
  eval->footer("Examples:\n" + example("eval --controller baseline --episodes 100") +
               example("eval --task intersection --controller optimum --episodes 100") + "With " +
               trained_note + ":\n" + example("eval --checkpoint " + trained + " --episodes 1000"));
  add_preset_options(*eval, eval_preset);
  eval->add_option("--controller", controller,
                   "Controller to evaluate: baseline (every task); optimum (intersection: the best "
                   "collision-free plan of each start)")
      ->check(CLI::IsMember({"baseline", "optimum"}))
      ->type_name("NAME")
      ->capture_default_str();
  eval->add_option("--checkpoint", checkpoint,
                   "A trained policy (kerb train's checkpoints/*.kerbckpt), mean action")
      ->type_name("FILE");
  eval->add_option("--episodes", episodes, "Number of evaluation episodes")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  add_seed_option(*eval, seed, "Seed of the episodes' random starts")->capture_default_str();
  std::string episodes_csv;
  eval->add_option("--episodes-csv", episodes_csv,
                   "Also write one row per episode (its start and how it ended) to this CSV (intersection)")
      ->type_name("FILE");

  kerb::cli::TrainOptions train;
  CLI::App* train_cmd =
      app.add_subcommand("train", "Train a policy; writes a run folder (config, progress, checkpoints)");
  train_cmd->footer(
      "It prints one line per epoch. Ctrl-C stops it at the next policy update and keeps what it trained; "
      "--resume DIR continues it.\n\nExample, the paper's Parallel CPO on lane keeping:\n" +
      example("train --task lane_keeping --algo pcpo --out runs/pcpo"));
  add_preset_options(*train_cmd, train.preset);
  train_cmd->add_option("--algo", train.algo, "Algorithm: " + kerb::algorithms::algorithm_list())
      ->check(CLI::IsMember(kerb::algorithms::algorithm_names()))
      ->type_name("NAME")
      ->capture_default_str();
  add_seed_option(*train_cmd, train.seed, "Seed of the run (default: the preset's train.seed)");
  train_cmd->add_option("--epochs", train.epochs, "Epochs (default: the preset's train.epochs)")
      ->check(CLI::Range(std::int64_t{1}, kerb::training::kMaxEpochs));
  train_cmd->add_option("--out", train.out, "Run folder to write (or --resume one)")->check(kNonEmptyPath);
  train_cmd
      ->add_option("--resume", train.resume,
                   "Continue the interrupted run in this folder from its last checkpoint, with its own "
                   "config.toml and algorithm (only --threads and the video options may be given)")
      ->check(kNonEmptyPath);
  train_cmd
      ->add_option("--threads", train.threads,
                   "Threads (default: all cores; under mpirun: per rank, default 1); results do not depend on it")
      ->check(CLI::Range(1, kerb::training::kMaxThreads));
  train_cmd->add_flag("--force", train.force, "Overwrite a run folder that already holds a run");
  train_cmd
      ->add_option(
          "--video-every", train.video_every,
          "Every K epochs (and at the end) write DIR/videos/epoch_NNNN.mp4: all learners side by side")
      ->check(CLI::Range(0, 1000000));
  train_cmd
      ->add_option("--init-policy", train.init_policy,
                   "Start from this checkpoint's policy (e.g. kerb clone's) instead of a random one")
      ->type_name("FILE");
  train_cmd->add_option("--video-camera", train.camera, "Camera of the training videos")
      ->check(CLI::IsMember({"chase", "top", "overview"}))
      ->type_name("NAME")
      ->capture_default_str();

  kerb::cli::CompareOptions compare;
  CLI::App* compare_cmd =
      app.add_subcommand("compare", "Train every (algorithm, seed) pair and compare them: the main job");
  compare_cmd->footer(
      "Each run is its own kerb train process with one thread, as many at once as there are cores. Then it "
      "writes the learning curves over seeds (curves.csv), every final policy's evaluation on many episodes "
      "(final_eval.csv), the summaries (summary.md, summary.json), the figures (figures/) and a video of the "
      "first algorithm's final policy. An interrupted comparison continues with --resume.\n\n"
      "Example, the main job: the paper's lane-keeping comparison (about a minute on 2 cores):\n" +
      example("compare --task lane_keeping --algos pcpo,cpo,ppo --seeds 5 --out runs/compare"));
  add_preset_options(*compare_cmd, compare.preset);
  compare_cmd
      ->add_option("--algos", compare.algorithms,
                   "Algorithms, comma-separated: " + kerb::algorithms::algorithm_list())
      ->delimiter(',')
      ->check(CLI::IsMember(kerb::algorithms::algorithm_names()))
      ->type_name("NAME")
      ->capture_default_str();
  compare_cmd->add_option("--seeds", compare.seeds, "Seeds per algorithm: seeds 1 to N")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  compare_cmd->add_option("--epochs", compare.epochs, "Epochs per run (default: the preset's train.epochs)")
      ->check(CLI::Range(std::int64_t{1}, kerb::training::kMaxEpochs));
  compare_cmd->add_option("--out", compare.out, "Folder of the comparison")->required()->check(kNonEmptyPath);
  compare_cmd->add_option("--jobs", compare.jobs, "Runs at once, one thread each (default: all cores; under mpirun: per rank, default 1)")
      ->check(CLI::Range(1, 1024));
  CLI::Option* resume = compare_cmd->add_flag("--resume", compare.resume,
                                              "Keep the finished runs of an interrupted comparison");
  compare_cmd->add_flag("--force", compare.force, "Train every run again in a folder that holds a comparison")
      ->excludes(resume);
  bool compare_no_plots = false, compare_no_video = false;
  compare_cmd->add_flag("--no-plots", compare_no_plots, "Write the tables only (no matplotlib)");
  compare_cmd->add_flag("--no-video", compare_no_video, "No video of the final policy");
  compare_cmd
      ->add_option("--final-eval-episodes", compare.final_eval_episodes,
                   "Evaluate every run's final policy on N episodes, starts from seed 1 as kerb eval's "
                   "(DIR/final_eval.csv, the summaries); 0: skip")
      ->check(CLI::Range(0, 100000000))
      ->capture_default_str();

  kerb::cli::CloneOptions clone;
  CLI::App* clone_cmd =
      app.add_subcommand("clone", "Fit a policy to the task's baseline controller (behaviour cloning)");
  clone_cmd->footer(
      "A supervised fit of the mean action, with DAgger rounds in which the fitted policy drives and the "
      "controller labels the states it visits; then the policy is evaluated. It writes "
      "DIR/checkpoints/final.kerbckpt, which eval, render, inspect and train --init-policy read.\n\n"
      "Example:\n" +
      example("clone --task intersection --out runs/clone"));
  add_preset_options(*clone_cmd, clone.preset);
  clone_cmd->add_option("--out", clone.out, "Folder to write")->required()->check(kNonEmptyPath);
  clone_cmd->add_option("--episodes", clone.episodes, "Episodes per round")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  clone_cmd
      ->add_option("--rounds", clone.rounds,
                   "DAgger rounds after the baseline's own (the fitted policy drives, the baseline labels); "
                   "0: plain behaviour cloning")
      ->check(CLI::Range(0, 10000))
      ->capture_default_str();
  clone_cmd->add_option("--fit-epochs", clone.fit.epochs, "Passes of Adam over all samples after each round")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  clone_cmd->add_option("--learning-rate", clone.fit.learning_rate, "Adam's step size")
      ->check(CLI::Range(1e-9, 1.0))
      ->capture_default_str();
  add_seed_option(*clone_cmd, clone.seed, "Seed of the network, the rounds' starts and the minibatches")
      ->capture_default_str();
  clone_cmd->add_option("--eval-episodes", clone.eval_episodes, "Evaluation episodes of the final policy")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  clone_cmd->add_flag("--force", clone.force, "Overwrite a folder that already holds a cloned policy");

  kerb::cli::InspectOptions inspect;
  CLI::App* inspect_cmd =
      app.add_subcommand("inspect", "Print a trained policy's mean action and std at given observations");
  inspect_cmd->footer(
      "Example, with " + trained_note + ":\n" +
      example("inspect --checkpoint " + trained + " --observation 0.3,0 --observation -0.3,0"));
  inspect_cmd->add_option("--checkpoint", inspect.checkpoint, "A trained policy (checkpoints/*.kerbckpt)")
      ->required()
      ->type_name("FILE");
  inspect_cmd
      ->add_option(
          "--observation", inspect.observations,
          "An observation, comma-separated in the task's units (lane keeping: d m, heading error rad); "
          "repeatable")
      ->required()
      ->type_name("V1,V2,...");

  kerb::cli::RenderOptions render;
  CLI::App* render_cmd =
      app.add_subcommand("render", "Render episodes of a checkpoint or the baseline to a video, headless");
  render_cmd->footer(
      "Examples: the task's baseline controller, then " + trained_note + ":\n" +
      example("render --task intersection --camera overview --out runs/intersection.mp4") +
      example("render --checkpoint " + trained + " --out runs/pcpo.mp4 --still runs/pcpo.png"));
  add_preset_options(*render_cmd, render.preset);
  render_cmd
      ->add_option("--checkpoint", render.checkpoint,
                   "A trained policy (default: the task's baseline controller)")
      ->type_name("FILE");
  render_cmd->add_option("--out", render.out, "Video file, .mp4 (H.264) or .avi (Motion JPEG)")
      ->required()
      ->check(kNonEmptyPath);
  render_cmd->add_option("--still", render.still, "Also write one frame as a PNG")->type_name("FILE");
  render_cmd->add_option("--camera", render.camera, "Camera")
      ->check(CLI::IsMember({"chase", "top", "overview"}))
      ->type_name("NAME")
      ->capture_default_str();
  render_cmd->add_option("--episodes", render.episodes, "Episodes, one after the other")
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();
  add_seed_option(*render_cmd, render.seed, "Seed of the episodes' starts")->capture_default_str();
  render_cmd->add_option("--width", render.width, "Frame width, pixels")
      ->check(CLI::Range(16, 8192))
      ->capture_default_str();
  render_cmd->add_option("--height", render.height, "Frame height, pixels")
      ->check(CLI::Range(16, 8192))
      ->capture_default_str();
  render_cmd
      ->add_option("--anti-aliasing", render.anti_aliasing,
                   "supersample (2 x 2), multisample (4 x, slow on llvmpipe) or none")
      ->check(CLI::IsMember({"supersample", "multisample", "none"}))
      ->type_name("NAME")
      ->capture_default_str();

  kerb::cli::ValidateOptions validate;
  CLI::App* validate_cmd =
      app.add_subcommand("validate", "Fidelity study: the bicycle model against the Bullet physics car");
  validate_cmd->footer(
      "Lane keeping's bicycle model against the Bullet car with slip and stock tyres, over step steer, sine "
      "steer, constant radius and the ISO 3888-1 double lane change: tables, time series and plots. With "
      "--checkpoint, also the transfer study: the policy in the bicycle and both Bullet worlds.\n\n"
      "Example:\n" +
      example("validate --out runs/validate"));
  add_preset_options(*validate_cmd, validate.preset, kerb::cli::preset_names("lane_keeping"));
  validate_cmd->add_option("--out", validate.out, "Folder to write")->required()->check(kNonEmptyPath);
  validate_cmd->add_option("--speeds", validate.speeds_kmh, "Speeds, km/h (default 30,50,70,90)")
      ->delimiter(',')
      ->check(CLI::Range(5.0, 250.0));
  validate_cmd
      ->add_option("--tolerance", validate.tolerance, "Stated error of the steady yaw-rate gain (share)")
      ->check(CLI::Range(1e-4, 1.0))
      ->capture_default_str();
  validate_cmd->add_flag(
      "--fit", validate.fit,
      "Fit the bicycle's cornering stiffnesses to the slip-tyre runs and report the fit's error");
  validate_cmd
      ->add_option("--checkpoint", validate.checkpoint,
                   "Transfer study: evaluate this trained policy in the bicycle and both Bullet worlds")
      ->type_name("FILE");
  validate_cmd->add_option("--episodes", validate.episodes, "Episodes per world in the transfer study")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  add_seed_option(*validate_cmd, validate.seed, "Seed of the transfer study's starts")->capture_default_str();
  bool no_plots = false;
  validate_cmd->add_flag("--no-plots", no_plots, "Write the tables only (no matplotlib)");
  validate_cmd->add_flag("--force", validate.force, "Overwrite a folder that already holds a validation");

  CLI::App* keys_cmd = app.add_subcommand("keys", "List every configuration key: default, values, unit, meaning");
  keys_cmd->footer("The keys a preset may set and --set may override, as Markdown tables (docs/config.md).\n\n"
                   "Example:\n" +
                   example("keys"));

  std::string help_verb;
  CLI::App* help_cmd = app.add_subcommand("help", "List the verbs, or print a verb's options: help VERB");
  help_cmd->add_option("VERB", help_verb, "The verb whose options and example to print")->type_name("");
  for (CLI::App* verb : app.get_subcommands({})) verb->group("Verbs");
  app.footer(overview_footer);  // after the verbs, which would inherit it

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0; every usage error exits 2, like every other bad input.
    if (e.get_exit_code() == 0) return app.exit(e);
    return kerb::cli::report_usage_error(app, e, program, std::cerr);
  }
  // kerb alone and kerb help: the list of verbs; kerb help VERB: the verb's own help.
  if (help_cmd->parsed() || app.get_subcommands().empty()) {
    if (help_verb.empty()) {
      std::cout << app.get_formatter()->make_help(&app, app.get_name(), CLI::AppFormatMode::Normal);
      return 0;
    }
    for (const CLI::App* verb : app.get_subcommands({})) {
      if (verb->get_name() != help_verb) continue;
      std::cout << verb->help(app.get_name());
      return 0;
    }
    return kerb::cli::report_unknown_verb(app, help_verb, program, std::cerr);
  }
  // KERB_CHECK_ARGS=1: parse and check the arguments, then stop before running anything (the docs'
  // command lines are checked this way, tests/cli/docs_commands_test.py).
  const char* check_env = std::getenv("KERB_CHECK_ARGS");
  const bool check_only = check_env != nullptr && std::string_view(check_env) == "1";
  if (check_only && !train_cmd->parsed()) return 0;
  if (keys_cmd->parsed()) {
    std::cout << kerb::cli::keys_markdown();
    return 0;
  }
  try {
    // Every other verb is one process's work: several ranks would each do all of it.
    if (kerb::mpi::size() > 1 && !compare_cmd->parsed() && !train_cmd->parsed())
      throw std::runtime_error(fmt::format(
          "kerb {} runs in one process, and this one is rank {} of {} MPI ranks: only kerb compare and kerb "
          "train spread over ranks (mpirun -np N kerb compare ...)",
          app.get_subcommands().front()->get_name(), kerb::mpi::rank(), kerb::mpi::size()));
    if (eval->parsed() && !checkpoint.empty()) {
      return kerb::cli::run_checkpoint_eval({eval_preset, checkpoint, episodes, seed, episodes_csv});
    }
    if (eval->parsed()) return run_eval(eval_preset, controller, episodes, seed, episodes_csv);
    if (train_cmd->parsed()) {
      // A resumed run is the run that was started: what would change it is refused, not ignored.
      if (!train.resume.empty()) {
        for (const char* flag : {"--config", "--task", "--set", "--algo", "--seed", "--epochs", "--out",
                                 "--force", "--init-policy"}) {
          if (train_cmd->count(flag) > 0)
            throw std::runtime_error(fmt::format(
                "--resume continues the run with its own settings: leave out {} (the run's config.toml and "
                "run.toml fix them; --threads, --video-every and --video-camera may be given)",
                flag));
        }
      } else if (train.out.empty()) {
        throw std::runtime_error(
            "kerb train needs --out DIR (a new run) or --resume DIR (an interrupted one)");
      }
      if (check_only) return 0;
      return kerb::cli::run_train(train);
    }
    if (compare_cmd->parsed()) {
      compare.plots = !compare_no_plots;
      compare.video = !compare_no_video;
      return kerb::cli::run_compare(compare);
    }
    if (inspect_cmd->parsed()) return kerb::cli::run_inspect(inspect);
    if (clone_cmd->parsed()) return kerb::cli::run_clone(clone);
    if (render_cmd->parsed()) return kerb::cli::run_render(render);
    if (validate_cmd->parsed()) {
      validate.plots = !no_plots;
      return kerb::cli::run_validate(validate);
    }
  } catch (const kerb::training::RankError& e) {
    // Every rank of a run met this error: rank 0 reports it, every rank ends (MPI finalized).
    if (!e.silent()) fmt::print(stderr, "kerb: error: {}\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    if (kerb::mpi::size() > 1 && kerb::mpi::communicated()) {
      // The other ranks may be waiting for this one: they end too.
      fmt::print(stderr, "kerb: error on MPI rank {}: {}\n", kerb::mpi::rank(), e.what());
      kerb::mpi::abort(2);
    }
    // Before any exchange every rank meets the same error (the same arguments): rank 0 reports it.
    if (kerb::mpi::rank() == 0) fmt::print(stderr, "kerb: error: {}\n", e.what());
    return 2;
  }
  return 0;
}
