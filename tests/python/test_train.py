"""Training from Python (kerb.train, kerb.resume): the run folder is kerb train's, to the bit; a stop
(Ctrl-C, an exception out of on_epoch) is kerb train's SIGINT; bad input raises kerb train's messages.
Run by ctest (python.pytest) with PYTHONPATH=<build>/python and KERB_BIN=<build>/kerb."""

import hashlib
import math
import os
import pathlib
import signal
import subprocess
import threading
import time

import pytest

import kerb

# The golden run of tests/cli/golden.tsv: lane keeping, Parallel CPO, seed 5, 3 epochs of 5 iterations.
GOLDEN = dict(task="lane_keeping", algo="pcpo", seed=5, epochs=3, threads=2)
GOLDEN_SET = {"train.iterations_per_epoch": 5}
TIMED = {"seconds", "steps_per_s"}  # progress.csv's wall-clock columns
ROOT = pathlib.Path(__file__).resolve().parents[2]


def kerb_bin():
    path = os.environ.get("KERB_BIN")
    if not path:
        pytest.skip("KERB_BIN (the kerb executable) is not set; ctest sets it")
    return path


def cli_train(out, task, algo, seed, epochs, threads, overrides, *extra):
    """kerb train with the same arguments as kerb.train(task, algo, out, seed=..., **overrides)."""
    args = [kerb_bin(), "train", "--task", task, "--algo", algo, "--seed", str(seed), "--epochs", str(epochs),
            "--threads", str(threads), "--out", str(out), *extra]
    for key, value in overrides.items():
        args += ["--set", f"{key}={value}"]
    return subprocess.run(args, capture_output=True, text=True, check=True)


def untimed(progress_csv):
    """progress.csv without its wall-clock columns: a list of rows of cells."""
    rows = [line.split(",") for line in pathlib.Path(progress_csv).read_text().splitlines()]
    keep = [k for k, name in enumerate(rows[0]) if name not in TIMED]
    assert len(keep) == len(rows[0]) - len(TIMED), rows[0]
    return [[row[k] for k in keep] for row in rows]


def run_toml_lines(run_dir):
    """run.toml without the start time."""
    return [line for line in (run_dir / "run.toml").read_text().splitlines() if not line.startswith("started")]


def assert_same_run(got, ref):
    """The run in `got` ended as the run in `ref`: every checkpoint, iterations.csv and progress.csv (less
    its wall-clock columns) byte for byte, and nothing of a stop left behind."""
    assert (got / "checkpoints/final.kerbckpt").read_bytes() == (ref / "checkpoints/final.kerbckpt").read_bytes()
    assert (got / "iterations.csv").read_bytes() == (ref / "iterations.csv").read_bytes()
    assert untimed(got / "progress.csv") == untimed(ref / "progress.csv")
    assert (got / "config.toml").read_bytes() == (ref / "config.toml").read_bytes()
    for epoch in ref.glob("checkpoints/epoch_*.kerbckpt"):
        assert (got / "checkpoints" / epoch.name).read_bytes() == epoch.read_bytes(), epoch.name
    assert not (got / "INCOMPLETE").exists()
    assert sorted(p.name for p in (got / "checkpoints").iterdir()) == sorted(
        p.name for p in (ref / "checkpoints").iterdir())


def cells(stats):
    """An epoch's statistics as progress.csv writes them (6 significant digits, "nan" when not finite)."""
    return [str(v) if isinstance(v, int) else f"{v:.6g}" if math.isfinite(v) else "nan" for v in stats.values()]


def test_a_run_from_python_is_kerb_trains_run(tmp_path):
    epochs = []
    result = kerb.train(GOLDEN["task"], GOLDEN["algo"], tmp_path / "py", seed=GOLDEN["seed"],
                        epochs=GOLDEN["epochs"], threads=GOLDEN["threads"], on_epoch=epochs.append,
                        train={"iterations_per_epoch": 5})
    cli_train(tmp_path / "cli", **GOLDEN, overrides=GOLDEN_SET)
    py, cli = tmp_path / "py", tmp_path / "cli"
    assert_same_run(py, cli)
    assert run_toml_lines(py) == run_toml_lines(cli)
    # The golden hash of this build's flags, when tests/cli/golden.tsv has them.
    flags = next(line.split(" = ", 1)[1].strip('"') for line in run_toml_lines(py) if line.startswith("cxx_flags"))
    golden = dict(line.split("\t") for line in (ROOT / "tests/cli/golden.tsv").read_text().splitlines()
                  if line and not line.startswith("#"))
    if flags in golden:
        assert hashlib.sha256((py / "checkpoints/final.kerbckpt").read_bytes()).hexdigest() == golden[flags]
    # What kerb.train returns, and the epochs on_epoch saw: progress.csv's rows.
    assert result.run_dir == py and result.checkpoint == py / "checkpoints/final.kerbckpt"
    assert (result.epochs, result.iterations) == (3, 15)
    assert len(epochs) == 3 and cells(result.stats) == cells(epochs[-1])
    rows = [line.split(",") for line in (py / "progress.csv").read_text().splitlines()]
    assert list(epochs[0]) == rows[0]
    assert [cells(stats) for stats in epochs] == rows[1:]
    assert [s["epoch"] for s in epochs] == [1, 2, 3] and isinstance(epochs[0]["violations"], int)
    # The trained policy loads and acts.
    policy = kerb.load_policy(result.checkpoint)
    assert policy.act([0.1, 0.0]).shape == (1,)


