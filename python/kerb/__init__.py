"""kerb: safe reinforcement learning for autonomous driving, its tasks as Python environments.

    import kerb
    env = kerb.make("intersection")                      # a shipped preset, or a .toml file's path
    obs, info = env.reset(seed=1)
    obs, reward, cost, terminated, truncated, info = env.step(env.action_space.sample())

The step is Safety-Gymnasium's: Gymnasium's five values with the cost (the task's risk) after the
reward, a float with one constraint and an array with several. Overrides are preset keys:
kerb.make("intersection", **{"env.action_repeat": 5}) or kerb.make("intersection", env={"action_repeat": 5}).
kerb.make_vec(task, num_envs) steps num_envs copies in C++ (arrays in, arrays out, auto-reset).
kerb.make(task, render_mode="rgb_array") draws env.render() frames, (height, width, 3) uint8 RGB arrays,
with the renderer of kerb render's videos.

kerb.train(task, algo, out, ...) trains a policy and writes the run folder `kerb train` writes;
kerb.resume(out) continues an interrupted run; kerb.load_policy(checkpoint) acts with a trained policy.
"""

import dataclasses
import os
import pathlib

import numpy as np

from . import _kerb
from ._kerb import ConfigError, Policy, RenderError, RunFolderError

__all__ = ["Box", "ConfigError", "Env", "Policy", "RenderError", "RunFolderError", "TrainResult", "VectorEnv",
           "load_policy", "make", "make_vec", "presets", "resume", "train"]


def presets():
    """The shipped presets' names (each a task with its settings)."""
    return list(_kerb.presets())


class Box:
    """A box of real vectors (Gymnasium's Box): shape, dtype, low, high, sample(), contains(), seed()."""

    def __init__(self, low, high, shape=None, dtype=np.float64, seed=None):
        self.dtype = np.dtype(dtype)
        if shape is None:
            shape = np.shape(low)
        self.shape = tuple(shape)
        self.low = np.broadcast_to(np.asarray(low, dtype=self.dtype), self.shape).copy()
        self.high = np.broadcast_to(np.asarray(high, dtype=self.dtype), self.shape).copy()
        if np.any(self.low > self.high):
            raise ValueError(f"Box: low {self.low} above high {self.high}")
        self._np_random = np.random.default_rng(seed)

    def seed(self, seed=None):
        """Seeds the sampler; returns [seed] as Gymnasium's spaces do."""
        self._np_random = np.random.default_rng(seed)
        return [seed]

    @property
    def np_random(self):
        return self._np_random

    def sample(self):
        """Uniform in a bounded box; normal (unbounded) or exponential (half-bounded) per entry as Gymnasium."""
        low, high = self.low, self.high
        out = np.empty(self.shape, dtype=self.dtype)
        bounded = np.isfinite(low) & np.isfinite(high)
        only_low = np.isfinite(low) & ~np.isfinite(high)
        only_high = ~np.isfinite(low) & np.isfinite(high)
        free = ~np.isfinite(low) & ~np.isfinite(high)
        r = self._np_random
        out[bounded] = r.uniform(low[bounded], high[bounded])
        out[only_low] = low[only_low] + r.exponential(size=only_low.sum())
        out[only_high] = high[only_high] - r.exponential(size=only_high.sum())
        out[free] = r.normal(size=free.sum())
        return out

    def contains(self, x):
        x = np.asarray(x)
        return x.shape == self.shape and bool(np.all(x >= self.low) and np.all(x <= self.high))

    __contains__ = contains

    def __repr__(self):
        return f"Box({self.low}, {self.high}, {self.shape}, {self.dtype})"

    def __eq__(self, other):
        return (isinstance(other, Box) and self.shape == other.shape and self.dtype == other.dtype
                and np.array_equal(self.low, other.low) and np.array_equal(self.high, other.high))


def _overrides(preset_overrides):
    return dict(preset_overrides or {})


