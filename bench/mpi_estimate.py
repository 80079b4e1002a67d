#!/usr/bin/env python3
"""On paper: a comparison's wall time over H hosts of C cores, from a measured comparison's per-run times.

Usage (from the project root):

    /usr/bin/python3 bench/mpi_estimate.py DIR [--seeds 5] [--hosts 1,4,16] [--cores-per-host 2]
    /usr/bin/python3 bench/mpi_estimate.py --per-run ALGO=S,... --final-eval-s S [--seeds 5] ...

DIR is a finished `kerb compare` folder: its summary.json gives each algorithm's mean training time per
run, and its log line "final evaluation of N final policies ... in S s" (DIR/compare.log when the
comparison's output was saved there, else --final-eval-s) the final evaluation's time. The estimate
replays kerb compare's schedule over MPI: one rank per core, the runs handed out costliest first, each
to the first rank that is free (greedy list scheduling), then the final evaluation on rank 0's host,
whose time grows with the runs' count. --per-run gives the per-run times directly instead (say, a
published comparison's), with --final-eval-s the final evaluation's time per final policy. It assumes a run takes on a cluster's core what it took on the
measuring machine (two runs at a time on its two cores) and ignores MPI's start (under a second).
"""
import argparse
import heapq
import json
import pathlib
import re
import sys


def makespan(times, slots):
    free = [0.0] * slots
    heapq.heapify(free)
    for t in sorted(times, reverse=True):  # costliest first, as kerb compare hands them out
        heapq.heappush(free, heapq.heappop(free) + t)
    return max(free)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dir", nargs="?")
    parser.add_argument("--per-run", default=None, help="ALGO=SECONDS,... instead of DIR's summary.json")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--hosts", default="1,4,16")
    parser.add_argument("--cores-per-host", type=int, default=2)
    parser.add_argument("--final-eval-s", type=float, default=None,
                        help="the measured comparison's final evaluation time, s (default: from DIR/compare.log)")
    args = parser.parse_args()
    if args.per_run:
        per_run = {a: float(t) for a, t in (item.split("=") for item in args.per_run.split(","))}
        if args.final_eval_s is None:
            sys.exit("mpi_estimate: --per-run needs --final-eval-s (the final evaluation's time per policy)")
        per_policy, source = args.final_eval_s, "given"
    else:
        if not args.dir:
            sys.exit("mpi_estimate: give DIR or --per-run")
        folder = pathlib.Path(args.dir)
        source = f"measured in {folder}"
        summary = json.loads((folder / "summary.json").read_text())
        per_run = {a: summary["results"][a]["training_seconds"]["mean"] for a in summary["algorithms"]}
        measured_runs = sum(summary["results"][a]["training_seconds"]["n"] for a in summary["algorithms"])
        # The final evaluation's time per policy, from the measured comparison.
        if args.final_eval_s is not None:
            per_policy = args.final_eval_s / measured_runs
        else:
            log = folder / "compare.log"
            m = re.search(r"final evaluation of (\d+) final policies .* in ([0-9.]+) s", log.read_text()) if log.exists() else None
            if not m:
                sys.exit("mpi_estimate: give --final-eval-s (no DIR/compare.log with the final evaluation's line)")
            per_policy = float(m.group(2)) / int(m.group(1))
    times = [t for t in per_run.values() for _ in range(args.seeds)]
    print(f"per-run training time (s), {source}: " +
          ", ".join(f"{a} {t:.0f}" for a, t in per_run.items()))
    print(f"{len(times)} runs ({len(per_run)} algorithms x {args.seeds} seeds), {sum(times) / 3600:.2f} core-hours; "
          f"final evaluation {per_policy * len(times):.0f} s on rank 0's host")
    print(f"{'hosts':>6} {'cores':>6} {'training (min)':>15} {'with the final evaluation (min)':>32}")
    for hosts in [int(h) for h in args.hosts.split(",")]:
        slots = hosts * args.cores_per_host
        train = makespan(times, slots)
        print(f"{hosts:6d} {slots:6d} {train / 60:15.1f} {(train + per_policy * len(times)) / 60:32.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