# A run long enough (4 epochs of 40 iterations, a few seconds) for a Ctrl-C to land within it.
STOPPED = dict(task="lane_keeping", algo="ppo", seed=3, epochs=4, threads=2)
STOPPED_SET = {"train.iterations_per_epoch": 40, "train.checkpoint_every": 1}


@pytest.fixture(scope="module")
def unbroken(tmp_path_factory):
    """The STOPPED run trained without a break by kerb train."""
    out = tmp_path_factory.mktemp("unbroken") / "run"
    cli_train(out, **STOPPED, overrides=STOPPED_SET)
    return out


def train_stopped(out, **kwargs):
    """The STOPPED run by kerb.train."""
    return kerb.train(STOPPED["task"], STOPPED["algo"], out, seed=STOPPED["seed"], epochs=STOPPED["epochs"],
                      threads=STOPPED["threads"], **kwargs, **STOPPED_SET)


def test_ctrl_c_stops_the_run_as_sigint_stops_kerb_train_and_kerb_resume_finishes_it(tmp_path, unbroken):
    out = tmp_path / "run"

    def press_ctrl_c():  # after the first epoch: in the middle of the run
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            progress = out / "progress.csv"
            if progress.exists() and len(progress.read_text().splitlines()) >= 2:
                break
            time.sleep(0.002)
        os.kill(os.getpid(), signal.SIGINT)

    # Python's own Ctrl-C handler, also where this process started with SIGINT ignored (a background job).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    presser = threading.Thread(target=press_ctrl_c)
    presser.start()
    try:
        with pytest.raises(KeyboardInterrupt, match="interrupted by SIGINT after [1-3] of 4 epochs") as stop:
            train_stopped(out)
    finally:
        presser.join()
        signal.signal(signal.SIGINT, previous)
    incomplete = (out / "INCOMPLETE").read_text()
    assert incomplete.startswith("interrupted by SIGINT after") and f"kerb train --resume {out}" in incomplete
    assert str(out / "checkpoints/interrupted.kerbckpt") in str(stop.value)
    assert (out / "checkpoints/interrupted.kerbckpt").exists()
    assert not (out / "checkpoints/final.kerbckpt").exists()
    # The folder's lock went with the call: the run resumes in the same process, one thread this time.
    result = kerb.resume(out, threads=1)
    assert result.checkpoint == out / "checkpoints/final.kerbckpt" and result.epochs == 4
    assert result.stats["epoch"] == 4
    assert_same_run(out, unbroken)


def test_an_exception_out_of_on_epoch_stops_the_run_and_kerb_train_resumes_it(tmp_path, unbroken):
    out = tmp_path / "run"

    def on_epoch(stats):
        if stats["epoch"] == 2:
            raise ValueError("enough")

    with pytest.raises(ValueError, match="enough"):
        train_stopped(out, on_epoch=on_epoch)
    assert (out / "INCOMPLETE").read_text().startswith(
        "interrupted by ValueError raised by on_epoch after 2 of 4 epochs")
    assert len((out / "progress.csv").read_text().splitlines()) == 3  # a header and 2 epochs
    # A stopped Python run is kerb train's run folder: the CLI resumes it.
    with pytest.raises(kerb.ConfigError, match="--threads: Value -1 not in range 1 to 1024"):
        kerb.resume(out, threads=-1)
    subprocess.run([kerb_bin(), "train", "--resume", str(out)], capture_output=True, check=True)
    assert_same_run(out, unbroken)
    with pytest.raises(RuntimeError, match="already finished"):
        kerb.resume(out)


