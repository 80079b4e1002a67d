#!/usr/bin/env bash
# kerb train --resume continues a run exactly: short seeded runs, killed with SIGKILL at random points
# (resumed, and killed again, until they finish) or stopped by SIGINT, end with the same final and
# epoch checkpoints, progress.csv and iterations.csv as the same run trained without a break (the wall-time
# columns of progress.csv, seconds and steps_per_s, left out). Resumes switch between one and two threads.
# Usage: resume_test.sh PATH/TO/kerb [SEED]   (SEED fixes the kill points; default 1)
set -uo pipefail
kerb="$(realpath -- "$1")"
RANDOM=${2:-1}
failures=0
run=$(mktemp -d)
trap 'rm -rf "$run"' EXIT

fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
sanitized=0  # not grep -q: under pipefail, ldd's SIGPIPE would count
if ldd "$kerb" | grep libasan > /dev/null; then sanitized=1; fi
steps=$((sanitized ? 16 : 64))  # the SIGINT and kerb compare cases' steps per iteration
now_ms() { echo $(($(date +%s%N) / 1000000)); }

source "$(dirname "$0")/../support/run_folders.sh"  # untimed, same_run

# started LOG LINES: waits (up to 30 s) until LOG has more than LINES lines: the run has set up and
# trains (kerb train prints its settings first).
started() {
  for _ in $(seq 1500); do [ "$(wc -l < "$1")" -gt "$2" ] && return 0; sleep 0.02; done
  return 1
}

