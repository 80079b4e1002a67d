#!/usr/bin/env python3
"""Parallel CPO's readings of its rule side by side: one `kerb compare --algos pcpo` folder per
reading (`--set pcpo.rule=R`), as a markdown table.

    /usr/bin/python3 scripts/pcpo_rules.py RULE=DIR [RULE=DIR ...] [--seeds 1,2,3] [--cpo DIR]

For each folder's PCPO runs (only the given seeds, default all): the final policies' 1000-episode
return and violations per episode (DIR/final_eval.csv), the learners' final J_risk (the mean of a
run's last max(5, 10%) epochs of progress.csv's risk_estimate, as kerb compare's summary), the
epochs with J_risk above the limit, the learners' violations over the run, and from
iterations.csv over the whole run: the share of iterations with a recovery step (case 0) and of
learners whose own c_i > 0. `--cpo DIR` adds CPO's runs of DIR as a last row (CPO's step uses every
learner's samples; its iterations.csv has the same c_i). Cells are the mean over seeds with (min to max). Needs only the standard
library; exits with status 2 on a usage error.
"""
import argparse
import csv
import os
import sys


def mean_range(values, digits):
    if not values:
        return "–"
    m = sum(values) / len(values)
    return f"{m:.{digits}f} ({min(values):.{digits}f} to {max(values):.{digits}f})"


def run_figures(run_dir, limit):
    with open(os.path.join(run_dir, "progress.csv")) as f:
        progress = list(csv.DictReader(f))
    tail = progress[-max(5, len(progress) // 10):]
    risk = [float(r["risk_estimate"]) for r in tail]
    above = sum(1 for r in progress if float(r["risk_estimate"]) > limit)
    violations = sum(float(r["violations"]) for r in progress)
    with open(os.path.join(run_dir, "iterations.csv")) as f:
        iterations = list(csv.DictReader(f))
    recovery = sum(1 for r in iterations if r["case"] == "0") / len(iterations)
    cs = [float(v) for r in iterations for k, v in r.items() if k.startswith("c_") and k[2:].isdigit()]
    infeasible_c = sum(1 for c in cs if c > 0) / len(cs) if cs else float("nan")
    return sum(risk) / len(risk), above, violations, recovery, infeasible_c


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", metavar="RULE=DIR")
    parser.add_argument("--seeds", default="")
    parser.add_argument("--cpo", default="", metavar="DIR", help="add CPO's runs of this comparison")
    parser.add_argument("--limit", type=float, default=None, help="the safe limit (default: from compare.toml)")
    args = parser.parse_args()
    seeds = {int(s) for s in args.seeds.split(",") if s}
    rows = []
    entries = []
    for item in args.folders:
        if "=" not in item:
            print(f"pcpo_rules: expected RULE=DIR, got '{item}'", file=sys.stderr)
            return 2
        rule, folder = item.split("=", 1)
        entries.append((rule, folder, "pcpo"))
    if args.cpo:
        entries.append(("CPO (for reference)", args.cpo, "cpo"))
    for rule, folder, algo in entries:
        limit = args.limit
        if limit is None:
            limit = 5.0
            with open(os.path.join(folder, "compare.toml")) as f:
                for line in f:
                    if line.strip().startswith("train.risk_limit"):
                        limit = float(line.split("=")[1].split("#")[0])
        with open(os.path.join(folder, "final_eval.csv")) as f:
            evals = [r for r in csv.DictReader(f)
                     if r["algorithm"] == algo and (not seeds or int(r["seed"]) in seeds)]
        figures = [run_figures(os.path.join(folder, "runs", f"{algo}_seed{r['seed']}"), limit) for r in evals]
        rows.append((rule, len(evals),
                     mean_range([float(r["mean_return"]) for r in evals], 2),
                     mean_range([100 * float(r["violations_per_episode"]) for r in evals], 1),
                     " ".join(f"{float(r['mean_return']):.2f}" for r in evals),
                     mean_range([x[0] for x in figures], 2),
                     mean_range([float(x[1]) for x in figures], 1),
                     mean_range([x[2] for x in figures], 0),
                     mean_range([100 * x[3] for x in figures], 1),
                     mean_range([100 * x[4] for x in figures], 1)))
    print("| pcpo.rule | runs | final policy: return | violations per 100 episodes | return per seed | "
          "final J_risk | epochs with J_risk > limit | learners' violations per run | recovery steps, % of "
          "iterations | learners with c_i > 0, % |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(str(c) for c in row) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
