#!/usr/bin/env python3
"""kerb's benchmark suite in one command: Google Benchmark figures, the lane-keeping comparison's
wall time and, optionally, the PyTorch reference's update times and the speed ratios.

Usage (from the project root, after `cmake --workflow --preset release`, on an idle machine):

    /usr/bin/python3 bench/suite.py [--out runs/bench] [--repetitions 3] [--no-compare] [--intersection] [--torch]

Runs, in order:
  1. build/release/bench/kerb_bench on the suite's benchmarks (medians of --repetitions):
     env steps/s of each task and dynamics (lane keeping on the bicycle model, on the Bullet car
     with slip and with stock tyres, the intersection), the 2 x 100 MLP's forward and
     forward-backward passes, the policy's Fisher-vector product and Fisher solve (exact and by
     conjugate gradient), one training iteration of each
     algorithm at the paper's size, PPO's and CPO's updates, and Parallel CPO's iteration with 1 to
     16 learners on 1 and 2 threads (BM_LearnerScaling).
  2. `kerb compare --task lane_keeping --seeds 5 --no-video --no-plots` into OUT/compare: the whole
     lane-keeping comparison (3 algorithms x 5 seeds, the preset's epochs), timed (--no-compare skips
     it; --compare-epochs N shortens it).
  3. with --intersection: the README's intersection comparison, `kerb compare --task intersection
     --algos trpo-lag,pcpo,cpo,ppo --seeds 5 --no-video --no-plots` into OUT/compare_intersection,
     timed the same way (about half an hour on a 2-core VM; --compare-epochs shortens it too).
  4. with --torch: bench/torch_reference.py (Debian's python3-torch; install libopenblas0-pthread
     too, or PyTorch runs on the slow reference BLAS) and the ratio of each PyTorch update time to
     kerb's for the same work.

Writes OUT/bench.json (every figure, with the machine and the commands) and OUT/kerb_bench.json
(Google Benchmark's own output), and prints a short table. Exits 2 when the build is missing, 1
when a step fails.
"""
import argparse
import json
import os
import platform
import re
import subprocess
import sys
import time

# (label, regular expression of Google Benchmark names, counter to report beside the time).
SUITE = [
    ("lane keeping, bicycle model: env step", r"^BM_LaneKeepingEnvStepDynamics/0$", "items_per_second"),
    ("lane keeping, Bullet slip tyres: env step", r"^BM_LaneKeepingEnvStepDynamics/1$", "items_per_second"),
    ("lane keeping, Bullet stock tyres: env step", r"^BM_LaneKeepingEnvStepDynamics/2$", "items_per_second"),
    ("intersection: env step", r"^BM_IntersectionEnvStep$", "items_per_second"),
    ("MLP 2x100 forward", r"^BM_MlpForward/batch:(1|64|4096)/out:2/float:0$", None),
    ("MLP 2x100 forward + backward", r"^BM_MlpForwardBackward/batch:(1|64|4096)/out:2/float:0$", None),
    ("Fisher-vector product", r"^BM_PolicyFisherVectorProduct/batch:64/float:0$", None),
    ("Fisher solve, exact (0) or 10 CG iterations", r"^BM_PolicyFisherSolve/batch:(16|64)/actions:1/cg_iterations:(0|10)$",
     None),
    ("PPO update with value fit", r"^BM_PpoUpdateWithValueFit/batch:(64|1024)/float:[01]$", None),
    ("CPO update with critics", r"^BM_CpoUpdateWithCritics/batch:(64|1024|16384)/threads:[12]/float:[01]/auto:[01](/real_time)?$", None),
    ("one iteration (paper's size)", r"^BM_Iteration/(ppo|cpo|pcpo)/learners:4/steps:16/threads:1/real_time$",
     "env_steps_per_s"),
    ("PCPO iteration, 1 to 16 learners", r"^BM_LearnerScaling/pcpo/", "env_steps_per_s"),
]

