"""The Python module (import kerb): spaces, the Safety-Gymnasium step, seeding, the vector environment
and bad input. Run by ctest (python.pytest) with PYTHONPATH=<build>/python."""

import os
import subprocess
import sys

import numpy as np
import pytest

import kerb


def run_episode(env, seed, policy=None):
    """Every observation, reward, cost and ending of one episode from reset(seed=seed)."""
    obs, info = env.reset(seed=seed)
    assert info == {}
    record = [obs.copy()]
    rng = np.random.default_rng(0)
    while True:
        action = policy(obs) if policy else rng.uniform(env.action_space.low, env.action_space.high)
        obs, reward, cost, terminated, truncated, info = env.step(action)
        record.append((obs.copy(), reward, cost, terminated, truncated))
        if terminated or truncated:
            return record


def test_spaces_follow_the_task():
    env = kerb.make("intersection")
    assert env.action_space.shape == (3,)
    assert env.action_space.dtype == np.float64
    assert np.all(env.action_space.low == -3.0) and np.all(env.action_space.high == 3.0)
    assert env.observation_space.shape == (6,)
    env.action_space.seed(5)
    a = env.action_space.sample()
    assert a in env.action_space
    env.action_space.seed(5)
    assert np.array_equal(a, env.action_space.sample())
    assert not env.action_space.contains(np.array([4.0, 0.0, 0.0]))
    lane = kerb.make("lane_keeping")
    assert lane.action_space.shape == (1,)
    assert lane.observation_space.shape == (2,)
    assert set(kerb.presets()) >= {"lane_keeping", "intersection", "intersection_paper"}


def test_reset_and_step_follow_safety_gymnasium():
    env = kerb.make("intersection")
    obs, info = env.reset(seed=1)
    assert obs.shape == (6,) and obs.dtype == np.float64
    out = env.step(np.zeros(3))
    assert len(out) == 6
    obs, reward, cost, terminated, truncated, info = out
    assert isinstance(reward, float) and isinstance(cost, float)
    assert isinstance(terminated, bool) and isinstance(truncated, bool)
    assert set(info) == {"collision", "success", "vehicles_passed"}
    # A full-throttle crossing of these starts collides in some episodes: cost 50 at the collision.
    costs = [step[2] for seed in range(20) for step in run_episode(env, seed, lambda o: np.full(3, 3.0))[1:]]
    assert max(costs) == 50.0 and min(costs) == 0.0


def test_a_seed_fixes_the_episode_and_reset_without_one_continues_the_stream():
    env = kerb.make("intersection")
    first = run_episode(env, 7)
    again = run_episode(kerb.make("intersection"), 7)
    assert all(np.array_equal(a[0], b[0]) and a[1:] == b[1:] for a, b in zip(first[1:], again[1:]))
    assert np.array_equal(first[0], again[0])
    obs_a, _ = env.reset(seed=3)
    next_a, _ = env.reset()
    obs_b, _ = env.reset(seed=3)
    next_b, _ = env.reset()
    assert np.array_equal(obs_a, obs_b) and np.array_equal(next_a, next_b)
    assert not np.array_equal(obs_a, next_a)


def test_the_same_seed_gives_the_same_episode_in_another_process():
    code = ("import kerb, numpy as np; e = kerb.make('lane_keeping'); o, _ = e.reset(seed=11); "
            "print(repr([float(x) for x in o]), repr([float(e.step(np.array([0.01]))[1]) for _ in range(5)]))")
    out = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env=os.environ).stdout for _ in range(2)]
    assert out[0] == out[1] and out[0]
    e = kerb.make("lane_keeping")
    o, _ = e.reset(seed=11)
    here = repr([float(x) for x in o]) + " " + repr([float(e.step(np.array([0.01]))[1]) for _ in range(5)])
    assert out[0].strip() == here


def test_overrides_are_preset_keys():
    slow = kerb.make("intersection", env={"action_repeat": 5})
    same = kerb.make("intersection", **{"env.action_repeat": 5})
    assert np.array_equal(run_episode(slow, 2)[0], run_episode(same, 2)[0])
    lane = kerb.make("lane_keeping", **{"env.max_episode_steps": 7})
    assert len(run_episode(lane, 1, lambda o: np.zeros(1))) == 8  # 7 steps, truncated
    assert lane.task_spec["max_episode_steps"] == 7


def test_bad_input_raises_the_clis_messages():
    with pytest.raises(kerb.ConfigError, match="env.action_repeatt"):
        kerb.make("intersection", env={"action_repeatt": 5})
    with pytest.raises(kerb.ConfigError, match="env.action_repeat"):
        kerb.make("intersection", env={"action_repeat": 0})
    with pytest.raises(kerb.ConfigError, match="neither a shipped preset"):
        kerb.make("parking")
    with pytest.raises(kerb.ConfigError):
        kerb.make("/nonexistent/preset.toml")
    with pytest.raises(kerb.ConfigError, match="not a configuration value"):
        kerb.make("intersection", env={"action_repeat": [5]})
    assert issubclass(kerb.ConfigError, ValueError)
    env = kerb.make("intersection")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))  # before any reset
    env.reset(seed=1)
    with pytest.raises(ValueError, match="3"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"start": 1})
    run_episode(env, 1, lambda o: np.full(3, 3.0))
    with pytest.raises(RuntimeError, match="ended"):
        env.step(np.zeros(3))  # after the episode's end, until reset()


