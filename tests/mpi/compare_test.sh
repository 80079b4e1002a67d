#!/usr/bin/env bash
# kerb compare over MPI ranks on localhost (mpirun --oversubscribe -np 2..4): the same comparison as a
# local kerb compare, byte for byte apart from the timing columns; a failing run on a rank stops it
# with the local message; an interrupted comparison over ranks resumes over other ranks to the
# unbroken result; a verb that does not spread over ranks refuses them.
# Usage: compare_test.sh PATH/TO/kerb
set -uo pipefail
kerb="$(realpath -- "$1")"
source "$(dirname "$0")/common.sh"

# same NAME REF GOT: two comparison folders hold the same runs and results.
same() {
  local name="$1" ref="$2" got="$3" before=$failures
  for r in "$ref"/runs/*; do same_run "$name: $(basename "$r")" "$r" "$got/runs/$(basename "$r")"; done
  cmp -s <(untimed "$ref/curves.csv") <(untimed "$got/curves.csv") || fail "$name: curves.csv differs"
  if [ -e "$ref/final_eval.csv" ]; then
    cmp -s "$ref/final_eval.csv" "$got/final_eval.csv" || fail "$name: final_eval.csv differs"
  fi
  [ "$failures" = "$before" ] && echo "ok: $name"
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