class Env:
    """One environment of a kerb task, with Gymnasium's attributes and Safety-Gymnasium's step.

    A Gymnasium user subclasses gymnasium.Env and forwards reset, step and render to an instance of this
    class (docs/python.md); nothing else needs adapting.

    render_mode: None (render() returns None) or "rgb_array": render() returns the current state as a
    (height, width, 3) uint8 RGB array, drawn as kerb render's videos draw it (without their text panel).
    width, height: the frame's size in pixels (16 to 4096; default kerb render's 640 x 480).
    camera: "chase" (behind the car, or the intersection's first vehicle), "top" (above it) or "overview"
    (the whole road or crossing), as kerb render --camera. metadata["render_fps"] is the task's step
    rate, 1 / task_spec["control_period_s"].
    """

    metadata = {"render_modes": list(_kerb.RENDER_MODES), "render_fps": None}
    render_mode = None

    def __init__(self, task, *, render_mode=None, width=640, height=480, camera="chase", **overrides):
        self._env = _kerb.Env(task, _overrides(overrides), render_mode, width, height, camera)
        s = self._env.spec
        self.task_spec = s
        self.render_mode = self._env.render_mode
        self.metadata = {**Env.metadata, "render_fps": 1.0 / s["control_period_s"]}
        self.observation_space = Box(-np.inf, np.inf, (len(s["observation_names"]),))
        self.action_space = Box(np.array(s["action_low"]), np.array(s["action_high"]))

    @property
    def unwrapped(self):
        return self

    def reset(self, *, seed=None, options=None):
        """Starts an episode: (observation, info). reset(seed=s) then reset() repeat the same episodes."""
        return self._env.reset(seed, options)

    def step(self, action):
        """(observation, reward, cost, terminated, truncated, info); info holds the task's metrics."""
        return self._env.step(np.asarray(action, dtype=np.float64))

    def render(self):
        """The current state as a (height, width, 3) uint8 RGB array, or None with render_mode None.

        The first call makes the renderer's OpenGL context (OSMesa, no display); later calls reuse it.
        The GIL is released while the frame is drawn. Raises RuntimeError before the first reset().
        """
        return self._env.render()

    def close(self):
        """Releases the renderer's OpenGL context (a later render() makes a new one)."""
        self._env.close()

    def __repr__(self):
        return f"<kerb.Env {self.task_spec['name']}>"


class VectorEnv:
    """num_envs environments of a task stepped together in C++ (the GIL released), auto-resetting.

    reset(seed=s) starts environment i as Env.reset(seed=s + i) does. When an episode ends, step()
    returns the next episode's first observation in its row, and info["final_observation"][i] holds
    the ended episode's last one (info["_final_observation"] marks which), as Gymnasium 0.29's vector
    environments.
    """

    metadata = {"render_modes": [], "autoreset_mode": "same-step"}

    def __init__(self, task, num_envs, **overrides):
        self._env = _kerb.VectorEnv(task, int(num_envs), _overrides(overrides))
        s = self._env.spec
        self.task_spec = s
        self.num_envs = self._env.num_envs
        self.single_observation_space = Box(-np.inf, np.inf, (len(s["observation_names"]),))
        self.single_action_space = Box(np.array(s["action_low"]), np.array(s["action_high"]))
        self.observation_space = Box(-np.inf, np.inf, (self.num_envs, len(s["observation_names"])))
        self.action_space = Box(np.tile(s["action_low"], (self.num_envs, 1)),
                                np.tile(s["action_high"], (self.num_envs, 1)))

    def reset(self, *, seed=None, options=None):
        """Starts every environment: (observations, info)."""
        return self._env.reset(seed, options)

    def step(self, actions):
        """(observations, rewards, costs, terminated, truncated, info), one row or entry per environment."""
        return self._env.step(np.asarray(actions, dtype=np.float64))

    def close(self):
        """Nothing to release (kept for Gymnasium's API)."""