def test_the_vector_env_steps_as_n_single_envs():
    n = 5
    vec = kerb.make_vec("intersection", n)
    singles = [kerb.make("intersection") for _ in range(n)]
    obs, info = vec.reset(seed=40)
    assert obs.shape == (n, 6) and info == {}
    single_obs = [e.reset(seed=40 + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(120):
        actions = rng.uniform(-3, 3, size=(n, 3))
        obs, rewards, costs, terminated, truncated, info = vec.step(actions)
        assert rewards.shape == (n,) and costs.shape == (n,) and terminated.dtype == bool
        for i, e in enumerate(singles):
            o, r, c, te, tr, _ = e.step(actions[i])
            assert (r, c, te, tr) == (rewards[i], costs[i], terminated[i], truncated[i])
            if te or tr:
                ended += 1
                assert info["_final_observation"][i]
                assert np.array_equal(info["final_observation"][i], o)
                o, _ = e.reset()  # the vector env restarts it from its own stream at once
            elif "_final_observation" in info:
                assert not info["_final_observation"][i] and info["final_observation"][i] is None
            assert np.array_equal(obs[i], o)
    assert ended > 10
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((n, 2)))
    with pytest.raises(ValueError, match="num_envs"):
        kerb.make_vec("intersection", 0)


def test_the_vector_env_takes_one_column_for_one_action():
    vec = kerb.make_vec("lane_keeping", 3)
    vec.reset(seed=2)
    a = vec.step(np.zeros((3, 1)))
    vec.reset(seed=2)
    b = vec.step(np.zeros(3))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A one-epoch kerb train run (lane keeping, the paper's settings) from the CLI of the same build."""
    kerb_bin = os.environ.get("KERB_BIN")
    if not kerb_bin:
        pytest.skip("KERB_BIN (the kerb executable) is not set; ctest sets it")
    out = tmp_path_factory.mktemp("run")
    subprocess.run([kerb_bin, "train", "--task", "lane_keeping", "--algo", "ppo", "--epochs", "1",
                    "--set", "train.normalize_observations=true", "--out", str(out / "ppo")],
                   check=True, capture_output=True)
    return kerb_bin, out / "ppo" / "checkpoints" / "final.kerbckpt"


def test_a_loaded_policy_acts_as_kerb_inspect_says(trained):
    kerb_bin, checkpoint = trained
    policy = kerb.load_policy(checkpoint)
    assert (policy.observation_dim, policy.action_dim) == (2, 1)
    observations = np.array([[0.3, 0.0], [-0.25, 0.05]])
    printed = subprocess.run([kerb_bin, "inspect", "--checkpoint", str(checkpoint),
                              *[a for o in observations for a in ("--observation", f"{o[0]!r},{o[1]!r}")]],
                             check=True, capture_output=True, text=True).stdout
    means = [float(line.split("| mean")[1].split()[0]) for line in printed.splitlines() if "| mean" in line]
    assert len(means) == 2, printed
    batch = policy.act(observations)
    assert batch.shape == (2, 1)
    for k, o in enumerate(observations):
        single = policy.act(o)
        assert single.shape == (1,) and single[0] == batch[k, 0]
        assert abs(single[0] - means[k]) <= 5e-6, printed  # kerb inspect prints 5 decimals
    with pytest.raises(ValueError, match="shape"):
        policy.act(np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        policy.act(np.array([np.nan, 0.0]))
    with pytest.raises(Exception, match="nonexistent"):
        kerb.load_policy("/nonexistent/final.kerbckpt")


def test_a_loaded_policy_drives_the_env_as_kerb_eval_evaluates_it(trained):
    kerb_bin, checkpoint = trained
    printed = subprocess.run([kerb_bin, "eval", "--checkpoint", str(checkpoint), "--episodes", "3"],
                             check=True, capture_output=True, text=True).stdout
    mean_return = float(printed.split("mean return")[1].split()[0])
    policy = kerb.load_policy(checkpoint)
    env = kerb.make(str(checkpoint.parent.parent / "config.toml"))
    returns = []
    obs, _ = env.reset(seed=1)  # kerb eval --seed 1: episode k's reset seed is the k-th draw of Rng(1)
    for _ in range(3):
        total = 0.0
        while True:
            obs, reward, cost, terminated, truncated, _ = env.step(policy.act(obs))
            total += reward
            if terminated or truncated:
                break
        returns.append(total)
        obs, _ = env.reset()
    assert abs(np.mean(returns) - mean_return) < 1e-3 * max(1.0, abs(mean_return))
