#!/usr/bin/env python3
"""Environment steps per second from Python (import kerb) beside the same steps in C++, in one run.

Usage (from the project root, after `cmake --workflow --preset release`, on an idle machine):

    PYTHONPATH=build/release/python /usr/bin/python3 bench/python_bench.py [--seconds 2]

Lane keeping on the bicycle model with random steers within 20% of the limit (as the C++ benchmark
BM_LaneKeepingVectorEnvStep draws them): one kerb.Env stepped from a Python loop, and kerb.make_vec
with 1, 64 and 1024 copies (one call per step for all copies), against build/release/bench/kerb_bench's
BM_LaneKeepingEnvStep/20 and BM_LaneKeepingVectorEnvStep/{4,64,1024}/20. Prints steps per second and
the ratio of each Python figure to its C++ counterpart.
"""
import argparse
import json
import subprocess
import sys
import time

import numpy as np

import kerb


def timed(step, seconds):
    """Calls step() until `seconds` have passed; returns (calls, elapsed)."""
    calls, start = 0, time.perf_counter()
    while True:
        for _ in range(64):
            step()
        calls += 64
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return calls, elapsed


def single(seconds):
    env = kerb.make("lane_keeping")
    limit = env.action_space.high[0]
    actions = np.random.default_rng(1).uniform(-0.2 * limit, 0.2 * limit, size=(4096, 1))
    env.reset(seed=1)
    k = [0]

    def step():
        _, _, _, terminated, truncated, _ = env.step(actions[k[0] & 4095])
        k[0] += 1
        if terminated or truncated:
            env.reset()

    calls, elapsed = timed(step, seconds)
    return calls / elapsed


def vector(n, seconds):
    vec = kerb.make_vec("lane_keeping", n)
    limit = vec.single_action_space.high[0]
    tables = np.random.default_rng(1).uniform(-0.2 * limit, 0.2 * limit, size=(16, n, 1))
    vec.reset(seed=1)
    k = [0]

    def step():
        vec.step(tables[k[0] & 15])
        k[0] += 1

    calls, elapsed = timed(step, seconds)
    return calls * n / elapsed


def cpp(bench):
    out = subprocess.run([bench, "--benchmark_filter=^BM_LaneKeepingEnvStep/20$|^BM_LaneKeepingVectorEnvStep/",
                          "--benchmark_format=json"], capture_output=True, text=True, check=True).stdout
    rates = {}
    for b in json.loads(out)["benchmarks"]:
        rates[b["name"]] = b["items_per_second"]
    return rates


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per Python figure")
    parser.add_argument("--bench", default="build/release/bench/kerb_bench")
    args = parser.parse_args()
    c = cpp(args.bench)
    rows = [("one env, a Python loop", single(args.seconds), c["BM_LaneKeepingEnvStep/20"], "one env")]
    for n, ref in ((1, 4), (64, 64), (1024, 1024)):
        rows.append((f"make_vec, {n} copies", vector(n, args.seconds), c[f"BM_LaneKeepingVectorEnvStep/{ref}/20"],
                     f"VectorEnv of {ref}"))
    print("| lane keeping, bicycle model | Python steps/s | C++ steps/s (same run) | Python / C++ |")
    print("|---|---|---|---|")
    for label, py, ref, ref_label in rows:
        print(f"| {label} | {py:,.0f} | {ref:,.0f} ({ref_label}) | {py / ref:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
