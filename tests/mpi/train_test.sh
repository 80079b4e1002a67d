#!/usr/bin/env bash
# kerb train over MPI ranks on localhost (mpirun --oversubscribe -np 2..4): the learners spread over
# the ranks, the run the same as one process's with threads, to the bit (final and epoch checkpoints,
# iterations.csv, progress.csv without its timing columns), with a replay of risky starts too; an
# interrupted run over ranks resumed over another number of ranks, or without MPI, is the unbroken run;
# an error on one rank or every rank is reported once and ends every rank.
# Usage: train_test.sh PATH/TO/kerb
set -uo pipefail
kerb="$(realpath -- "$1")"
source "$(dirname "$0")/common.sh"

# errors TEXT: the lines of TEXT that report an error (an MPI_ABORT's banner counts as one more).
errors() { grep -c "kerb: error\|MPI_ABORT" <<<"$1"; }

# PCPO (Fisher products, line search) with 5 learners over 3 ranks (shares of 2, 2, 1), every epoch
# checkpointed (the learners' states gathered), against 2 threads in one process.
args=(--task lane_keeping --algo pcpo --seed 3 --epochs 3 --set train.learners=5 --set train.iterations_per_epoch=5
      --set train.checkpoint_every=1)
"$kerb" train "${args[@]}" --threads 2 --out "$run/threads" > /dev/null 2>&1 || fail "kerb train with 2 threads"
if ! out=$(mpi 3 train "${args[@]}" --out "$run/ranks" 2>&1); then
  fail "mpirun -np 3 kerb train:"; echo "$out" | sed 's/^/    /'
else
  grep -q "| 1 threads x 3 MPI ranks |" <<<"$out" || fail "kerb train over 3 ranks does not say so: $(head -1 <<<"$out")"
  [ "$(grep -c '^epoch ' <<<"$out")" = 3 ] || fail "kerb train over 3 ranks printed $(grep -c '^epoch ' <<<"$out") epoch lines, not 3"
  grep -q "^mpi_ranks = 3$" "$run/ranks/run.toml" || fail "run.toml does not record the ranks"
  same_run "PCPO over 3 MPI ranks is the run of 2 threads" "$run/threads" "$run/ranks"
fi

# More ranks than learners (a rank with none), and the mean action's replay of risky starts (probe
# environments, the learners' rings of starts in the checkpoints): the intersection's CPO.
args=(--task intersection --algo cpo --seed 2 --epochs 2 --set train.learners=3 --set train.iterations_per_epoch=4
      --set train.start_replay_fraction=0.25 --set train.start_replay_source=mean_action --set train.checkpoint_every=1)
"$kerb" train "${args[@]}" --threads 1 --out "$run/replay1" > /dev/null 2>&1 || fail "kerb train with a replay"
mpi 4 train "${args[@]}" --out "$run/replay4" > "$run/replay4.log" 2>&1 || fail "mpirun -np 4 kerb train: $(tail -3 "$run/replay4.log")"
same_run "CPO with a mean-action replay over 4 ranks (3 learners) is the run of one thread" "$run/replay1" "$run/replay4"

# Interrupted over 2 ranks (SIGTERM to mpirun, passed on to every rank: they stop at the same
# iteration), resumed over 3: the unbroken run.
epochs=$((sanitized ? 20 : 60))
args=(--task lane_keeping --algo ppo --seed 4 --epochs "$epochs" --set train.iterations_per_epoch=8
      --set env.max_episode_steps=100 --set train.eval_episodes=1)
"$kerb" train "${args[@]}" --threads 1 --out "$run/ref" > /dev/null 2>&1 || fail "kerb train (the reference)"
set -m
"${launch[@]}" -np 2 "$kerb" train "${args[@]}" --out "$run/int" > "$run/int.log" 2>&1 &
pid=$!
set +m
for _ in $(seq 1500); do [ "$(lines "$run/int/iterations.csv")" -ge 30 ] && break; sleep 0.02; done
kill -TERM "$pid"; wait "$pid"
if ! grep -q "interrupted by SIGTERM after" "$run/int.log" || [ ! -e "$run/int/INCOMPLETE" ]; then
  fail "kerb train over 2 ranks on SIGTERM: $(tail -3 "$run/int.log")"
elif ! mpi 3 train --resume "$run/int" > "$run/resume.log" 2>&1 || ! grep -q "resuming from" "$run/resume.log"; then
  fail "kerb train --resume over 3 ranks: $(tail -3 "$run/resume.log")"
else
  same_run "a run interrupted over 2 ranks and resumed over 3 is the unbroken run" "$run/ref" "$run/int"
fi

# Errors: one every rank meets before the ranks exchange anything (no --out), one they meet in the
# run's setup (a folder that holds a run) and one only rank 0 meets (the folder is in use by another
# process) are each reported once, and every rank ends.
out=$(mpi 2 train --task lane_keeping --epochs 1 2>&1); rc=$?
if [ "$rc" = 0 ] || ! grep -q "kerb train needs --out DIR" <<<"$out" || [ "$(errors "$out")" != 1 ]; then
  fail "kerb train without --out, over 2 ranks (exit $rc):"; echo "$out" | sed 's/^/    /'
else
  echo "ok: an error before any exchange is reported once"
fi
out=$(mpi 3 train --task lane_keeping --epochs 1 --out "$run/ref" 2>&1); rc=$?
if [ "$rc" = 0 ] || ! grep -q "already holds a run" <<<"$out" || [ "$(errors "$out")" != 1 ]; then
  fail "a folder that holds a run, over 3 ranks (exit $rc):"; echo "$out" | sed 's/^/    /'
else
  echo "ok: an error every rank meets is reported once"
fi
"$kerb" train --task lane_keeping --epochs 1000 --out "$run/busy" > /dev/null 2>&1 &
holder=$!
for _ in $(seq 1500); do [ -s "$run/busy/iterations.csv" ] && break; sleep 0.02; done
out=$(mpi 2 train --task lane_keeping --epochs 1 --out "$run/busy" --force 2>&1); rc=$?
kill "$holder"; wait "$holder"
if [ "$rc" = 0 ] || ! grep -q "is in use by another kerb process (pid $holder" <<<"$out" || [ "$(errors "$out")" != 1 ]; then
  fail "a folder in use, over 2 ranks (exit $rc):"; echo "$out" | sed 's/^/    /'
else
  echo "ok: an error only rank 0 meets is reported once and ends every rank"
fi
out=$(mpi 2 train --task lane_keeping --epochs 1 --out "$run/video" --video-every 1 2>&1); rc=$?
if [ "$rc" = 0 ] || ! grep -q "renders no videos" <<<"$out"; then
  fail "--video-every over 2 ranks (exit $rc):"; echo "$out" | sed 's/^/    /'
else
  echo "ok: --video-every over ranks is refused"
fi

[ "$failures" = 0 ] && echo "mpi train test: ok"
exit $((failures > 0))
