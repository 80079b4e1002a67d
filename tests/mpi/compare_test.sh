#!/usr/bin/env bash
# kerb compare over MPI ranks on localhost (mpirun --oversubscribe -np 2..4): the same comparison as a
# local kerb compare, byte for byte apart from the timing columns; a failing run on a rank stops it
# with the local message; an interrupted comparison over ranks resumes over other ranks to the
# unbroken result; a verb that does not spread over ranks refuses them.
# Usage: compare_test.sh PATH/TO/kerb
set -uo pipefail
kerb="$(realpath -- "$1")"
failures=0
run=$(mktemp -d)
trap 'rm -rf "$run"' EXIT
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
# Open MPI refuses root unless told (a CI container runs as root).
if [ "$(id -u)" = 0 ]; then export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1; fi
sanitized=0  # not grep -q: under pipefail, ldd's SIGPIPE would count
if ldd "$kerb" | grep libasan > /dev/null; then sanitized=1; fi
# Under the sanitizers LeakSanitizer is off in what mpirun starts: Open MPI's plugins (dlopen'ed,
# built without frame pointers) leave allocations it can neither name nor suppress. AddressSanitizer
# and UBSan still check every process, LeakSanitizer the runs without MPI here and in tests/cli.
launch=(mpirun --oversubscribe)
if [ "$sanitized" = 1 ]; then launch=(env LSAN_OPTIONS=detect_leaks=0 mpirun --oversubscribe); fi
mpi() { local n="$1"; shift; "${launch[@]}" -np "$n" "$kerb" "$@"; }

# A CSV file without the timing columns (kerb train's seconds and steps_per_s, curves.csv's seconds_*
# and steps_per_s_*), which differ between any two runs.
untimed() {
  awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i ~ /^(seconds|steps_per_s)(_|$)/) skip[i] = 1 }
           { line = ""; for (i = 1; i <= NF; i++) if (!skip[i]) line = line (line == "" ? "" : ",") $i; print line }' "$1"
}

