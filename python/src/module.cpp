// kerb's Python module (import kerb): the tasks as environments with the Safety-Gymnasium step,
// one or many copies stepped in C++, a single one drawn as RGB frames by the videos' renderer. The
// Python side (python/kerb/__init__.py) adds the spaces.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "kerb/agents/checkpoint.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/algorithms/registry.hpp"
#include "kerb/render/frame.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/env.hpp"
#include "kerb/sim/rng.hpp"
#include "kerb/tasks/task.hpp"
#include "kerb/training/run.hpp"

namespace py = pybind11;

namespace kerb::python {
namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

// A Python value as TOML text for an override (as --set KEY=VALUE takes it).
std::string toml_value(const std::string& key, const py::handle& value) {
  if (py::isinstance<py::bool_>(value)) return value.cast<bool>() ? "true" : "false";
  if (py::isinstance<py::int_>(value)) return std::to_string(value.cast<std::int64_t>());
  if (py::isinstance<py::float_>(value)) {
    const double v = value.cast<double>();
    if (!std::isfinite(v)) throw sim::ConfigError("override '" + key + "': " + py::repr(value).cast<std::string>() +
                                                  " is not a finite number");
    return sim::Config::toml_text(v);
  }
  if (py::isinstance<py::str>(value)) return sim::Config::toml_text(value.cast<std::string>());
  throw sim::ConfigError("override '" + key + "': a " + std::string(py::str(value.get_type().attr("__name__"))) +
                         " is not a configuration value (give a bool, int, float or str)");
}

// `overrides` as --set KEY=VALUE assignments: {"env.action_repeat": 5} or {"env": {"action_repeat": 5}}.
std::vector<std::string> assignments(const py::dict& overrides) {
  std::vector<std::string> out;
  for (const auto& [k, v] : overrides) {
    const std::string key = py::str(k);
    if (py::isinstance<py::dict>(v)) {
      for (const auto& [k2, v2] : v.cast<py::dict>()) {
        const std::string full = key + "." + std::string(py::str(k2));
        out.push_back(full + "=" + toml_value(full, v2));
      }
    } else {
      out.push_back(key + "=" + toml_value(key, v));
    }
  }
  return out;
}

// The preset `task` names (a shipped preset's name or a .toml file's path) with `overrides` applied,
// as kerb train's --task or --config with --set.
training::PresetOptions preset_of(const std::string& task, const py::dict& overrides) {
  training::PresetOptions preset;
  const auto& presets = tasks::preset_names();
  if (std::find(presets.begin(), presets.end(), task) != presets.end()) {
    preset.task = task;
  } else if (task.ends_with(".toml")) {
    preset.config_path = task;
  } else {
    std::string names;
    for (const auto& p : presets) names += (names.empty() ? "" : ", ") + p;
    throw sim::ConfigError("task '" + task + "': neither a shipped preset (" + names + ") nor a .toml file");
  }
  preset.overrides = assignments(overrides);
  return preset;
}

// The task of preset_of(task, overrides). Every key is checked as kerb train checks it, so that a
// misspelt one is an error, not a silent default.
std::unique_ptr<tasks::Task> load(const std::string& task, const py::dict& overrides) {
  sim::Config config = training::load_preset(preset_of(task, overrides));
  tasks::check_schema(config);
  std::unique_ptr<tasks::Task> loaded = tasks::load_task(config);
  algorithms::read_training_keys(config);  // the rest of the preset, so that every key is checked
  config.check_all_used();
  return loaded;
}

// reset()'s options: kerb's tasks take none (None or an empty dict).
void refuse_options(const py::object& options) {
  if (!options.is_none() && !(py::isinstance<py::dict>(options) && py::len(options) == 0))
    throw std::invalid_argument("reset: kerb's tasks take no options (got " + std::string(py::repr(options)) + ")");
}

py::dict spec_dict(const sim::EnvSpec& s) {
  py::dict d;
  d["name"] = s.name;
  d["observation_names"] = s.observation_names;
  d["action_names"] = s.action_names;
  d["risk_names"] = s.risk_names;
  d["metric_names"] = s.metric_names;
  d["action_low"] = s.action_low;
  d["action_high"] = s.action_high;
  d["max_episode_steps"] = s.max_episode_steps;
  d["control_period_s"] = s.control_period_s;
  return d;
}

// A seed from the operating system, for a reset(seed=None) before any seed was given (as Gymnasium).
std::uint64_t entropy_seed() {
  std::random_device device;
  return (static_cast<std::uint64_t>(device()) << 32) ^ device();
}

std::uint64_t seed_of(const py::object& seed) {
  const auto v = seed.cast<py::int_>();
  if (v < py::int_(0) || v > py::int_(std::numeric_limits<std::uint64_t>::max()))
    throw std::invalid_argument("seed " + std::string(py::str(seed)) + ": must be in 0..2^64-1");
  return v.cast<std::uint64_t>();
}

// The cost of a step: the risk, a float with one constraint, an array with several.
py::object cost_of(std::span<const double> risk) {
  if (risk.size() == 1) return py::float_(risk[0]);
  Array out(static_cast<py::ssize_t>(risk.size()));
  std::copy(risk.begin(), risk.end(), out.mutable_data());
  return out;
}

// The render modes Env takes besides None (Gymnasium's metadata["render_modes"]).
const std::vector<std::string>& render_modes() {
  static const std::vector<std::string> modes{"rgb_array"};
  return modes;
}

// How Env draws its frames: `render_mode` None or one of render_modes(), else a ValueError naming them.
// The size and camera are checked whatever the mode.
struct RenderOptions {
  RenderOptions(const py::object& render_mode, int width, int height, const std::string& camera_name) {
    if (!render_mode.is_none()) {
      const bool known = py::isinstance<py::str>(render_mode) &&
                         std::find(render_modes().begin(), render_modes().end(), render_mode.cast<std::string>()) !=
                             render_modes().end();
      if (!known) {
        std::string names;
        for (const auto& m : render_modes()) names += (names.empty() ? "'" : ", '") + m + "'";
        throw std::invalid_argument("render_mode " + std::string(py::repr(render_mode)) + ": kerb renders " + names +
                                    " (a numpy RGB frame) or None (no rendering)");
      }
      mode = render_mode.cast<std::string>();
    }
    try {
      frame.camera = render::parse_camera(camera_name);
    } catch (const render::RenderError&) {
      throw std::invalid_argument("camera '" + camera_name + "': not one of chase, top, overview");
    }
    frame.width = width;
    frame.height = height;
    try {
      render::GlContext::check(width, height, frame.anti_aliasing);
    } catch (const render::RenderError& e) {  // "render: frame size ..." as "width, height: frame size ..."
      const std::string why = e.what();
      throw std::invalid_argument("width, height: " + (why.starts_with("render: ") ? why.substr(8) : why));
    }
  }
  std::string mode;  // empty: no rendering
  render::FrameSettings frame;
};

/// One environment of a task (Safety-Gymnasium's step), drawn by render() with render_mode "rgb_array".
class Env {
 public:
  Env(const std::string& task, const py::dict& overrides, const RenderOptions& render) {
    task_ = load(task, overrides);
    env_ = task_->make_env(1, 1);  // the evaluation environment: starts anywhere
    const sim::EnvSpec& s = env_->spec();
    action_.resize(s.action_dim());
    risk_.resize(s.risk_dim());
    metrics_.resize(s.metric_names.size());
    render_mode_ = render.mode;
    if (!render_mode_.empty()) renderer_ = std::make_unique<render::FrameRenderer>(*task_, render.frame);
  }