# case_killed NAME THREADS ARGS...: the reference run, then the same run killed with SIGKILL at random
# points of its training (after its set-up) and resumed, with the other thread count, until it finishes.
case_killed() {
  local name="$1" threads="$2"
  shift 2
  local ref="$run/$name.ref" dir="$run/$name" t0 train_ms kills=0 resumes=0 restarts=0 partial=0 rc pid before fresh
  : > "$ref.log"
  "$kerb" train "$@" --threads "$threads" --out "$ref" > "$ref.log" 2>&1 &
  pid=$!
  started "$ref.log" 0
  t0=$(now_ms)
  if ! wait "$pid"; then fail "$name: the reference run failed: $(tail -3 "$ref.log")"; return; fi
  train_ms=$(($(now_ms) - t0 + 1))
  local cmd=("$kerb" train "$@" --threads "$threads" --out "$dir")
  : > "$dir.log"
  # Until it took at least two kills (a kill may come too late, the run done): the run from the start,
  # killed at random points of its training, resumed until it finishes.
  for round in 1 2 3; do
    kills=0
    before=$(wc -l < "$dir.log")  # lines of the log before the current process's
    "${cmd[@]}" --force >> "$dir.log" 2>&1 &
    pid=$!
    fresh=1
    for attempt in $(seq 12); do
      if [ "$kills" -lt 4 ]; then  # then it may finish
        started "$dir.log" "$before"
        # A run started afresh has no checkpoint in its first epoch: killed later than a resumed one.
        sleep "$(awk -v t="$train_ms" -v r="$RANDOM" -v fresh="$fresh" \
          'BEGIN { printf "%.3f", t * (fresh ? 0.3 + 0.6 * (r % 1000) / 1000 : 0.7 * (r % 1000) / 1000) / 1000 }')"
        kill -9 "$pid" 2> /dev/null
      fi
      wait "$pid" 2> /dev/null
      rc=$?
      [ "$rc" = 137 ] && kills=$((kills + 1))
      # Done, or killed after its final checkpoint was written.
      [ "$rc" = 0 ] && break
      [ -e "$dir/checkpoints/final.kerbckpt" ] && { rc=0; break; }
      if ls "$dir/checkpoints" 2> /dev/null | grep -q '\.kerbckpt\.tmp\.'; then partial=$((partial + 1)); fi
      before=$(wc -l < "$dir.log")
      if ls "$dir/checkpoints"/*.kerbckpt > /dev/null 2>&1; then
        # Resumed on the other thread count: results do not depend on it.
        "$kerb" train --resume "$dir" --threads "$((3 - threads))" >> "$dir.log" 2>&1 &
        resumes=$((resumes + 1))
        fresh=0
      else  # killed before its first checkpoint: nothing to resume, start over
        "${cmd[@]}" --force >> "$dir.log" 2>&1 &
        restarts=$((restarts + 1))
        fresh=1
      fi
      pid=$!
    done
    [ "$rc" != 0 ] || [ "$kills" -ge 2 ] && break
  done
  if [ "$rc" != 0 ]; then fail "$name: did not finish (exit $rc): $(tail -3 "$dir.log")"; return; fi
  echo "  $name: $kills kills ($partial during a checkpoint write), $resumes resumes, $restarts restarts" \
    "(the reference trains for $train_ms ms)"
  same_run "$name: killed and resumed" "$ref" "$dir"
}

lk=(--task lane_keeping --seed 4 --set train.iterations_per_epoch=3 --set train.checkpoint_every=1
    --set env.max_episode_steps=40 --set train.eval_episodes=1)
lkv=(--task lane_keeping_validity --seed 2 --epochs 3 --set train.iterations_per_epoch=3 --set train.checkpoint_every=1
     --set env.max_episode_steps=40 --set train.steps_per_iteration=16 --set train.eval_episodes=1)
ix=(--task intersection --seed 3 --epochs 3 --set train.iterations_per_epoch=3 --set train.checkpoint_every=1
    --set train.steps_per_iteration=24 --set train.eval_episodes=2 --set train.critic_minibatch=32)

# Under AddressSanitizer (several times slower) one case per task, and shorter iterations below; the
# SIGINT and kerb compare cases cover ppo-lag and the other thread count.
case_killed lk_pcpo 2 --algo pcpo --epochs 4 "${lk[@]}" --set train.policy_average_fraction=0.5
case_killed ix_ppo 1 --algo ppo "${ix[@]}"
if [ "$sanitized" = 0 ]; then
  case_killed lk_ppo_normalized 1 --algo ppo --epochs 4 "${lk[@]}" --set train.normalize_observations=true
  case_killed lkv_pid_lag 2 --algo pid-lag "${lkv[@]}"
  case_killed ix_pcpo 2 --algo pcpo "${ix[@]}"
fi

# SIGINT mid-epoch: the run says how to resume, and the resumed run is the reference. A partial
# checkpoint write left by a killed process (a truncated temporary file) is ignored and removed.
int=(--algo ppo-lag --task lane_keeping --seed 6 --epochs 3 --set train.iterations_per_epoch=8
     --set train.steps_per_iteration=$steps --set env.max_episode_steps=100 --set train.eval_episodes=1)
set -m
"$kerb" train "${int[@]}" --threads 2 --out "$run/int" > "$run/int.log" 2>&1 &
pid=$!
set +m
for _ in $(seq 600); do [ "$( { wc -l < "$run/int/iterations.csv"; } 2> /dev/null || echo 0)" -ge 3 ] && break; sleep 0.02; done
kill -INT "$pid"; wait "$pid"; rc=$?
if [ "$rc" != 130 ] || ! grep -q "kerb train --resume $run/int" "$run/int.log" || ! grep -q -- "--resume" "$run/int/INCOMPLETE"; then
  fail "SIGINT: exit $rc, $(tail -2 "$run/int.log")"
else
  head -c 100 "$run/int/checkpoints/interrupted.kerbckpt" > "$run/int/checkpoints/epoch_0099.kerbckpt.tmp.4242"
  grep -o "after [0-9]* of 3 epochs ([0-9]* policy updates)" "$run/int/INCOMPLETE" | sed 's/^/  SIGINT /'
  if ! "$kerb" train --resume "$run/int" --threads 1 >> "$run/int.log" 2>&1; then
    fail "SIGINT: the resumed run failed: $(tail -3 "$run/int.log")"
  else
    "$kerb" train "${int[@]}" --threads 1 --out "$run/int.ref" > /dev/null 2>&1
    same_run "stopped by SIGINT and resumed" "$run/int.ref" "$run/int"
  fi
fi

# kerb compare --resume continues an interrupted comparison's runs from their checkpoints.
cmpargs=(--algos ppo --seeds 1 --epochs 3 --set train.iterations_per_epoch=8 --set train.steps_per_iteration=$steps
         --set env.max_episode_steps=100 --set train.eval_episodes=1 --no-plots --no-video --final-eval-episodes 0)
set -m
"$kerb" compare "${cmpargs[@]}" --out "$run/cmp" > "$run/cmp.log" 2>&1 &
pid=$!
set +m
for _ in $(seq 600); do [ "$( { wc -l < "$run/cmp/runs/ppo_seed1/iterations.csv"; } 2> /dev/null || echo 0)" -ge 12 ] && break; sleep 0.02; done
kill -TERM "$pid"; wait "$pid"; rc=$?
if [ "$rc" != 143 ]; then
  fail "kerb compare on SIGTERM: exit $rc, $(tail -2 "$run/cmp.log")"
elif ! "$kerb" compare "${cmpargs[@]}" --out "$run/cmp" --resume > "$run/cmp2.log" 2>&1 ||
     ! grep -q "1 of them resumed" "$run/cmp2.log" || ! grep -q "resuming from" "$run/cmp/runs/ppo_seed1/train.log"; then
  fail "kerb compare --resume did not resume its run: $(tail -3 "$run/cmp2.log")"
else
  "$kerb" train --algo ppo --seed 1 "${cmpargs[@]:4:10}" --threads 1 --out "$run/cmp.ref" > /dev/null 2>&1
  same_run "kerb compare --resume" "$run/cmp.ref" "$run/cmp/runs/ppo_seed1"
fi

# The folder lock: a run is not resumed while a process still trains it.
"$kerb" train --task lane_keeping --epochs 1000 --out "$run/busy" > /dev/null 2>&1 &
pid=$!
for _ in $(seq 600); do [ -s "$run/busy/iterations.csv" ] && break; sleep 0.02; done
locked=$("$kerb" train --resume "$run/busy" 2>&1)
if [ $? != 2 ] || ! grep -q "is in use by another kerb process (pid $pid" <<<"$locked"; then
  fail "kerb train --resume of a running run: $locked"
else
  echo "ok: a run is not resumed while it trains"
fi
kill -9 "$pid"; wait "$pid" 2> /dev/null

# What cannot be resumed is refused, naming the reason.
expect() {  # expect CODE PATTERN ARGS...
  local code="$1" pattern="$2" out rc
  shift 2
  out=$("$kerb" "$@" 2>&1)
  rc=$?
  if [ "$rc" != "$code" ] || ! grep -Eq -- "$pattern" <<<"$out"; then
    fail "kerb $* (exit $rc, expected $code; output should match: $pattern)"; echo "$out" | sed 's/^/    /'
  else
    echo "ok: kerb $*"
  fi
}
expect 2 "already finished" train --resume "$run/lk_pcpo"
expect 2 "--resume continues the run with its own settings: leave out --seed" train --resume "$run/lk_pcpo" --seed 3
expect 2 "--resume continues the run with its own settings: leave out --set" train --resume "$run/lk_pcpo" --set train.gamma=0.9
expect 2 "'$run/none' holds no run" train --resume "$run/none"
mkdir -p "$run/early/checkpoints" && cp "$run/lk_pcpo/config.toml" "$run/lk_pcpo/run.toml" "$run/lk_pcpo/progress.csv" "$run/early/"
expect 2 "no checkpoint to resume from" train --resume "$run/early"
cp -r "$run/lk_pcpo" "$run/corrupt" && rm "$run/corrupt/checkpoints/final.kerbckpt"
printf 'x' | dd of="$run/corrupt/checkpoints/epoch_0004.kerbckpt" bs=1 seek=200 conv=notrunc 2> /dev/null
expect 2 "checkpoint '.*epoch_0004.kerbckpt': checksum mismatch" train --resume "$run/corrupt"
# A checkpoint of format version 2 (this run's, without its training state) evaluates but is not resumed.
mkdir -p "$run/old/checkpoints" && cp "$run/lk_pcpo/config.toml" "$run/lk_pcpo/run.toml" "$run/lk_pcpo/progress.csv" "$run/old/"
/usr/bin/python3 - "$run/lk_pcpo/checkpoints/epoch_0001.kerbckpt" "$run/old/checkpoints/epoch_0001.kerbckpt" <<'PY'
import struct, sys
b = open(sys.argv[1], "rb").read()
pos = 12
def u64():
    global pos
    pos += 8
    return struct.unpack_from("<Q", b, pos - 8)[0]
def skip(n): 
    global pos
    pos += n
obs, act, hidden = u64(), u64(), u64()
skip(8 * hidden + 24 + 16 * act); skip(8 * u64())                # policy
if b[pos]: skip(1); dim = u64(); skip(16 + 1 + 8 + 16 * dim)     # normalizer
else: skip(1)
for _ in range(u64()):                                           # critics
    skip(u64()); u64(); skip(8 * u64() + 8); skip(8 * u64())
for _ in range(u64()):                                           # algorithm state
    skip(u64()); skip(8 * u64())
v2 = bytearray(b[:pos]); v2[8:12] = struct.pack("<I", 2)
h = 0xcbf29ce484222325
for x in v2: h = ((h ^ x) * 0x100000001b3) % (1 << 64)
open(sys.argv[2], "wb").write(bytes(v2) + struct.pack("<Q", h))
PY
expect 0 "mean return" eval --checkpoint "$run/old/checkpoints/epoch_0001.kerbckpt" --episodes 1
expect 2 "epoch_0001.kerbckpt' has format version 2 and no training state: it cannot be resumed" train --resume "$run/old"

if [ "$failures" -gt 0 ]; then
  echo "$failures resume check(s) failed"
  exit 1
fi
echo "all resume checks passed"
