"""The Python module (import kerb): spaces, the Safety-Gymnasium step, seeding, the vector environment,
render() and bad input. Run by ctest (python.pytest) with PYTHONPATH=<build>/python."""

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


def rendered_episode(env, seed, policy):
    """The frame of the start and of every step of one episode from reset(seed=seed)."""
    obs, _ = env.reset(seed=seed)
    frames = [env.render()]
    while True:
        obs, _, _, terminated, truncated, _ = env.step(policy(obs))
        frames.append(env.render())
        if terminated or truncated:
            return frames


@pytest.mark.parametrize("task", ["lane_keeping", "intersection"])
def test_render_draws_the_state_as_an_rgb_array(task):
    env = kerb.make(task, render_mode="rgb_array", width=160, height=96)
    assert env.render_mode == "rgb_array" and env.metadata["render_modes"] == ["rgb_array"]
    assert env.metadata["render_fps"] == pytest.approx(1.0 / env.task_spec["control_period_s"])
    with pytest.raises(RuntimeError, match="reset"):
        env.render()  # no state yet
    frames = rendered_episode(env, 3, lambda o: np.zeros(env.action_space.shape))
    for frame in frames:
        assert frame.shape == (96, 160, 3) and frame.dtype == np.uint8 and frame.flags["C_CONTIGUOUS"]
    assert frames[0].std() > 10  # a picture, not a cleared frame
    distinct = len({f.tobytes() for f in frames})
    assert distinct > len(frames) // 2, f"{distinct} distinct frames of {len(frames)}"
    assert np.array_equal(env.render(), frames[-1])  # the ended episode's last state, until reset()
    big = kerb.make(task, render_mode="rgb_array")
    big.reset(seed=3)
    assert big.render().shape == (480, 640, 3)  # kerb render's default size


def test_the_same_seed_draws_the_same_frames_and_the_camera_is_chosen():
    a = kerb.make("intersection", render_mode="rgb_array", width=128, height=96, camera="overview")
    b = kerb.make("intersection", render_mode="rgb_array", width=128, height=96, camera="overview")
    chase = kerb.make("intersection", render_mode="rgb_array", width=128, height=96)
    throttle = lambda o: np.full(3, 1.0)  # noqa: E731
    first = rendered_episode(a, 9, throttle)
    second = rendered_episode(b, 9, throttle)
    assert len(first) == len(second) and all(x.tobytes() == y.tobytes() for x, y in zip(first, second))
    # Interleaved with other environments' frames (each has its own GL context), the same again.
    for frame in first[:3]:
        chase.reset(seed=1)
        assert not np.array_equal(chase.render(), frame)
    b.reset(seed=9)
    assert np.array_equal(b.render(), first[0])
    lane = kerb.make("lane_keeping", render_mode="rgb_array", width=128, height=96)
    top = kerb.make("lane_keeping", render_mode="rgb_array", width=128, height=96, camera="top")
    lane.reset(seed=2)
    top.reset(seed=2)
    assert not np.array_equal(lane.render(), top.render())
    top.close()  # releases the context; the next frame makes a new one
    top_again = top.render()
    top.reset(seed=2)
    assert np.array_equal(top.render(), top_again)


def test_render_mode_none_renders_nothing_and_bad_render_arguments_are_clear():
    env = kerb.make("lane_keeping")
    assert env.render_mode is None
    env.reset(seed=1)
    assert env.render() is None
    env.close()
    with pytest.raises(ValueError, match="render_mode 'human': kerb renders 'rgb_array'.* or None"):
        kerb.make("lane_keeping", render_mode="human")
    with pytest.raises(ValueError, match="render_mode"):
        kerb.make("intersection", render_mode="rgb")
    with pytest.raises(ValueError, match="camera 'side': not one of chase, top, overview"):
        kerb.make("lane_keeping", render_mode="rgb_array", camera="side")
    with pytest.raises(ValueError, match="width, height: frame size 8 x 480"):
        kerb.make("lane_keeping", render_mode="rgb_array", width=8)
    with pytest.raises(ValueError, match="frame size 640 x 5000"):
        kerb.make("lane_keeping", render_mode="rgb_array", height=5000)
    with pytest.raises(kerb.ConfigError, match="render_fps"):
        kerb.make("lane_keeping", render_fps=10)  # not a render argument: a preset key, and not one


def test_renderers_outlive_each_other_and_the_interpreter_and_draw_alike_in_another_process():
    code = ("import gc, kerb\n"
            "envs = [kerb.make(t, render_mode='rgb_array', width=64, height=48) for t in "
            "('lane_keeping', 'intersection', 'lane_keeping')]\n"
            "for e in envs: e.reset(seed=1)\n"
            "frames = [e.render() for e in envs]\n"
            "del envs[0]; gc.collect()\n"
            "again = [e.render() for e in envs]\n"
            "assert (again[0] == frames[1]).all() and (again[1] == frames[2]).all()\n"
            "late = kerb.make('intersection', render_mode='rgb_array', width=64, height=48); late.reset(seed=1)\n"
            "assert (late.render() == frames[1]).all()\n"
            "print(frames[1].tobytes().hex())\n")  # exits with renderers alive
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ)
    assert out.returncode == 0, out.stderr
    here = kerb.make("intersection", render_mode="rgb_array", width=64, height=48)
    here.reset(seed=1)
    assert out.stdout.strip() == here.render().tobytes().hex()  # the same frame in another process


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


def test_a_frame_is_kerb_renders_still_but_for_the_hud(trained, tmp_path):
    """env.render() of a state is the frame kerb render draws of it (its --still) below the HUD's panel."""
    import matplotlib.image
    kerb_bin, checkpoint = trained
    subprocess.run([kerb_bin, "render", "--checkpoint", str(checkpoint), "--episodes", "1", "--seed", "6",
                    "--width", "320", "--height", "240", "--still", str(tmp_path / "still.png"),
                    "--out", str(tmp_path / "episode.mp4")], check=True, capture_output=True)
    still = np.round(matplotlib.image.imread(tmp_path / "still.png")[:, :, :3] * 255).astype(np.uint8)
    policy = kerb.load_policy(checkpoint)
    env = kerb.make(str(checkpoint.parent.parent / "config.toml"), render_mode="rgb_array", width=320, height=240)
    obs, _ = env.reset(seed=6)
    for _ in range(env.task_spec["max_episode_steps"] // 3):  # the still: the first episode's step 200 / 3
        obs, _, cost, terminated, truncated, _ = env.step(policy.act(obs))
        assert not (terminated or truncated)
    assert cost == 0.0  # no lane departure (drawn by the video where the car left the lane)
    frame = env.render()
    assert still.shape == frame.shape == (240, 320, 3)
    rows = np.nonzero(np.any(still != frame, axis=(1, 2)))[0]
    assert len(rows) > 0 and rows.max() < 70  # the HUD: 4 lines of 15 rows and a margin of 10 at 240 rows