  const sim::EnvSpec& spec() const { return env_->spec(); }
  // The render mode, None without rendering.
  py::object render_mode() const { return render_mode_.empty() ? py::object(py::none()) : py::str(render_mode_); }

  // The current state as a (height, width, 3) uint8 RGB array; None without a render mode. The state is
  // read with the GIL held (no step can move it meanwhile) and drawn without it, one frame at a time.
  py::object render() {
    if (!renderer_) return py::none();
    if (!reset_once_) throw std::runtime_error("render: there is no state to draw yet: call reset() first");
    const render::FrameContent content = render::frame_content(*env_);
    const render::FrameSettings& f = renderer_->settings();
    py::array_t<std::uint8_t> frame({static_cast<py::ssize_t>(f.height), static_cast<py::ssize_t>(f.width),
                                     static_cast<py::ssize_t>(3)});
    const std::span<std::uint8_t> pixels(frame.mutable_data(), static_cast<std::size_t>(frame.size()));
    {
      py::gil_scoped_release release;
      const std::lock_guard<std::mutex> lock(render_mutex_);
      renderer_->draw_rgb(content, pixels);
    }
    return frame;
  }

  // Destroys the renderer's GL context (the next render() makes a new one).
  void close() {
    if (!renderer_) return;
    py::gil_scoped_release release;
    const std::lock_guard<std::mutex> lock(render_mutex_);
    renderer_->release_context();
  }