# kerb benchmark <-> PyTorch reference record (name, batch) for the speed ratios.
RATIOS = [  # kerb on one thread, as the PyTorch reference runs (torch_reference.py --threads 1)
    ("BM_PpoUpdateWithValueFit/batch:64/float:0", ("ppo_update_with_value_fit", 64)),
    ("BM_PpoUpdateWithValueFit/batch:64/float:1", ("ppo_update_with_value_fit", 64)),
    ("BM_PpoUpdateWithValueFit/batch:1024/float:0", ("ppo_update_with_value_fit", 1024)),
    ("BM_PpoUpdateWithValueFit/batch:1024/float:1", ("ppo_update_with_value_fit", 1024)),
    ("BM_CpoUpdateWithCritics/batch:64/threads:1/float:0/auto:0/real_time", ("cpo_update_with_critics", 64)),
    ("BM_CpoUpdateWithCritics/batch:64/threads:1/float:1/auto:0/real_time", ("cpo_update_with_critics", 64)),
    ("BM_CpoUpdateWithCritics/batch:64/threads:1/float:1/auto:1/real_time", ("cpo_update_with_critics", 64)),
    ("BM_CpoUpdateWithCritics/batch:1024/threads:1/float:0/auto:0/real_time", ("cpo_update_with_critics", 1024)),
    ("BM_CpoUpdateWithCritics/batch:1024/threads:1/float:1/auto:0/real_time", ("cpo_update_with_critics", 1024)),
    ("BM_CpoUpdateWithCritics/batch:16384/threads:1/float:0/auto:0/real_time", ("cpo_update_with_critics", 16384)),
]

TO_MS = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}


def fail(message, code=1):
    print(f"bench/suite.py: error: {message}", file=sys.stderr)
    sys.exit(code)


def run(command, **kwargs):
    print("+ " + " ".join(command), flush=True)
    return subprocess.run(command, check=False, **kwargs)


def google_benchmarks(bench, out_dir, repetitions, min_time):
    pattern = "|".join(f"({p})" for _, p, _ in SUITE).replace("^", "").replace("$", "")
    out = os.path.join(out_dir, "kerb_bench.json")
    command = [bench, f"--benchmark_filter={pattern}", f"--benchmark_repetitions={repetitions}",
               "--benchmark_report_aggregates_only=true", f"--benchmark_out={out}",
               "--benchmark_out_format=json", f"--benchmark_min_time={min_time}"]
    if run(command, stdout=subprocess.DEVNULL).returncode != 0:
        fail(f"'{' '.join(command)}' failed")
    with open(out, encoding="utf-8") as f:
        data = json.load(f)
    medians = {}
    for b in data["benchmarks"]:
        if b.get("aggregate_name") != "median":
            continue
        name = b["run_name"]
        record = {"name": name, "ms": b["real_time"] * TO_MS[b["time_unit"]]}
        for counter in ("items_per_second", "env_steps_per_s"):
            if counter in b:
                record[counter] = b[counter]
        medians[name] = record
    rows = []
    for label, regex, counter in SUITE:
        for name in sorted(n for n in medians if re.search(regex, n)):
            rows.append({"group": label, **medians[name], "counter": counter})
    return rows, data.get("context", {}), " ".join(command)


# The timed comparisons: task, algorithms, output folder under OUT.
LANE_KEEPING = ("lane_keeping", "pcpo,cpo,ppo", "compare")
INTERSECTION = ("intersection", "trpo-lag,pcpo,cpo,ppo", "compare_intersection")


def comparison(kerb, out_dir, epochs, which):
    task, algos, name = which
    folder = os.path.join(out_dir, name)
    command = [kerb, "compare", "--task", task, "--algos", algos, "--seeds", "5", "--out", folder,
               "--no-video", "--no-plots", "--force"]
    if epochs:
        command += ["--epochs", str(epochs)]
    start = time.monotonic()
    result = run(command, stdout=subprocess.DEVNULL)
    wall = time.monotonic() - start
    if result.returncode != 0:
        fail(f"'{' '.join(command)}' failed")
    with open(os.path.join(folder, "summary.json"), encoding="utf-8") as f:
        summary = json.load(f)
    return {"command": " ".join(command), "wall_seconds": wall, "epochs": summary["epochs"],
            "algorithms": summary["algorithms"], "seeds": summary["seeds"],
            "training_seconds_per_run": {a: r["training_seconds"]["mean"] for a, r in summary["results"].items()}}


