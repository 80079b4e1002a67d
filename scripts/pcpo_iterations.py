#!/usr/bin/env python3
"""What Parallel CPO's rule did, from the iterations.csv of its runs.

    /usr/bin/python3 scripts/pcpo_iterations.py RUN_DIR [RUN_DIR ...] [--from-share 0.5]

For each run folder (kerb train's, e.g. a kerb compare DIR/runs/pcpo_seed1), over the iterations from
--from-share of the run on (default 0.5: the second half), it prints: the share of iterations in
which at least one learner was feasible; among those, the share whose step's c (the pooled J_risk of
the learners that formed it, minus the limit) was negative, and the share that was CPO's case 3 or 4,
a plain reward step with no risk term; the share of all learners' own c_i above 0; the share of iterations per CPO case;
and the mean of c_all (every learner's pooled J_risk minus the limit). Needs only the standard
library. Exits with status 2 if a folder has no iterations.csv or lacks a column.
"""
import argparse
import csv
import os
import sys

CASES = {0: "recovery", 1: "infeasible, reaches feasibility", 2: "partly feasible", 3: "wholly feasible",
         4: "no constraint", 5: "no step", 6: "invalid"}


def summarize(run, from_share):
    path = os.path.join(run, "iterations.csv")
    if not os.path.exists(path):
        raise SystemExit(f"pcpo_iterations: {path}: no such file")
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"pcpo_iterations: {path}: no iterations")
    for column in ("feasible_learners", "c", "case"):
        if column not in rows[0]:
            raise SystemExit(f"pcpo_iterations: {path}: no column '{column}'")
    learners = sorted(int(k[2:]) for k in rows[0] if k.startswith("c_") and k[2:].isdigit())
    rows = rows[int(from_share * len(rows)):]
    n = len(rows)
    any_feasible = [r for r in rows if float(r["feasible_learners"]) > 0]
    negative_c = [r for r in any_feasible if float(r["c"]) < 0]
    plain = [r for r in any_feasible if int(float(r["case"])) in (3, 4)]
    c_i = [float(r[f"c_{i}"]) for r in rows for i in learners]
    cases = {}
    for r in rows:
        case = int(float(r["case"]))
        cases[case] = cases.get(case, 0) + 1
    c_all = [float(r["c_all"]) for r in rows if r.get("c_all", "") not in ("", "nan")]
    out = {
        "iterations": n,
        "some learner feasible": len(any_feasible) / n,
        "of those, the step's c < 0": len(negative_c) / max(len(any_feasible), 1),
        "of those, a plain reward step (case 3 or 4)": len(plain) / max(len(any_feasible), 1),
        "learners' own c_i > 0": sum(1 for c in c_i if c > 0) / max(len(c_i), 1),
    }
    for case, count in sorted(cases.items()):
        out[f"case {case} ({CASES.get(case, '?')})"] = count / n
    if c_all:
        out["mean c_all (every learner's J_risk - limit)"] = sum(c_all) / len(c_all)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--from-share", type=float, default=0.5)
    args = parser.parse_args()
    for run in args.runs:
        print(run)
        for key, value in summarize(run, args.from_share).items():
            print(f"  {key:55s} {value:.3f}" if isinstance(value, float) else f"  {key:55s} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