  py::tuple reset(const py::object& seed, const py::object& options) {
    refuse_options(options);
    if (!seed.is_none()) {
      episodes_ = sim::Rng(seed_of(seed));
    } else if (!episodes_) {
      episodes_ = sim::Rng(entropy_seed());
    }
    Array obs(static_cast<py::ssize_t>(spec().observation_dim()));
    env_->reset(episodes_->next_u64(), {obs.mutable_data(), spec().observation_dim()});
    running_ = reset_once_ = true;
    return py::make_tuple(obs, py::dict());
  }

  py::tuple step(const Array& action) {
    if (!running_) throw std::runtime_error("step: the episode has ended (or not begun): call reset() first");
    const sim::EnvSpec& s = spec();
    if (action.ndim() > 1 || static_cast<std::size_t>(action.size()) != s.action_dim())
      throw std::invalid_argument("step: the action has " + std::to_string(action.size()) + " entries, the task " +
                                  s.name + " takes " + std::to_string(s.action_dim()));
    std::copy(action.data(), action.data() + action.size(), action_.begin());
    Array obs(static_cast<py::ssize_t>(s.observation_dim()));
    const sim::StepResult r = env_->step(action_, {obs.mutable_data(), s.observation_dim()}, risk_);
    if (r.status == sim::StepStatus::kInvalidAction)
      throw std::invalid_argument("step: the action has a non-finite entry; nothing changed");
    env_->task_metrics(metrics_);
    py::dict info;
    for (std::size_t k = 0; k < metrics_.size(); ++k) info[py::str(s.metric_names[k])] = metrics_[k];
    running_ = !(r.terminated || r.truncated);
    return py::make_tuple(obs, r.reward, cost_of(risk_), r.terminated, r.truncated, info);
  }

 private:
  std::unique_ptr<tasks::Task> task_;
  std::unique_ptr<sim::Env> env_;
  std::optional<sim::Rng> episodes_;  // the reset seeds' stream (Rng(seed) of the last reset(seed=...))
  bool running_ = false, reset_once_ = false;
  std::vector<double> action_, risk_, metrics_;
  std::string render_mode_;                          // empty: None
  std::unique_ptr<render::FrameRenderer> renderer_;  // with a render mode; its GL context on the first frame
  std::mutex render_mutex_;                          // one frame at a time (the GIL is released while drawing)
};

/// N environments of a task stepped together in C++, resetting each when its episode ends.
class VectorEnv {
 public:
  VectorEnv(const std::string& task, int num_envs, const py::dict& overrides) {
    if (num_envs < 1) throw std::invalid_argument("num_envs must be >= 1, got " + std::to_string(num_envs));
    task_ = load(task, overrides);
    num_envs_ = static_cast<std::size_t>(num_envs);
    actions_.resize(num_envs_ * task_->spec().action_dim());
  }

  std::size_t num_envs() const { return num_envs_; }
  const sim::EnvSpec& spec() const { return task_->spec(); }