# same NAME REF GOT: two comparison folders hold the same runs and results.
same() {
  local name="$1" ref="$2" got="$3" ok=1
  for r in "$ref"/runs/*; do
    local n; n=$(basename "$r")
    cmp -s "$r/checkpoints/final.kerbckpt" "$got/runs/$n/checkpoints/final.kerbckpt" || { fail "$name: $n's final.kerbckpt differs"; ok=0; }
    cmp -s "$r/iterations.csv" "$got/runs/$n/iterations.csv" || { fail "$name: $n's iterations.csv differs"; ok=0; }
    cmp -s <(untimed "$r/progress.csv") <(untimed "$got/runs/$n/progress.csv") || { fail "$name: $n's progress.csv differs"; ok=0; }
  done
  cmp -s <(untimed "$ref/curves.csv") <(untimed "$got/curves.csv") || { fail "$name: curves.csv differs"; ok=0; }
  if [ -e "$ref/final_eval.csv" ]; then
    cmp -s "$ref/final_eval.csv" "$got/final_eval.csv" || { fail "$name: final_eval.csv differs"; ok=0; }
  fi
  [ "$ok" = 1 ] && echo "ok: $name"
}

# The same comparison locally and over 3 ranks (4 runs: rank 0 trains some, the others the rest).
args=(--algos pcpo,ppo --seeds 2 --epochs 3 --set train.iterations_per_epoch=4 --no-plots --no-video --final-eval-episodes 50)
"$kerb" compare "${args[@]}" --out "$run/local" > "$run/local.log" 2>&1 || fail "local kerb compare: $(tail -3 "$run/local.log")"
if ! mpi 3 compare "${args[@]}" --out "$run/mpi" > "$run/mpi.log" 2>&1; then
  fail "mpirun -np 3 kerb compare: $(tail -5 "$run/mpi.log")"
else
  grep -q "4 runs to train (0 finished), 3 at once on 3 MPI ranks" "$run/mpi.log" || fail "kerb compare over 3 ranks: $(head -1 "$run/mpi.log")"
  [ "$(grep -c '^  \[[0-9]/4\]' "$run/mpi.log")" = 4 ] || fail "kerb compare over 3 ranks reported $(grep -c '^  \[' "$run/mpi.log") runs of 4"
  grep -q "Wall time [0-9.]* s with 3 runs at once on 3 MPI ranks" "$run/mpi/summary.md" || fail "summary.md does not say the ranks"
  same "kerb compare over 3 MPI ranks is the local comparison" "$run/local" "$run/mpi"
fi

# A failing run (its config.toml cannot be written) on whichever rank trains it stops the comparison
# with the local message, and every rank ends.
for s in 1 2; do mkdir -p "$run/bad/runs/ppo_seed$s/config.toml/x"; done
out=$(mpi 2 compare --algos ppo --seeds 2 --epochs 1 --out "$run/bad" --resume --no-video --no-plots \
  --set train.iterations_per_epoch=1 2>&1); rc=$?
if [ "$rc" = 0 ] || ! grep -Eq "run ppo seed [12] .* failed with exit code 2; the end of .*train.log" <<<"$out"; then
  fail "a failing run over 2 ranks (exit $rc):"; echo "$out" | sed 's/^/    /'
else
  echo "ok: a failing run on a rank stops the comparison with its log's end"
fi

# Interrupted over 2 ranks (SIGTERM to mpirun, which passes it on to the ranks and they to their runs),
# resumed over 4: the runs are the unbroken local comparison's.
args=(--algos ppo --seeds 2 --epochs $((sanitized ? 40 : 150)) --set train.iterations_per_epoch=8 --set env.max_episode_steps=100
      --set train.eval_episodes=1 --no-plots --no-video --final-eval-episodes 0)
"$kerb" compare "${args[@]}" --out "$run/ref" > "$run/ref.log" 2>&1 || fail "local kerb compare: $(tail -3 "$run/ref.log")"
set -m
"${launch[@]}" -np 2 "$kerb" compare "${args[@]}" --out "$run/int" > "$run/int.log" 2>&1 &
pid=$!
set +m
lines() { cat "$1" 2> /dev/null | wc -l; }
for _ in $(seq 1500); do  # until both runs train (each on its rank)
  [ "$(lines "$run/int/runs/ppo_seed1/iterations.csv")" -ge 20 ] && [ "$(lines "$run/int/runs/ppo_seed2/iterations.csv")" -ge 20 ] && break
  sleep 0.02
done
kill -TERM "$pid"; wait "$pid"
if ! grep -q "interrupted by SIGTERM" "$run/int.log" || [ ! -e "$run/int/runs/ppo_seed1/INCOMPLETE" ] ||
   [ ! -e "$run/int/runs/ppo_seed2/INCOMPLETE" ]; then
  fail "kerb compare over 2 ranks on SIGTERM: $(cat "$run/int.log")"
elif ! mpi 4 compare "${args[@]}" --out "$run/int" --resume > "$run/resume.log" 2>&1 ||
     ! grep -q "2 of them resumed" "$run/resume.log"; then
  fail "kerb compare --resume over 4 ranks: $(tail -5 "$run/resume.log")"
else
  same "an interrupted comparison over 2 ranks resumed over 4 is the unbroken local one" "$run/ref" "$run/int"
fi

# Another verb is one process's work.
out=$(mpi 2 eval --episodes 1 2>&1); rc=$?
if [ "$rc" = 0 ] || ! grep -q "only kerb compare and kerb train spread over ranks" <<<"$out"; then
  fail "mpirun kerb eval (exit $rc): $out"
else
  echo "ok: kerb eval refuses to run over MPI ranks"
fi

[ "$failures" = 0 ] && echo "mpi compare test: ok"
exit $((failures > 0))