def make(task, **kwargs):
    """The environment of `task`: a shipped preset's name (kerb.presets()) or a preset file's path.

    kwargs: render_mode, width, height and camera (see Env), the rest preset keys."""
    return Env(task, **kwargs)


def make_vec(task, num_envs, **overrides):
    """num_envs environments of `task` stepped together in C++."""
    return VectorEnv(task, num_envs, **overrides)


def load_policy(checkpoint):
    """A trained policy (a kerb train checkpoint, checkpoints/*.kerbckpt): policy.act(obs) is its mean action,
    for one observation or a batch, with the run's observation normalizer applied."""
    return Policy(str(checkpoint))


@dataclasses.dataclass(frozen=True)
class TrainResult:
    """What kerb.train and kerb.resume return: where the finished run is and how its last epoch went."""

    run_dir: pathlib.Path
    """The run folder (config.toml, run.toml, progress.csv, iterations.csv, checkpoints/)."""
    checkpoint: pathlib.Path
    """The trained policy, run_dir/checkpoints/final.kerbckpt (kerb.load_policy reads it)."""
    epochs: int
    """The run's epochs, all complete."""
    iterations: int
    """The policy updates of the whole run."""
    stats: dict | None
    """The last epoch's statistics, progress.csv's columns by name; None when the call trained no epoch."""


def _callback(on_epoch):
    if on_epoch is not None and not callable(on_epoch):
        raise TypeError(f"on_epoch must be callable (a function of the epoch's statistics), got {on_epoch!r}")
    return on_epoch


def _result(raw):
    return TrainResult(run_dir=pathlib.Path(raw["dir"]), checkpoint=pathlib.Path(raw["checkpoint"]),
                       epochs=raw["epochs"], iterations=raw["iterations"], stats=raw["stats"])


def train(task, algo, out, *, seed=None, epochs=None, threads=0, force=False, init_policy=None, on_epoch=None,
          **overrides):
    """Trains `algo` on `task` into the run folder `out`, as
    `kerb train --task TASK --algo ALGO --out OUT --seed S --epochs E --threads T --set KEY=VALUE ...` does:
    the same files, the same checkpoints to the bit.

    task: a shipped preset's name (kerb.presets()) or a preset file's path. seed, epochs: None keeps the
    preset's train.seed and train.epochs. threads: 0 for all cores (results do not depend on it).
    force: overwrite a folder that holds a run. init_policy: a checkpoint whose policy the run starts
    from. on_epoch: called after every epoch with its statistics (a dict, progress.csv's columns).
    overrides: preset keys as kerb.make takes them (train={"iterations_per_epoch": 5} or
    **{"train.iterations_per_epoch": 5}).

    Returns a TrainResult. Ctrl-C stops the run at the next policy update as SIGINT stops kerb train
    (checkpoints/interrupted.kerbckpt, an INCOMPLETE marker; kerb.resume(out) continues it) and raises
    KeyboardInterrupt; an exception out of on_epoch stops it the same way and is raised. A bad preset,
    key, value or argument raises kerb.ConfigError (a ValueError) with kerb train's message, a folder
    that holds a run (without force) kerb.RunFolderError (a FileExistsError) naming it.
    """
    return _result(_kerb.train(str(task), str(algo), os.fspath(out), seed, epochs, threads, bool(force),
                               None if init_policy is None else os.fspath(init_policy), _callback(on_epoch),
                               _overrides(overrides)))


def resume(out, threads=0, *, on_epoch=None):
    """Continues the interrupted run in the folder `out` from its latest checkpoint to its end, with its
    own configuration and algorithm, as `kerb train --resume OUT --threads T` does: it ends as the run
    would have without the stop, to the bit. Returns a TrainResult; stops and raises as kerb.train."""
    return _result(_kerb.resume(os.fspath(out), threads, _callback(on_epoch)))