def test_kerb_resume_finishes_a_run_that_kerb_train_started(tmp_path, unbroken):
    out = tmp_path / "run"
    cli = subprocess.Popen([kerb_bin(), "train", "--task", STOPPED["task"], "--algo", STOPPED["algo"],
                            "--seed", str(STOPPED["seed"]), "--epochs", str(STOPPED["epochs"]), "--out", str(out),
                            *[a for k, v in STOPPED_SET.items() for a in ("--set", f"{k}={v}")]],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    epoch_lines = 0
    for line in cli.stdout:
        epoch_lines += line.startswith("epoch")
        if epoch_lines == 2:  # the first epoch's checkpoint is written
            cli.kill()
            break
    cli.wait()
    assert epoch_lines == 2 and not (out / "checkpoints/final.kerbckpt").exists()
    epochs_seen = []
    result = kerb.resume(str(out), on_epoch=epochs_seen.append)
    assert result.epochs == 4 and epochs_seen and epochs_seen[-1]["epoch"] == 4
    assert_same_run(out, unbroken)


def cli_message(*args):
    """The message kerb train prints for bad arguments, without its prefix; the folder stays untouched."""
    out = subprocess.run([kerb_bin(), "train", *args], capture_output=True, text=True)
    assert out.returncode == 2, out
    first = out.stderr.splitlines()[0]
    for prefix in ("kerb train: ", "kerb: error: "):
        if first.startswith(prefix):
            return first[len(prefix):]
    raise AssertionError(first)


def test_bad_input_raises_kerb_trains_messages(tmp_path):
    out = str(tmp_path / "bad")
    cases = [  # (kerb.train's keywords, kerb train's arguments for the same, the exception)
        (dict(algo="sac"), ["--algo", "sac"], kerb.ConfigError),
        (dict(overrides={"train.epoch": 3}), ["--set", "train.epoch=3"], kerb.ConfigError),
        (dict(overrides={"train": {"epoch": 3}}), ["--set", "train.epoch=3"], kerb.ConfigError),
        (dict(overrides={"env.speed_kmh": 500}), ["--set", "env.speed_kmh=500"], kerb.ConfigError),
        (dict(seed=-5), ["--seed", "-5"], kerb.ConfigError),
        (dict(seed=2**63), ["--seed", str(2**63)], kerb.ConfigError),
        (dict(seed=1.5), ["--seed", "1.5"], kerb.ConfigError),
        (dict(epochs=0), ["--epochs", "0"], kerb.ConfigError),
        (dict(epochs=2.5), ["--epochs", "2.5"], kerb.ConfigError),
        (dict(threads=2000), ["--threads", "2000"], kerb.ConfigError),
        (dict(init_policy="/nonexistent/final.kerbckpt"), ["--init-policy", "/nonexistent/final.kerbckpt"],
         RuntimeError),
    ]
    for python_args, cli_args, error in cases:
        args = {"algo": "ppo", "epochs": 1, "overrides": {}} | python_args
        with pytest.raises(error) as raised:
            kerb.train("lane_keeping", args.pop("algo"), out, **args.pop("overrides"), **args)
        defaults = [] if "--algo" in cli_args else ["--algo", "ppo"]
        defaults += [] if "--epochs" in cli_args else ["--epochs", "1"]
        assert str(raised.value) == cli_message("--task", "lane_keeping", *defaults, *cli_args, "--out", out)
        assert not os.path.exists(out), python_args  # a refused run leaves no folder
    with pytest.raises(kerb.ConfigError) as raised:
        kerb.train("lane_keeping", "ppo", "")
    assert str(raised.value) == cli_message("--out", "")
    with pytest.raises(kerb.ConfigError, match="neither a shipped preset"):
        kerb.train("parking", "ppo", out)
    # A folder that holds a run: refused unless force, with kerb train's message naming it.
    kerb.train("lane_keeping", "ppo", out, epochs=1, train={"iterations_per_epoch": 1})
    with pytest.raises(kerb.RunFolderError) as raised:
        kerb.train("lane_keeping", "ppo", out, epochs=1, train={"iterations_per_epoch": 1})
    assert isinstance(raised.value, FileExistsError) and out in str(raised.value)
    assert str(raised.value) == cli_message("--task", "lane_keeping", "--epochs", "1", "--out", out)
    again = kerb.train("lane_keeping", "ppo", out, epochs=1, force=True, train={"iterations_per_epoch": 2})
    assert again.iterations == 2
    # Resuming what holds no run, or a finished run: kerb train --resume's messages.
    for folder in (str(tmp_path / "none"), out):
        with pytest.raises(RuntimeError) as raised:
            kerb.resume(folder)
        assert str(raised.value) == cli_message("--resume", folder)
    with pytest.raises(TypeError):
        kerb.train("lane_keeping", "ppo", out, 5)  # seed and the rest are keywords
    with pytest.raises(TypeError, match="on_epoch must be callable"):
        kerb.train("lane_keeping", "ppo", out, force=True, on_epoch=5)
