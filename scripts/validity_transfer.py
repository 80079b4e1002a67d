#!/usr/bin/env python3
"""Transfer of lane-keeping policies from the bicycle model to the Bullet car, with and without the
validity constraint: `kerb validate --checkpoint` on every final policy of two `kerb compare` folders,
and one table of each world's return, mean |d|, departures and share of steps beyond 0.4 g, with the
gap between the bicycle and the slip-tyre Bullet car.

Usage: validity_transfer.py --with DIR --without DIR --algos pcpo,cpo --out OUT [--kerb build/release/kerb]

DIR is a `kerb compare` output folder (DIR/runs/ALGO_seedS/checkpoints/final.kerbckpt); OUT gets one
validation folder per policy and transfer.md.
"""
import argparse
import csv
import glob
import os
import re
import subprocess
import sys

WORLDS = ("bicycle", "bullet_slip", "bullet_stock")


def validate(kerb, checkpoint, out, episodes):
    if not os.path.exists(os.path.join(out, "transfer.csv")):
        cmd = [kerb, "validate", "--checkpoint", checkpoint, "--out", out, "--force", "--no-plots",
               "--speeds", "50", "--episodes", str(episodes)]
        result = subprocess.run(cmd, capture_output=True, text=True)
        if result.returncode != 0:
            sys.exit(f"validity_transfer: {' '.join(cmd)} failed:\n{result.stdout}{result.stderr}")
    with open(os.path.join(out, "transfer.csv")) as f:
        return {row["dynamics"]: row for row in csv.DictReader(f) if row["controller"] == "policy"}


def mean(values):
    return sum(values) / len(values) if values else float("nan")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--with", dest="with_dir", required=True, help="compare folder of the validity preset")
    parser.add_argument("--without", required=True, help="compare folder of the plain preset")
    parser.add_argument("--algos", default="pcpo,cpo")
    parser.add_argument("--out", required=True)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--kerb", default="build/release/kerb")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    lines = ["| trained | algorithm | seeds | world | return | mean abs(d) (m) | departures per episode | "
             "steps beyond 0.4 g |", "|---|---|---|---|---|---|---|---|"]
    gaps = ["| trained | algorithm | return: Bullet slip - bicycle | mean abs(d): Bullet slip - bicycle (m) | "
            "steps beyond 0.4 g: Bullet slip - bicycle |", "|---|---|---|---|---|"]
    for label, folder in (("without", args.without), ("with", args.with_dir)):
        for algo in args.algos.split(","):
            runs = sorted(glob.glob(os.path.join(folder, "runs", f"{algo}_seed*")),
                          key=lambda p: int(re.search(r"seed(\d+)$", p).group(1)))
            results = []
            for run in runs:
                name = f"{label}_{os.path.basename(run)}"
                results.append(validate(args.kerb, os.path.join(run, "checkpoints", "final.kerbckpt"),
                                        os.path.join(args.out, name), args.episodes))
            if not results:
                sys.exit(f"validity_transfer: no runs of {algo} in {folder}/runs")
            per_world = {}
            for world in WORLDS:
                rows = [r[world] for r in results]
                per_world[world] = {
                    "return": mean([float(r["mean_return"]) for r in rows]),
                    "d": mean([float(r["mean_abs_lateral_m"]) for r in rows]),
                    "departures": mean([float(r["departures"]) / float(r["episodes"]) for r in rows]),
                    "beyond": mean([float(r["beyond_linear_tyres_fraction"]) for r in rows]),
                }
                w = per_world[world]
                lines.append(f"| {label} | {algo} | {len(rows)} | {world} | {w['return']:.3f} | {w['d']:.4f} | "
                             f"{w['departures']:.3f} | {100 * w['beyond']:.2f}% |")
            b, s = per_world["bicycle"], per_world["bullet_slip"]
            gaps.append(f"| {label} | {algo} | {s['return'] - b['return']:+.3f} | {s['d'] - b['d']:+.4f} | "
                        f"{100 * (s['beyond'] - b['beyond']):+.2f} points |")
    text = ("Means over the seeds of each policy's `kerb validate --checkpoint` "
            f"({args.episodes} episodes per world, the same starts).\n\n" + "\n".join(lines) + "\n\n" +
            "\n".join(gaps) + "\n")
    with open(os.path.join(args.out, "transfer.md"), "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