  py::tuple reset(const py::object& seed, const py::object& options) {
    refuse_options(options);
    const std::uint64_t base = seed.is_none() ? entropy_seed() : seed_of(seed);
    std::vector<std::unique_ptr<sim::Env>> envs;
    std::vector<sim::Rng> streams;
    for (std::size_t i = 0; i < num_envs_; ++i) {
      envs.push_back(task_->make_env(1, 1));
      streams.emplace_back(base + i);  // env i as Env.reset(seed=seed + i), as Gymnasium seeds its copies
    }
    {
      py::gil_scoped_release release;
      vec_ = std::make_unique<sim::VectorEnv>(std::move(envs), std::move(streams));
    }
    return py::make_tuple(observations(), py::dict());
  }

  py::tuple step(const Array& actions) {
    if (!vec_) throw std::runtime_error("step: call reset() first");
    const sim::EnvSpec& s = spec();
    const auto act = static_cast<py::ssize_t>(s.action_dim());
    const bool shaped = (actions.ndim() == 2 && actions.shape(0) == static_cast<py::ssize_t>(num_envs_) &&
                         actions.shape(1) == act) ||
                        (actions.ndim() == 1 && act == 1 && actions.shape(0) == static_cast<py::ssize_t>(num_envs_));
    if (!shaped)
      throw std::invalid_argument("step: the actions must be an array of shape (" + std::to_string(num_envs_) + ", " +
                                  std::to_string(act) + ")");
    std::copy(actions.data(), actions.data() + actions.size(), actions_.begin());
    {
      py::gil_scoped_release release;
      vec_->step(actions_);
    }
    const auto n = static_cast<py::ssize_t>(num_envs_);
    Array rewards(n);
    py::array_t<bool> terminated(n), truncated(n);
    const auto results = vec_->results();
    bool any_ended = false;
    for (std::size_t i = 0; i < num_envs_; ++i) {
      if (results[i].status == sim::StepStatus::kInvalidAction)
        throw std::invalid_argument("step: the action of environment " + std::to_string(i) +
                                    " has a non-finite entry; that environment did not step");
      rewards.mutable_data()[i] = results[i].reward;
      terminated.mutable_data()[i] = results[i].terminated;
      truncated.mutable_data()[i] = results[i].truncated;
      any_ended = any_ended || results[i].terminated || results[i].truncated;
    }
    const std::size_t m = s.risk_dim();
    Array costs = m == 1 ? Array(n) : Array({n, static_cast<py::ssize_t>(m)});
    std::copy(vec_->risks().begin(), vec_->risks().end(), costs.mutable_data());
    py::dict info;
    if (any_ended) {  // Gymnasium's same-step autoreset: the ended episodes' last observations
      const std::size_t obs = s.observation_dim();
      py::object finals = py::module_::import("numpy").attr("empty")(n, py::arg("dtype") = "object");
      py::array_t<bool> mask(n);
      for (std::size_t i = 0; i < num_envs_; ++i) {
        const bool ended = results[i].terminated || results[i].truncated;
        mask.mutable_data()[i] = ended;
        if (ended) {
          Array last(static_cast<py::ssize_t>(obs));
          std::copy_n(vec_->final_observations().begin() + static_cast<long>(i * obs), obs, last.mutable_data());
          finals[py::int_(i)] = last;
        } else {
          finals[py::int_(i)] = py::none();
        }
      }
      info["final_observation"] = finals;
      info["_final_observation"] = mask;
    }
    return py::make_tuple(observations(), rewards, costs, terminated, truncated, info);
  }

 private:
  Array observations() const {
    const auto n = static_cast<py::ssize_t>(num_envs_), obs = static_cast<py::ssize_t>(spec().observation_dim());
    Array out({n, obs});
    std::copy(vec_->observations().begin(), vec_->observations().end(), out.mutable_data());
    return out;
  }

