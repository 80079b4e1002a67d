#!/usr/bin/env bash
# Runs each libFuzzer harness of the "fuzz" build on its seed corpus (tests/fuzz/corpus/NAME/, copied
# to a scratch folder so the repository is never written) and prints the executions. Any crash, leak,
# sanitizer report, hang (60 s per input; a valid road of 150 km, the longest the loader accepts at its
# default spacing, takes about 12 s under the sanitizers) or allocation over 2 GiB fails.
# Usage: tests/fuzz/run.sh BUILD_DIR --seconds S [NAME...]   fuzz each harness for S seconds
#        tests/fuzz/run.sh BUILD_DIR --runs N [NAME...]      N inputs each from seed 1: the same run every time
# (names: config road layout checkpoint; default all four).
set -euo pipefail
build="$1"
mode="$2"
limit="$3"
shift 3
case "$mode" in
  --seconds) budget=(-max_total_time="$limit"); what="in $limit s" ;;
  --runs) budget=(-runs="$limit" -seed=1); what="(seed 1)" ;;
  *) echo "usage: $0 BUILD_DIR (--seconds S | --runs N) [NAME...]" >&2; exit 2 ;;
esac
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(config road layout checkpoint)
here="$(cd "$(dirname "$0")" && pwd)"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
for name in "${names[@]}"; do
  corpus="$scratch/$name"
  mkdir -p "$corpus"
  if [ "$name" = checkpoint ]; then
    "$build/tests/fuzz/kerb_fuzz_seed_checkpoint" "$corpus/seed.kerbckpt"
  else
    cp "$here/corpus/$name/"* "$corpus/"
  fi
  log="$scratch/$name.log"
  started=$(date +%s)
  if ! "$build/tests/fuzz/kerb_fuzz_$name" "${budget[@]}" -timeout=60 -rss_limit_mb=2048 -malloc_limit_mb=2048 \
      -max_len=16384 -print_final_stats=1 -artifact_prefix="$scratch/$name-" "$corpus" > "$log" 2>&1; then
    tail -n 60 "$log"
    echo "fuzz: $name FAILED (the failing input is printed above)"
    exit 1
  fi
  runs=$(grep -Eo 'stat::number_of_executed_units: *[0-9]+' "$log" | grep -Eo '[0-9]+$' || echo "?")
  echo "fuzz: $name: $runs executions $what in $(( $(date +%s) - started )) s, no crash, leak or hang"
done
