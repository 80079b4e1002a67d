#!/usr/bin/env python3
"""Which starts collide in how many of several policies' evaluations: are the collisions the
starts' (every policy fails the same hard starts) or the policies' own?

    for s in 1 2 3 4 5; do
      build/release/kerb eval --checkpoint DIR/runs/cpo_seed$s/checkpoints/final.kerbckpt --episodes 1000 \\
        --episodes-csv cpo$s.csv
    done
    /usr/bin/python3 scripts/collisions_by_start.py [--shared K] cpo1.csv cpo2.csv cpo3.csv cpo4.csv cpo5.csv

Reads the `episodes.csv` files of `kerb eval --episodes-csv` (the same starts: the same --episodes and
--seed) and prints each file's collisions, then how many starts collide in exactly k of the files.
With --shared K it also lists the starts that collide in at least K files: the colliding pair (in the
first file that collides there) and the start, also as the intersection preset's observation
(l / 50 m, (v - 10 m/s) / 4 m/s per vehicle) to pass to `kerb inspect --observation`.
Needs only the standard library.
"""
import argparse
import collections
import csv
import sys


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shared", type=int, default=0, help="list the starts colliding in at least K files")
    parser.add_argument("files", nargs="+")
    args = parser.parse_args()
    by_start = collections.Counter()
    first = {}
    for name in args.files:
        with open(name) as f:
            rows = list(csv.DictReader(f))
        collided = [r for r in rows if r["collision"] == "1"]
        print(f"{name}: {len(collided)} of {len(rows)} episodes collide")
        for r in collided:
            by_start[r["episode"]] += 1
            first.setdefault(r["episode"], r)
    histogram = collections.Counter(by_start.values())
    print(f"starts that collide in at least one file: {len(by_start)}")
    for k in range(1, len(args.files) + 1):
        print(f"  in exactly {k} of {len(args.files)}: {histogram.get(k, 0)}")
    if args.shared > 0:
        shared = sorted((e for e, k in by_start.items() if k >= args.shared), key=int)
        print(f"starts that collide in at least {args.shared} files: {len(shared)}, "
              f"{sum(by_start[e] for e in shared)} of the {sum(by_start.values())} collisions")
        print("episode files pair start (l m, v m/s per vehicle) observation")
        for e in shared:
            r = first[e]
            n = sum(1 for key in r if key.startswith("l_") and key.endswith("_m"))
            start = " ".join(f"{float(r[f'l_{i}_m']):.1f},{float(r[f'v_{i}_mps']):.1f}" for i in range(1, n + 1))
            obs = ",".join(f"{float(r[f'l_{i}_m']) / 50:.4f},{(float(r[f'v_{i}_mps']) - 10) / 4:.4f}"
                           for i in range(1, n + 1))
            print(f"{e} {by_start[e]} {r['collided_a']}-{r['collided_b']} {start} {obs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