  std::unique_ptr<tasks::Task> task_;
  std::size_t num_envs_ = 0;
  std::unique_ptr<sim::VectorEnv> vec_;
  std::vector<double> actions_;
};

/// A trained policy from a checkpoint (kerb train's checkpoints/*.kerbckpt), acting with its mean action.
class Policy {
 public:
  explicit Policy(const std::string& path) : checkpoint_(agents::load_checkpoint(path)) {}

  Eigen::Index observation_dim() const { return checkpoint_.policy.observation_dim(); }
  Eigen::Index action_dim() const { return checkpoint_.policy.action_dim(); }

  // The mean action of one observation (obs_dim,) or of a batch (N, obs_dim), normalized as in training.
  Array act(const Array& observations) {
    const Eigen::Index obs = observation_dim();
    const bool one = observations.ndim() == 1;
    if (!((one && observations.shape(0) == obs) || (observations.ndim() == 2 && observations.shape(1) == obs)))
      throw std::invalid_argument("act: the observations must have shape (" + std::to_string(obs) + ",) or (N, " +
                                  std::to_string(obs) + ")");
    const Eigen::Index n = one ? 1 : observations.shape(0);
    state_.resize(obs, n);  // column k: observation k (the input is row-major N x obs_dim)
    state_ = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
        observations.data(), n, obs).transpose();
    if (!state_.allFinite()) throw std::invalid_argument("act: an observation has a non-finite entry");
    if (checkpoint_.normalizer) checkpoint_.normalizer->normalize(state_, state_);
    const Eigen::MatrixXd& mean = checkpoint_.policy.mean_action(state_, ws_);
    const auto a = static_cast<py::ssize_t>(action_dim());
    Array out = one ? Array(a) : Array({static_cast<py::ssize_t>(n), a});
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(out.mutable_data(), n,
                                                                                        action_dim()) =
        mean.transpose();
    return out;
  }

 private:
  agents::Checkpoint checkpoint_;
  agents::PolicyWorkspace ws_;
  Eigen::MatrixXd state_;
};

// An epoch's statistics as a dict: progress.csv's columns, counts as ints.
py::dict epoch_dict(const algorithms::EpochStats& stats, const std::vector<algorithms::ProgressColumn>& columns) {
  py::dict d;
  for (const algorithms::ProgressColumn& c : columns) {
    const double v = c.value(stats);
    if (c.integer) {
      d[py::str(c.name)] = py::int_(static_cast<std::int64_t>(v));
    } else {
      d[py::str(c.name)] = py::float_(v);
    }
  }
  return d;
}

// An optional non-negative integer argument as kerb train's option `option` takes it: None gives -1 (the
// preset's), anything but an int in [min, max] kerb train's message for the same text.
std::int64_t int_argument(const py::object& value, const char* option, std::int64_t min, std::int64_t max) {
  if (value.is_none()) return -1;
  const std::string text = py::str(value);
  const bool in_range = py::isinstance<py::int_>(value) && !py::isinstance<py::bool_>(value) &&
                        value >= py::int_(min) && value <= py::int_(max);
  if (!in_range) {
    const std::string why = std::string(option) == "--seed" ? training::not_a_seed(text)
                                                              : training::not_in_range(text, min, max);
    throw sim::ConfigError(std::string(option) + ": " + why);
  }
  return value.cast<std::int64_t>();
}

// threads: 0 or None (all cores), else kerb train's --threads range.
int threads_argument(const py::object& threads) {
  if (threads.is_none()) return 0;
  const bool is_int = py::isinstance<py::int_>(threads) && !py::isinstance<py::bool_>(threads);
  if (is_int && threads.cast<py::int_>().equal(py::int_(0))) return 0;
  return static_cast<int>(int_argument(threads, "--threads", 1, training::kMaxThreads));
}

