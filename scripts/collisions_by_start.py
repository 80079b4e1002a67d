#!/usr/bin/env python3
"""Which starts collide in how many of several policies' evaluations: are the collisions the
starts' (every policy fails the same hard starts) or the policies' own?

    for s in 1 2 3 4 5; do
      build/release/kerb eval --checkpoint DIR/runs/cpo_seed$s/checkpoints/final.kerbckpt --episodes 1000 \\
        --episodes-csv cpo$s.csv
    done
    /usr/bin/python3 scripts/collisions_by_start.py cpo1.csv cpo2.csv cpo3.csv cpo4.csv cpo5.csv

Reads the `episodes.csv` files of `kerb eval --episodes-csv` (the same starts: the same --episodes and
--seed) and prints each file's collisions, then how many starts collide in exactly k of the files.
Needs only the standard library.
"""
import collections
import csv
import sys


def main():
    files = sys.argv[1:]
    if not files:
        print(__doc__, file=sys.stderr)
        return 2
    by_start = collections.Counter()
    for name in files:
        with open(name) as f:
            rows = list(csv.DictReader(f))
        collided = [r["episode"] for r in rows if r["collision"] == "1"]
        print(f"{name}: {len(collided)} of {len(rows)} episodes collide")
        by_start.update(collided)
    histogram = collections.Counter(by_start.values())
    print(f"starts that collide in at least one file: {len(by_start)}")
    for k in range(1, len(files) + 1):
        print(f"  in exactly {k} of {len(files)}: {histogram.get(k, 0)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
