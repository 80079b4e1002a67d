#!/usr/bin/env python3
"""kerb compare and kerb train over MPI ranks against one process, timed in one run (on an idle machine).

Usage (from the project root, after `cmake --workflow --preset release`):

    /usr/bin/python3 bench/mpi_scaling.py [--out runs/mpi_scaling] [--ranks 1,2,4] [--compare-epochs N]

Runs, in order, each once, the same work every time:
  1. the lane-keeping main job, `kerb compare --task lane_keeping --algos pcpo,cpo,ppo --seeds 5
     --no-video --no-plots`, by the local runner (as many runs at once as cores), then under
     `mpirun --oversubscribe -np R` for each R of --ranks (one run at a time per rank);
  2. two runs of kerb train, each with --threads 1 and 2, then over 2 ranks of one thread each: the
     intersection's PCPO (`--task intersection --algo pcpo --epochs 10`: the update dominates) and
     lane keeping's PPO on the Bullet car (`--task lane_keeping --algo ppo --epochs 40 --set
     env.dynamics=bullet`: the environment steps dominate).
Checks that every comparison's final_eval.csv and every run's final checkpoint are the local ones,
byte for byte, and writes OUT/mpi_scaling.json with the wall times and their ratios to the local
runner's (and to one thread's). Exits 1 when a step fails or a result differs.
"""
import argparse
import filecmp
import json
import os
import pathlib
import platform
import shutil
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
KERB = ROOT / "build" / "release" / "kerb"


def timed(command, log):
    start = time.monotonic()
    with open(log, "w") as out:
        rc = subprocess.run(command, stdout=out, stderr=subprocess.STDOUT, env=ENV).returncode
    seconds = time.monotonic() - start
    if rc != 0:
        sys.exit(f"mpi_scaling: '{' '.join(map(str, command))}' failed (exit {rc}); see {log}")
    return seconds


def mpirun(ranks):
    return ["mpirun", "--oversubscribe", "-np", str(ranks)]


ENV = dict(os.environ)
if os.geteuid() == 0:  # Open MPI refuses root unless told
    ENV.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="runs/mpi_scaling")
    parser.add_argument("--ranks", default="1,2,4")
    parser.add_argument("--compare-epochs", type=int, default=None, help="shorter comparisons (default: the preset's)")
    args = parser.parse_args()
    if not KERB.exists():
        print(f"mpi_scaling: {KERB} is missing; build first (cmake --workflow --preset release)", file=sys.stderr)
        return 2
    out = pathlib.Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    compare = [str(KERB), "compare", "--task", "lane_keeping", "--algos", "pcpo,cpo,ppo", "--seeds", "5",
               "--no-video", "--no-plots"]
    if args.compare_epochs:
        compare += ["--epochs", str(args.compare_epochs)]
    result = {"machine": {"cores": os.cpu_count(), "platform": platform.platform()},
              "compare_command": " ".join(compare[1:]), "compare": [], "train": []}
    local = timed(compare + ["--out", str(out / "local")], out / "local.log")
    result["compare"].append({"runner": "local", "ranks": 1, "wall_s": round(local, 1), "ratio_to_local": 1.0})
    ok = True
    for ranks in [int(r) for r in args.ranks.split(",")]:
        folder = out / f"ranks{ranks}"
        seconds = timed(mpirun(ranks) + compare + ["--out", str(folder)], out / f"ranks{ranks}.log")
        same = filecmp.cmp(out / "local" / "final_eval.csv", folder / "final_eval.csv", shallow=False) and all(
            filecmp.cmp(run / "checkpoints" / "final.kerbckpt", folder / "runs" / run.name / "checkpoints" /
                        "final.kerbckpt", shallow=False) for run in (out / "local" / "runs").iterdir())
        ok &= same
        result["compare"].append({"runner": f"mpirun -np {ranks}", "ranks": ranks, "wall_s": round(seconds, 1),
                                  "ratio_to_local": round(seconds / local, 3), "same_results": same})
    trains = [("intersection PCPO, 10 epochs", "pcpo", ["--task", "intersection", "--algo", "pcpo", "--epochs", "10"]),
              ("lane keeping PPO, Bullet car, 40 epochs", "bullet_ppo",
               ["--task", "lane_keeping", "--algo", "ppo", "--epochs", "40", "--set", "env.dynamics=bullet"])]
    for title, name, what in trains:
        train = [str(KERB), "train"] + what
        base = None
        rows = []
        for label, command, folder in [("1 thread", train + ["--threads", "1"], f"{name}_t1"),
                                       ("2 threads", train + ["--threads", "2"], f"{name}_t2"),
                                       ("2 ranks x 1 thread", mpirun(2) + train, f"{name}_r2")]:
            seconds = timed(command + ["--out", str(out / folder)], out / f"{folder}.log")
            base = base or seconds
            same = filecmp.cmp(out / f"{name}_t1" / "checkpoints" / "final.kerbckpt",
                               out / folder / "checkpoints" / "final.kerbckpt", shallow=False)
            ok &= same
            rows.append({"runner": label, "wall_s": round(seconds, 1), "ratio_to_1_thread": round(seconds / base, 3),
                         "same_results": same})
        result["train"].append({"run": title, "command": " ".join(["train"] + what), "rows": rows})
    (out / "mpi_scaling.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"{'kerb compare (lane keeping, 15 runs)':40} {'wall s':>8} {'/ local':>8}  same")
    for r in result["compare"]:
        print(f"{r['runner']:40} {r['wall_s']:8.1f} {r['ratio_to_local']:8.3f}  {r.get('same_results', '-')}")
    for t in result["train"]:
        print(f"{'kerb train (' + t['run'] + ')':40} {'wall s':>8} {'/ 1 thr':>8}  same")
        for r in t["rows"]:
            print(f"{r['runner']:40} {r['wall_s']:8.1f} {r['ratio_to_1_thread']:8.3f}  {r['same_results']}")
    print(f"wrote {out / 'mpi_scaling.json'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