// Runs `options` as kerb train runs them, with the GIL released while it trains. Ctrl-C (looked for
// once per policy update, the GIL taken for it) and an exception out of `on_epoch` stop the run as
// SIGINT stops kerb train (checkpoints/interrupted.kerbckpt, INCOMPLETE), then raise: a
// KeyboardInterrupt with kerb train's message, any other exception as it was raised.
py::dict run(const training::RunOptions& options, const py::object& on_epoch) {
  std::atomic<bool> stop{false};
  std::optional<py::error_already_set> pending;  // what stopped the run
  bool from_callback = false;
  training::RunHooks hooks;
  hooks.note = [](const std::string& line) {
    py::gil_scoped_acquire gil;
    if (PyErr_WarnEx(PyExc_UserWarning, line.c_str(), 2) != 0) throw py::error_already_set();  // at the caller
  };
  const bool has_callback = !on_epoch.is_none();
  hooks.on_epoch = [&](const training::EpochReport& r) {
    if (!has_callback || pending) return;
    py::gil_scoped_acquire gil;
    try {
      on_epoch(epoch_dict(r.stats, r.columns));
    } catch (py::error_already_set& e) {
      pending.emplace(std::move(e));
      from_callback = true;
      stop = true;
    }
  };
  hooks.stop_flag = &stop;
  hooks.poll = [&] {
    if (pending) return;
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) {
      pending.emplace();  // fetches the error the signal's handler raised
      stop = true;
    }
  };
  hooks.stop_cause = [&]() -> std::string {
    if (!pending) return "a stop request";
    py::gil_scoped_acquire gil;
    if (pending->matches(PyExc_KeyboardInterrupt)) return "SIGINT";
    const std::string type = py::str(pending->type().attr("__name__"));
    return from_callback ? type + " raised by on_epoch" : type;
  };
  training::RunResult result;
  {
    py::gil_scoped_release release;
    result = training::train_run(options, hooks);
  }
  if (pending) {
    if (pending->matches(PyExc_KeyboardInterrupt)) {
      pending.reset();
      PyErr_SetString(PyExc_KeyboardInterrupt, result.message.c_str());
      throw py::error_already_set();
    }
    py::error_already_set raised = std::move(*pending);
    pending.reset();
    throw raised;
  }
  py::dict out;
  out["dir"] = result.dir.string();
  out["checkpoint"] = result.checkpoint.string();
  out["epochs"] = result.epochs_done;
  out["iterations"] = result.iterations_done;
  out["stats"] = result.last_epoch ? py::object(epoch_dict(*result.last_epoch, result.columns)) : py::none();
  return out;
}

// kerb.train: a new run, as kerb train --task/--config TASK --algo ALGO --out OUT [--seed S]
// [--epochs E] [--threads T] [--force] [--init-policy P] --set KEY=VALUE... runs it.
py::dict train(const std::string& task, const std::string& algo, const std::string& out, const py::object& seed,
               const py::object& epochs, const py::object& threads, bool force, const py::object& init_policy,
               const py::object& on_epoch, const py::dict& overrides) {
  training::RunOptions options;
  options.preset = preset_of(task, overrides);
  options.algo = algo;
  if (out.empty()) throw sim::ConfigError("--out: the path must not be empty");
  options.out = out;
  options.seed = int_argument(seed, "--seed", 0, training::kMaxSeed);
  options.epochs = int_argument(epochs, "--epochs", 1, training::kMaxEpochs);
  options.threads = threads_argument(threads);
  options.force = force;
  if (!init_policy.is_none()) options.init_policy = py::str(init_policy);
  return run(options, on_epoch);
}

// kerb.resume: kerb train --resume DIR [--threads T].
py::dict resume(const std::string& dir, const py::object& threads, const py::object& on_epoch) {
  if (dir.empty()) throw sim::ConfigError("--resume: the path must not be empty");
  training::RunOptions options;
  options.resume = dir;
  options.threads = threads_argument(threads);
  return run(options, on_epoch);
}

}  // namespace
}  // namespace kerb::python