def torch_reference(out_dir, repetitions):
    out = os.path.join(out_dir, "torch_reference.json")
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "torch_reference.py")
    command = ["/usr/bin/python3", script, "--json", out, "--repetitions", str(repetitions)]
    if run(command).returncode != 0:
        fail(f"'{' '.join(command)}' failed (is python3-torch installed?)")
    with open(out, encoding="utf-8") as f:
        return json.load(f), " ".join(command)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default="build/release", help="the release build folder")
    parser.add_argument("--out", default="runs/bench", help="folder for the JSON files")
    parser.add_argument("--repetitions", type=int, default=3, help="repetitions per benchmark (median)")
    parser.add_argument("--min-time", default="0.5", help="Google Benchmark's --benchmark_min_time, seconds")
    parser.add_argument("--no-compare", action="store_true", help="skip the lane-keeping comparison")
    parser.add_argument("--intersection", action="store_true", help="also time the intersection comparison")
    parser.add_argument("--compare-epochs", type=int, default=0, help="epochs of the comparisons (0: the presets')")
    parser.add_argument("--torch", action="store_true", help="also run the PyTorch reference and the ratios")
    args = parser.parse_args()

    bench = os.path.join(args.build, "bench", "kerb_bench")
    kerb = os.path.join(args.build, "kerb")
    for path in (bench, kerb):
        if not os.access(path, os.X_OK):
            fail(f"'{path}' is missing: build first (cmake --workflow --preset release)", 2)
    os.makedirs(args.out, exist_ok=True)

    rows, context, bench_command = google_benchmarks(bench, args.out, args.repetitions, args.min_time)
    result = {"machine": {"host": platform.node(), "cpus": os.cpu_count(), "context": context},
              "kerb_bench_command": bench_command, "benchmarks": rows}
    if not args.no_compare:
        result["comparison"] = comparison(kerb, args.out, args.compare_epochs, LANE_KEEPING)
    if args.intersection:
        result["intersection_comparison"] = comparison(kerb, args.out, args.compare_epochs, INTERSECTION)
    if args.torch:
        records, torch_command = torch_reference(args.out, args.repetitions)
        result["torch_command"] = torch_command
        result["torch"] = records
        by_name = {r["name"]: r for r in rows}
        ratios = []
        for kerb_name, (torch_name, batch) in RATIOS:
            ref = [r for r in records if r["name"] == torch_name and r["batch"] == batch]
            if kerb_name in by_name and ref:
                ratios.append({"kerb": kerb_name, "torch": f"{torch_name}/batch:{batch}/{ref[0]['dtype']}",
                               "kerb_ms": by_name[kerb_name]["ms"], "torch_ms": ref[0]["ms_median"],
                               "ratio": ref[0]["ms_median"] / by_name[kerb_name]["ms"]})
        result["ratios"] = ratios

    path = os.path.join(args.out, "bench.json")
    with open(path + ".tmp", "w", encoding="utf-8") as f:
        json.dump(result, f, indent=2)
    os.replace(path + ".tmp", path)

    print(f"\n{'benchmark':<76} {'ms (median)':>12} {'per second':>12}")
    for r in rows:
        rate = r.get(r["counter"]) if r["counter"] else None
        print(f"{r['name']:<76} {r['ms']:>12.4g} {'' if rate is None else f'{rate:>12.4g}'}")
    for key, label in (("comparison", "lane-keeping"), ("intersection_comparison", "intersection")):
        if key in result:
            c = result[key]
            print(f"\n{label} comparison, {len(c['algorithms'])} algorithms x {len(c['seeds'])} seeds x "
                  f"{c['epochs']} epochs: {c['wall_seconds']:.1f} s wall time")
    for r in result.get("ratios", []):
        print(f"{r['kerb']:<56} {r['kerb_ms']:8.3g} ms vs PyTorch {r['torch_ms']:8.3g} ms: {r['ratio']:.1f} x")
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