PYBIND11_MODULE(_kerb, m) {
  using kerb::python::Env;
  using kerb::python::VectorEnv;
  m.doc() = "kerb's tasks as environments (the C++ core of the kerb package)";
  // A bad preset, key or value: the CLI's message, as a ValueError subclass.
  py::register_exception<kerb::sim::ConfigError>(m, "ConfigError", PyExc_ValueError);
  // A run folder that already holds a run (kerb.train without force): the CLI's message.
  py::register_exception<kerb::training::RunFolderError>(m, "RunFolderError", PyExc_FileExistsError);
  // A frame that could not be drawn (OSMesa failed): the renderer's message, as a RuntimeError subclass.
  py::register_exception<kerb::render::RenderError>(m, "RenderError", PyExc_RuntimeError);
  m.attr("RENDER_MODES") = kerb::python::render_modes();
  py::class_<Env>(m, "Env", "One environment of a task (Safety-Gymnasium's step).")
      .def(py::init([](const std::string& task, const py::dict& overrides, const py::object& render_mode, int width,
                       int height, const std::string& camera) {
             const kerb::python::RenderOptions render(render_mode, width, height, camera);  // before the task loads
             return std::make_unique<Env>(task, overrides, render);
           }),
           py::arg("task"), py::arg("overrides") = py::dict(), py::arg("render_mode") = py::none(),
           py::arg("width") = kerb::render::FrameSettings{}.width,
           py::arg("height") = kerb::render::FrameSettings{}.height, py::arg("camera") = "chase")
      .def_property_readonly("spec", [](const Env& e) { return kerb::python::spec_dict(e.spec()); },
                             "the task's sizes, bounds and names")
      .def_property_readonly("render_mode", &Env::render_mode, "'rgb_array' or None")
      .def("render", &Env::render,
           "The current state as a (height, width, 3) uint8 RGB array (None without a render mode), drawn "
           "with the GIL released")
      .def("close", &Env::close, "Releases the renderer's OpenGL context (a later render() makes a new one)")
      .def("reset", &Env::reset, py::arg("seed") = py::none(), py::arg("options") = py::none(),
           "Starts an episode: (observation, info). A seed starts the reset seeds' stream anew.")
      .def("step", &Env::step, py::arg("action"),
           "(observation, reward, cost, terminated, truncated, info); cost is the risk");
  py::class_<VectorEnv>(m, "VectorEnv", "N environments of a task stepped together in C++, auto-resetting.")
      .def(py::init<const std::string&, int, const py::dict&>(), py::arg("task"), py::arg("num_envs"),
           py::arg("overrides") = py::dict())
      .def_property_readonly("num_envs", &VectorEnv::num_envs)
      .def_property_readonly("spec", [](const VectorEnv& e) { return kerb::python::spec_dict(e.spec()); })
      .def("reset", &VectorEnv::reset, py::arg("seed") = py::none(), py::arg("options") = py::none(),
           "Starts every environment: env i as Env.reset(seed=seed + i). (observations, info)")
      .def("step", &VectorEnv::step, py::arg("actions"),
           "(observations, rewards, costs, terminated, truncated, info); ended episodes restart at once and "
           "info['final_observation'] holds their last observations");
  using kerb::python::Policy;
  py::class_<Policy>(m, "Policy", "A trained policy from a checkpoint, acting with its mean action.")
      .def(py::init<const std::string&>(), py::arg("checkpoint"))
      .def_property_readonly("observation_dim", &Policy::observation_dim)
      .def_property_readonly("action_dim", &Policy::action_dim)
      .def("act", &Policy::act, py::arg("observations"),
           "The mean action of an observation (obs_dim,) or of a batch (N, obs_dim), as kerb eval drives it");
  m.def("presets", [] { return kerb::tasks::preset_names(); }, "the shipped presets' names");
  m.def("train", &kerb::python::train, py::arg("task"), py::arg("algo"), py::arg("out"), py::arg("seed"),
        py::arg("epochs"), py::arg("threads"), py::arg("force"), py::arg("init_policy"), py::arg("on_epoch"),
        py::arg("overrides"), "A new run into the folder `out`, as kerb train writes it (kerb.train)");
  m.def("resume", &kerb::python::resume, py::arg("dir"), py::arg("threads"), py::arg("on_epoch"),
        "The interrupted run in `dir` to its end, as kerb train --resume (kerb.resume)");
}
